"""The robot backend interface: run one trial, stream wrench samples, abort, close.

Backends (``sim``, ``sunrise``, ``replay``, ``physics``) subclass :class:`RobotBackend`, describe
themselves (``name``, ``summary``, their options, :class:`BackendOption`) and implement two hooks,
:meth:`RobotBackend._run_trial` and :meth:`RobotBackend._close`. Everything shared lives once in
the public methods here: one trial at a time, abort, peak wrench bookkeeping, and the rule that
a lost connection ends a trial as ABORTED, never success. A :class:`TrialRequest` is valid by
construction, so no backend checks it again (the Sunrise encoder does, as the last guard before
the robot's socket).
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import logging
import math
import threading
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, Final, Protocol, Self, runtime_checkable

from pegimp_ros.core.impedance import ImpedanceParameters, validate_peg
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.robot.errors import (
    BackendClosedError,
    InvalidRequestError,
    RobotBusyError,
    RobotConfigurationError,
    RobotConnectionError,
    RobotHaltedError,
    RobotTimeoutError,
    RobotUnreachableError,
)

_LOG = logging.getLogger(__name__)


class ConnectionState(enum.Enum):
    """Connection state of a backend, reported in diagnostics."""

    CONNECTED = "connected"
    CONNECTING = "connecting"
    DISCONNECTED = "disconnected"
    CLOSED = "closed"


@dataclass(frozen=True)
class TrialRequest:
    """One trial to run: a known peg, a validated parameter set and a positive, finite limit.

    Valid by construction (``parameters`` validated itself when it was made), so a request
    that exists can be run.

    :raises pegimp_ros.core.impedance.ImpedanceError: an unknown peg.
    :raises InvalidRequestError: ``parameters`` not an :class:`ImpedanceParameters`, or a time
        limit that is not positive and finite.
    """

    trial_id: int
    peg: str
    parameters: ImpedanceParameters
    timeout_s: float = 60.0

    def __post_init__(self) -> None:
        if not isinstance(self.parameters, ImpedanceParameters):
            raise InvalidRequestError(f"parameters must be an ImpedanceParameters, got "
                                      f"{type(self.parameters).__name__}")
        validate_peg(self.peg)
        timeout_s = self.timeout_s
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0.0
                and math.isfinite(timeout_s)):
            raise InvalidRequestError(f"timeout_s must be positive and finite, got {timeout_s}")


@dataclass(frozen=True)
class WrenchSample:
    """External wrench at the TCP, in the task frame: N and Nm, ``t_s`` since trial start."""

    t_s: float
    force: tuple[float, float, float]
    torque: tuple[float, float, float]
    tcp_z_m: float = math.nan


#: Value types a backend option can have (those of a ROS parameter).
OptionValue = bool | int | float | str


@dataclass(frozen=True)
class BackendOption:
    """One setting a backend takes when it is opened by name (the bridge's parameters).

    ``default`` is the value when opened by name (its Python type is the option's type);
    ``min_value``/``max_value`` an inclusive range of a number; a ``required`` string option
    has no usable empty value.
    """

    name: str
    default: OptionValue
    help: str
    min_value: float | None = None
    max_value: float | None = None
    required: bool = False

    @property
    def value_type(self) -> type[OptionValue]:
        """The option's type: that of its default."""
        return type(self.default)


#: The options every simulated stand-in (sim, replay, physics) takes.
STAND_IN_OPTIONS: Final[tuple[BackendOption, ...]] = (
    BackendOption("seed", 0, "seed of the simulated robot", 0, 2**31 - 1),
    BackendOption("time_scale", 1.0, "simulated time per wall time: 1 = real time, 0 = as fast "
                  "as possible", 0.0, 1000.0),
    BackendOption("wrench_rate_hz", 100.0, "wrench samples per second of trial time; 0 streams "
                  "none", 0.0, 1000.0),
    BackendOption("force_limit_n", 55.0, "insertion stops at this force along tool z, N",
                  1.0, 150.0),
)


def check_stand_in_options(time_scale: float, wrench_rate_hz: float,
                           force_limit_n: float) -> None:
    """Check the options every simulated stand-in (sim, replay, physics) shares.

    :raises ValueError: naming the option that is out of range or not finite.
    """
    if not (time_scale >= 0.0 and math.isfinite(time_scale)):
        raise ValueError(f"time_scale must be finite and >= 0, got {time_scale}")
    if not (wrench_rate_hz >= 0.0 and math.isfinite(wrench_rate_hz)):
        raise ValueError(f"wrench_rate_hz must be finite and >= 0, got {wrench_rate_hz}")
    if not (force_limit_n > 0.0 and math.isfinite(force_limit_n)):
        raise ValueError(f"force_limit_n must be positive and finite, got {force_limit_n}")


@dataclass(frozen=True)
class RobotSideResult:
    """What a backend hook returns when a trial ends on the robot side."""

    outcome: Outcome
    detail: str
    duration_s: float
    insertion_depth_m: float
    final_z_m: float
    #: Wrench samples the robot side says it streamed (None: not reported; sim: all received).
    expected_samples: int | None = None
    #: False when the trial never reached the robot (no connection, or refused before start).
    started: bool = True
    #: True when REJECTED because the request itself can never run (robot-side range check).
    invalid: bool = False


@dataclass(frozen=True)
class BackendResult:
    """The full result of one trial as reported to callers."""

    trial_id: int
    peg: str
    parameters: ImpedanceParameters
    outcome: Outcome
    detail: str
    duration_s: float
    insertion_depth_m: float
    final_z_m: float
    peak_force: tuple[float, float, float]
    peak_torque: tuple[float, float, float]
    wrench_samples: int
    backend: str
    #: Samples the robot side reported streaming; equals ``wrench_samples`` when none was lost.
    expected_samples: int = 0
    #: False when the trial never reached the robot (see :class:`RobotSideResult`).
    started: bool = True
    #: True when the robot side refused the request as invalid (see :class:`RobotSideResult`).
    invalid: bool = False

    @property
    def samples_complete(self) -> bool:
        """True when every wrench sample the robot streamed was received."""
        return self.wrench_samples == self.expected_samples


WrenchCallback = Callable[[WrenchSample], None]


@dataclass
class Pacer:
    """Paces a simulated stand-in (sim, replay, physics) against wall time for one trial.

    Simulated time is released at ``time_scale`` wall seconds per simulated second, counted
    from ``started`` (``time.monotonic()``, default: when the pacer is made); 0 means as fast as
    possible.
    """

    request: TrialRequest
    time_scale: float
    abort_event: threading.Event
    #: ``time.monotonic()`` value at which the trial's time limit passes.
    deadline: float
    started: float = field(default_factory=time.monotonic)

    def wait_until(self, sim_t: float) -> bool:
        """Wait until simulated time ``sim_t`` is due, at most until the deadline.

        :returns: True when the abort event was set during the wait.
        """
        if self.time_scale <= 0.0:
            return False
        due = self.started + sim_t * self.time_scale
        now = time.monotonic()
        return due > now and self.abort_event.wait(min(due, self.deadline) - now)

    def check_deadline(self, sim_t: float) -> None:
        """:raises RobotTimeoutError: the trial's time limit has passed (at simulated ``sim_t``)."""
        if time.monotonic() > self.deadline:
            raise RobotTimeoutError(
                f"trial {self.request.trial_id} passed its {self.request.timeout_s:g} s limit at "
                f"simulated t={sim_t:.2f} s")


@dataclass
class _PeakTracker:
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    torque: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    count: int = 0

    def add(self, sample: WrenchSample) -> None:
        self.count += 1
        for axis in range(3):
            if abs(sample.force[axis]) > abs(self.force[axis]):
                self.force[axis] = sample.force[axis]
            if abs(sample.torque[axis]) > abs(self.torque[axis]):
                self.torque[axis] = sample.torque[axis]


class FriSessionState(Protocol):
    """A robot application's FRI session as a backend reports it (sunrise: ``FriStatus``)."""

    @property
    def state(self) -> str:
        """Session state name; ``"error"`` when the session failed."""
        ...

    def describe(self) -> str:
        """One line for a log."""
        ...

    def diagnostic_values(self) -> dict[str, str]:
        """Key/value pairs for ``/diagnostics``."""
        ...


@runtime_checkable
class ReportsFriStatus(Protocol):
    """Capability of a backend that knows the robot application's FRI session (sunrise)."""

    @property
    def fri_status(self) -> FriSessionState | None:
        """The session as last reported; None while not known (not connected)."""
        ...


@dataclass(frozen=True)
class RobotApplication:
    """The robot-side application as it introduced itself (sunrise: its ``WELCOME``)."""

    name: str
    protocol_version: int


@runtime_checkable
class ReportsRobotApplication(Protocol):
    """Capability of a backend that talks to an application on the robot (sunrise)."""

    @property
    def robot_application(self) -> RobotApplication | None:
        """The application as it last introduced itself; None before the first handshake."""
        ...


class RobotBackend(ABC):
    """Runs impedance trials on a robot or a stand-in. Thread-safe ``abort`` and ``close``.

    A subclass describes itself for the registry (``robot/registry.py``): ``name``, a one-line
    ``summary`` and the ``options`` its constructor takes when opened by name.
    """

    #: Registry name of the backend (``sim``, ``sunrise``, ``replay``, ``physics``).
    name: ClassVar[str] = "abstract"
    #: One line saying what the backend is (``--backend`` help).
    summary: ClassVar[str] = ""
    #: Constructor keyword options when opened by name (the bridge declares them).
    options: ClassVar[tuple[BackendOption, ...]] = ()
    # Class-level default so that a half-built instance never runs _close().
    _closed: bool = True

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._busy = False
        self._abort_event = threading.Event()
        self._closed = False

    # --- public API -----------------------------------------------------------------------------
    def run_trial(self, request: TrialRequest,
                  on_wrench: WrenchCallback | None = None) -> BackendResult:
        """Run one trial, calling ``on_wrench`` for each streamed sample, and report it.

        ``request`` is valid by construction (:class:`TrialRequest`). A lost connection or a
        timeout ends the trial as ABORTED.

        :raises RobotBusyError: a trial is already running.
        :raises BackendClosedError: the backend was closed.
        :raises RobotConfigurationError: the robot refused this PC's configuration for good
            (:attr:`configuration_error`); the trial never started.
        """
        self._claim()
        peaks = _PeakTracker()

        def emit(sample: WrenchSample) -> None:
            peaks.add(sample)
            if on_wrench is not None:
                on_wrench(sample)

        try:
            end = self._run_hook(request, emit)
        finally:
            with self._lock:
                self._busy = False
        if self._abort_event.is_set() and end.outcome is not Outcome.ABORTED:
            end = dataclasses.replace(end, outcome=Outcome.ABORTED, detail="aborted")
        expected = peaks.count if end.expected_samples is None else end.expected_samples
        return BackendResult(
            trial_id=request.trial_id, peg=request.peg, parameters=request.parameters,
            outcome=end.outcome, detail=end.detail, duration_s=end.duration_s,
            insertion_depth_m=end.insertion_depth_m, final_z_m=end.final_z_m,
            peak_force=(peaks.force[0], peaks.force[1], peaks.force[2]),
            peak_torque=(peaks.torque[0], peaks.torque[1], peaks.torque[2]),
            wrench_samples=peaks.count, backend=self.name, expected_samples=expected,
            started=end.started, invalid=end.invalid)

    def _claim(self) -> None:
        """Take the one trial slot and clear a previous abort.

        :raises BackendClosedError: the backend was closed.
        :raises RobotBusyError: a trial is already running.
        """
        with self._lock:
            if self._closed:
                raise BackendClosedError(f"{self.name} backend is closed")
            if self._busy:
                raise RobotBusyError(f"{self.name} backend is already running a trial")
            self._busy = True
            self._abort_event.clear()

    def _run_hook(self, request: TrialRequest, emit: WrenchCallback) -> RobotSideResult:
        """The hook's result, with a lost link or a timeout turned into an ABORTED end."""
        started = time.monotonic()
        try:
            return self._run_trial(request, emit, self._abort_event, started + request.timeout_s)
        except RobotHaltedError as error:  # it says so itself: "robot halted: <reason> ..."
            return RobotSideResult(Outcome.ABORTED, str(error), time.monotonic() - started,
                                   math.nan, math.nan, started=False)
        except RobotUnreachableError as error:
            return RobotSideResult(Outcome.ABORTED, f"robot unreachable: {error}",
                                   time.monotonic() - started, math.nan, math.nan, started=False)
        except RobotConnectionError as error:
            return RobotSideResult(Outcome.ABORTED, f"connection lost: {error}",
                                   time.monotonic() - started, math.nan, math.nan)
        except RobotTimeoutError as error:
            return RobotSideResult(Outcome.ABORTED, f"timeout: {error}",
                                   time.monotonic() - started, math.nan, math.nan)

    def abort(self) -> None:
        """Ask the running trial (if any) to stop; it then reports ABORTED. Safe from any thread."""
        self._abort_event.set()
        self._on_abort()

    @property
    def busy(self) -> bool:
        """True while a trial runs."""
        return self._busy

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def configuration_error(self) -> RobotConfigurationError | None:
        """The robot's final refusal of this PC's configuration (e.g. the shared secret), once
        it came: no trial can run until a person fixes it. None for backends without a robot
        link, and while there is none."""
        return None

    @property
    def connection_state(self) -> ConnectionState:
        """Connection state for diagnostics; backends with a link override this."""
        return ConnectionState.CLOSED if self._closed else ConnectionState.CONNECTED

    def close(self) -> None:
        """Abort a running trial and release resources. Safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._abort_event.set()
        self._on_abort()
        self._close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        if not self._closed:
            warnings.warn(f"{type(self).__name__} was never closed", ResourceWarning, stacklevel=2)
            # Nothing can be reported from a finaliser.
            with contextlib.suppress(Exception):
                self.close()

    # --- hooks ----------------------------------------------------------------------------------
    @abstractmethod
    def _run_trial(self, request: TrialRequest, emit: WrenchCallback,
                   abort_event: threading.Event, deadline: float) -> RobotSideResult:
        """Run the trial until it ends, ``abort_event`` is set or ``deadline``.

        ``deadline`` is a ``time.monotonic()`` value. Raise :class:`RobotConnectionError` when
        the link is lost and :class:`RobotTimeoutError` when the deadline passes.
        """

    def _on_abort(self) -> None:  # noqa: B027 - optional hook, nothing to do by default
        """Forward an abort to the robot side (optional hook; called from any thread)."""

    def _close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release the backend's resources (called once)."""
