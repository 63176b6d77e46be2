"""FRI monitoring in a campaign: one ``fri_monitor`` per cell and, for simulated backends, one
``pegimp fake-fri`` feeding it (ROS-free wiring; ``pegimp campaign --fri``).

Cell ``k`` (1-based) uses UDP port ``base_port + k - 1`` (30200, 30201, ... as on a cell PC that
serves several controllers) and its namespace (``/cellk`` when there are several cells).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Final

from pegimp_ros.campaign.cell import LocalCell, NodeProcess

#: Backends without a real controller: their FRI stream comes from ``pegimp fake-fri``.
SIMULATED_BACKENDS: Final = frozenset({"sim", "replay", "physics"})
FRI_BASE_PORT: Final = 30200
#: FRI topics (relative to the cell's namespace) the recorder keeps.
FRI_TOPICS: Final = ("pegimp/joint_states", "pegimp/fri/external_torque", "pegimp/fri/wrench",
                     "pegimp/fri/state")


@dataclass(frozen=True)
class FriOptions:
    """How a campaign's FRI monitoring is set up."""

    base_port: int = FRI_BASE_PORT
    version: str = "2.7"
    send_period_ms: int = 5
    #: Start a fake controller per cell (simulated backends); False: a real robot sends.
    fake_robot: bool = True
    publish_decimation: int = 1
    #: The fake controller sends its first sample once the monitor's streams reach the
    #: recorder (False: at once, e.g. nothing records).
    wait_for_recorder: bool = True


class CommandProcess(NodeProcess):
    """A ``pegimp`` CLI command (not a node) run as a supervised cell process."""

    argv: tuple[str, ...] = ()

    def command(self) -> list[str]:
        return [sys.executable, "-m", "pegimp_ros.cli.main", *self.argv]


def cell_port(options: FriOptions, index: int) -> int:
    """UDP port of cell ``index`` (1-based)."""
    return options.base_port + index - 1


def add_fri_processes(cell: LocalCell, cells: tuple[str, ...], options: FriOptions,
                      follow: tuple[str, ...] = ()) -> list[NodeProcess]:
    """Declare per cell a ``fri_monitor`` and (``fake_robot``) a fake controller feeding it;
    ``follow`` (the sim's ``--sim-seed ... --time-scale ...``) makes it move with the trials."""
    processes: list[NodeProcess] = []
    for index, namespace in enumerate(cells, start=1):
        suffix = "" if not namespace else "_" + namespace.strip("/")
        port = cell_port(options, index)
        processes.append(cell.add(
            f"fri_monitor{suffix}", "fri_monitor",
            {"host": "127.0.0.1", "port": port,
             "publish_decimation": options.publish_decimation},
            namespace=namespace))
        if options.fake_robot:
            fake = CommandProcess(
                f"fake_fri{suffix}", "fake-fri", namespace, {},
                cell.directory / "params" / f"fake_fri{suffix}.yaml",
                cell.directory / "logs" / f"fake_fri{suffix}.log")
            # The fake's first sample waits until the monitor's streams reach the recorder,
            # so that the bag holds every sample the monitor received.
            fake.argv = ("fake-fri", "--client-port", str(port), "--fri-version",
                         options.version, "--send-period-ms", str(options.send_period_ms),
                         "--wait-stream-subscribers", "1" if options.wait_for_recorder else "0",
                         *(("--follow-namespace", namespace or "/", *follow) if follow
                           else ()))
            cell.processes.append(fake)
            processes.append(fake)
    return processes
