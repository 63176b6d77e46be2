"""Exceptions of the robot backends."""

from __future__ import annotations

from pegimp_ros.core.errors import PegimpError


class RobotError(PegimpError):
    """Base class of every robot backend error."""


class BackendNotFoundError(RobotError, LookupError):
    """No backend is registered under the requested name."""


class RobotConnectionError(RobotError, ConnectionError):
    """The robot cannot be reached, or the connection was lost."""


class RobotTimeoutError(RobotError, TimeoutError):
    """The robot did not answer in time."""


class ProtocolError(RobotError):
    """The robot side sent something that does not follow the protocol."""


class RobotBusyError(RobotError):
    """A trial is already running on this backend."""


class BackendClosedError(RobotError):
    """The backend was closed."""


class InvalidRequestError(RobotError, ValueError):
    """A trial request that can never run (e.g. a non-finite or negative time limit)."""


class RobotUnreachableError(RobotConnectionError):
    """No connection to the robot side: the trial never reached the robot."""


class RobotHaltedError(RobotUnreachableError):
    """The robot application is halted after a motion error: it refuses every trial until a
    person resumes it on the smartPAD. Like an unreachable robot, the trial never started and
    the campaign waits (its status says ``robot halted: <reason>``; ``--max-outage`` applies)."""


class RobotUnreachableTimeoutError(RobotUnreachableError, RobotTimeoutError):
    """No connection to the robot side in time: the trial never reached the robot."""


class RobotConfigurationError(RobotError):
    """The robot refused this PC's configuration for good (a wrong shared secret, another
    protocol version): not an outage. No trial can run and retrying cannot help; a person must
    fix the configuration. The message is one line naming what was refused."""


class BackendOptionError(RobotError, ValueError):
    """A backend option without a usable value, or declared differently by two backends."""
