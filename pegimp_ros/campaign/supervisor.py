"""One supervisor for the node processes of a launch-free cell (ROS-free): what happens when a
node ends, the crash-loop rule, the stop order and the exit codes of the commands that use it
(``pegimp campaign`` and ``pegimp cell``). Starting and stopping a process is
:mod:`pegimp_ros.campaign.cell`.

**Crash-loop rule** (:class:`CrashLoopRule`, one for both commands): a node that ends within
10 s of its start died quickly; its third quick death in a row is a crash loop; a node that ran
10 s or longer before it ended starts the count again. The one thing the commands choose is what
follows a crash loop (:class:`RestartPolicy`): ``pegimp campaign`` ends (the node cannot run;
its log tail is the error), ``pegimp cell`` starts the node again after 5 s, every time (it
runs unattended on the cell PC).

**Configuration refused**: a node that exits with :attr:`ExitCode.CONFIGURATION` is never
started again (restarting cannot fix a wrong secret); the command ends with its one line.

**Stop order**: SIGINT to every node at once, except the ones watched with ``stop_last`` (the
recorder), which get it once the others have ended, so that they keep everything the others
sent; a node still running 15 s after its SIGINT is killed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import TYPE_CHECKING, Final

from pegimp_ros.campaign.cell import CellProcessError

if TYPE_CHECKING:
    from pegimp_ros.campaign.cell import LocalCell, NodeProcess


class ExitCode(IntEnum):
    """Exit codes of ``pegimp campaign`` and ``pegimp cell`` (and of ``pegimp`` in general)."""

    #: The campaign is complete or stopped at ``--limit``; the cell was stopped by a signal.
    OK = 0
    #: A node failed, the bag does not match results.csv, or a node did not stop within 2 s.
    FAILED = 1
    #: Refused with one line on stderr (``CommandError``): a bad option, a locked campaign
    #: directory, nodes that did not get ready or that crash-loop, a node that exited with
    #: :attr:`CONFIGURATION` (the robot refused the shared secret or the protocol version).
    USAGE = 2
    #: Trials were left without an outcome (every robot out longer than ``--max-outage``, or
    #: they kept aborting): continue with ``--resume``. The trial scheduler exits with it too.
    TRIALS_LEFT = 3
    #: Stopped by SIGINT or SIGTERM (128 + SIGINT); ``--resume`` continues.
    INTERRUPTED = 130
    #: Of a node: its configuration was refused for good (the robot refused the shared secret
    #: or speaks another protocol version; ``EX_CONFIG`` of sysexits.h). Its output ends with
    #: the one-line reason; the supervisor does not start it again and the command ends with
    #: :attr:`USAGE` and that line.
    CONFIGURATION = 78


@dataclass(frozen=True)
class CrashLoopRule:
    """When a node that keeps dying at its start is in a crash loop."""

    #: A node that ends within this many seconds of its start died quickly.
    quick_death_s: float = 10.0
    #: This many quick deaths in a row are a crash loop.
    deaths_in_a_row: int = 3

    def count(self, quick_deaths: int, ran_s: float) -> int:
        """Quick deaths in a row after one more death, ``ran_s`` after the node's start."""
        return quick_deaths + 1 if ran_s < self.quick_death_s else 0

    def is_crash_loop(self, quick_deaths: int) -> bool:
        return quick_deaths >= self.deaths_in_a_row


CRASH_LOOP: Final = CrashLoopRule()


@dataclass(frozen=True)
class RestartPolicy:
    """How a command restarts its nodes: the crash-loop rule and what follows a crash loop."""

    rule: CrashLoopRule = CRASH_LOOP
    #: After a crash loop: ``None`` gives up (the command ends with the node's log tail),
    #: a number starts the node again after that many seconds.
    crash_loop_pause_s: float | None = None
    #: The warning's words for "the node is started again".
    restarting: str = "restarting it"


#: ``pegimp campaign``: a node that crash-loops ends the campaign.
CAMPAIGN_POLICY: Final = RestartPolicy()
#: ``pegimp cell``: unattended on the cell PC, a crash loop only delays the next start.
CELL_POLICY: Final = RestartPolicy(crash_loop_pause_s=5.0, restarting="starting it again")


class OnExit(Enum):
    """What the supervisor does when a watched node ends."""

    #: Start it again (with :class:`RestartPolicy`).
    RESTART = "restart"
    #: The command cannot go on without it: :class:`~pegimp_ros.campaign.cell.CellProcessError`.
    FATAL = "fatal"
    #: Warn once and go on without it.
    TOLERATE = "tolerate"


@dataclass
class _Watched:
    process: NodeProcess
    on_exit: OnExit
    #: Appended to the restart warning (e.g. "; its trial is retried").
    note: str
    #: Runs when the node has died, before it starts again; returns the warning's text after
    #: "exited with code N" (replaces the default "; restarting it<note>").
    before_restart: Callable[[NodeProcess], str] | None
    stop_last: bool
    quick_deaths: int = 0
    #: ``time.monotonic()`` at which a dead node starts again (None: not dead, or not yet seen).
    restart_at: float | None = None
    warned: bool = False


class Supervisor:
    """Watches the nodes of one :class:`~pegimp_ros.campaign.cell.LocalCell` and stops them all.

    Call :meth:`check` periodically (the caller's loop spins ROS or waits on a stop flag);
    :meth:`stop` (or leaving the ``with`` block) stops every node of the cell, in the stop order.
    """

    def __init__(self, cell: LocalCell, policy: RestartPolicy,
                 say: Callable[[str], None]) -> None:
        self.cell = cell
        self.policy = policy
        self._say = say
        self._watched: list[_Watched] = []

    def watch(self, process: NodeProcess, on_exit: OnExit = OnExit.RESTART, note: str = "",
              before_restart: Callable[[NodeProcess], str] | None = None,
              stop_last: bool = False) -> NodeProcess:
        """Supervise ``process`` (a node of the cell) from the next :meth:`check` on."""
        self._watched.append(_Watched(process, on_exit, note, before_restart, stop_last))
        return process

    def check(self, now: float | None = None) -> None:
        """Act on every watched node that has ended since it was last started.

        :raises CellProcessError: a FATAL node ended, a node's configuration was refused
            (:attr:`ExitCode.CONFIGURATION`: the message is the node's one line), or a node
            crash-loops under a policy that gives up.
        """
        now = time.monotonic() if now is None else now
        for watched in self._watched:
            process = watched.process
            if process.process is None or process.returncode is None:
                continue
            _raise_if_refused(process)
            if watched.on_exit is OnExit.FATAL:
                self.cell.check_alive(process)
            elif watched.on_exit is OnExit.TOLERATE:
                if not watched.warned:
                    watched.warned = True
                    self._say(f"warning: {process.label} exited with code {process.returncode} "
                              f"(see {process.log_file}); the campaign goes on without it")
            else:
                self._restart(watched, now)

    def check_alive(self, *processes: NodeProcess) -> None:
        """Raise if one of ``processes`` has ended (while they must all run, e.g. at start).

        :raises CellProcessError: with the node's one line when its configuration was refused,
            else with its log tail.
        """
        for process in processes:
            _raise_if_refused(process)
        self.cell.check_alive(*processes)

    def _restart(self, watched: _Watched, now: float) -> None:
        process = watched.process
        if watched.restart_at is None:  # a death not seen before
            rule = self.policy.rule
            watched.quick_deaths = rule.count(watched.quick_deaths, now - process.started_at)
            pause = 0.0
            if rule.is_crash_loop(watched.quick_deaths):
                if self.policy.crash_loop_pause_s is None:
                    self.cell.check_alive(process)  # raises, with the node's log tail
                pause = self.policy.crash_loop_pause_s or 0.0
            watched.restart_at = now + pause
            code = process.returncode
            if watched.before_restart is not None:
                text = watched.before_restart(process)
            else:
                text = (f"; {self.policy.restarting}"
                        + (f" in {pause:.0f} s (it keeps dying at start; see "
                           f"{process.log_file})" if pause else "") + watched.note)
            self._say(f"warning: {process.label} exited with code {code}{text}")
        if now >= watched.restart_at:
            watched.restart_at = None
            self.cell.restart(process)

    def stop(self) -> dict[str, int | None]:
        """Stop every node of the cell in the stop order; their exit codes by label."""
        return self.cell.stop(last=tuple(w.process for w in self._watched if w.stop_last))

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()


def _raise_if_refused(process: NodeProcess) -> None:
    """:raises CellProcessError: ``process`` exited with :attr:`ExitCode.CONFIGURATION`; the
        message is its one line (else its log tail)."""
    if process.process is not None and process.returncode == ExitCode.CONFIGURATION:
        raise CellProcessError(process.fatal_line() or (
            f"{process.label} refused its configuration; its log ({process.log_file}) ends "
            f"with:\n{process.log_tail()}"))
