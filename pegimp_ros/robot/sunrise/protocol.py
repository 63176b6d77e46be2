"""Codec of the Sunrise command channel, protocol version 4 (see ``docs/sunrise_protocol.md``).

ROS-free. :func:`encode` turns a message object into one ``\\n``-terminated US-ASCII line,
:func:`decode` turns one line (without its ``\\n``) back into a message object, and
:class:`LineReader` reassembles lines from TCP segments and rejects oversized ones. Encoding a
:class:`RunTrial` re-validates its parameter set through :mod:`pegimp_ros.core.impedance`, so an
invalid set can never be serialised: the last guard before the robot's socket.
"""

from __future__ import annotations

import math
import os
import re
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, TypeAlias

from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    ImpedanceError,
    ImpedanceParameters,
    check_value,
    validate_peg,
)
from pegimp_ros.robot.base import WrenchSample
from pegimp_ros.robot.errors import ProtocolError

#: Protocol version spoken by this codec (2: HELLO carries the shared secret; 3: WELCOME and
#: STATUS report the robot's FRI session; 4: they report the robot state, and ``RUN`` may be
#: refused ``halted``).
PROTOCOL_VERSION: Final = 4
#: Application name the PC sends in ``HELLO``.
CLIENT_APP: Final = "pegimp"
#: Maximum line length in bytes, including the terminating ``\n``.
MAX_LINE_BYTES: Final = 1024
#: Largest request id; ids wrap to 1 after it.
MAX_REQUEST_ID: Final = 2**31 - 1
#: Largest trial id (Java ``long``).
MAX_TRIAL_ID: Final = 2**63 - 1
#: Upper limit of a trial's robot-side timeout, s.
MAX_TRIAL_TIMEOUT_S: Final = 3600.0
#: Outcome tokens of ``RESULT``.
OUTCOMES: Final = ("success", "partial", "failure", "aborted")
#: Rotational-damping modes reported in ``RESULT``.
ROT_DAMPING_MODES: Final = ("fixed", "original")
#: Error codes of ``ERROR`` replies.
ERROR_CODES: Final = ("version", "handshake", "auth", "bad_request", "line_too_long",
                      "invalid_parameters", "busy", "halted", "internal")
#: Robot states of ``WELCOME`` and ``STATUS``: ``ready`` runs trials; ``halted`` (after a motion
#: error) refuses every ``RUN`` with ``ERROR <id> halted <reason>`` until an operator resumes it
#: on the smartPAD.
ROBOT_STATES: Final = ("ready", "halted")
#: Environment variable naming a file whose first line is the shared secret (preferred).
SECRET_FILE_ENV: Final = "PEGIMP_SUNRISE_SECRET_FILE"
#: Environment variable holding the shared secret itself.
SECRET_ENV: Final = "PEGIMP_SUNRISE_SECRET"
#: The robot application's own limits (``sunrise/src/pegimp/sunrise/RobotLimits.java``; a test
#: keeps both equal). The robot enforces them whatever the PC sends.
ROBOT_LIMITS: Final[Mapping[str, float]] = {
    "MAX_TRIAL_TIMEOUT_S": MAX_TRIAL_TIMEOUT_S,
    "MAX_FORCE_N": 80.0,
    "WORKSPACE_XY_MM": 100.0,
    "WORKSPACE_DOWN_MM": 200.0,
    "WORKSPACE_UP_MM": 10.0,
    "MAX_LIFT_MM": 175.0,
    "LIFT_TIMEOUT_S": 30.0,
}
#: Verbs a client may send after the handshake, with their field counts.
CLIENT_VERBS: Final = {"RUN": 13, "ABORT": 3, "PING": 2, "PONG": 2, "STATUS": 2}
#: FRI session states a robot side reports: ``none`` (FRI not configured), ``opening``, the
#: controller's own states (lower case), ``closed`` (closed by the application), ``error``
#: (opening or querying the session failed; the text says why).
FRI_STATES: Final = ("none", "opening", "idle", "monitoring_wait", "monitoring_ready",
                     "commanding_wait", "commanding_active", "closed", "error")
#: FRI connection qualities (the controller's, lower case; ``-``: not known).
FRI_QUALITIES: Final = ("-", "poor", "fair", "good", "excellent")
#: Largest FRI send period a robot side may report, ms (0: no session).
MAX_FRI_PERIOD_MS: Final = 1000

_NUMBER = re.compile(r"[-+]?[0-9]+(\.[0-9]+)?([eE][-+]?[0-9]+)?\Z")
_ID = re.compile(r"(0|[1-9][0-9]{0,18})\Z")
_TOKEN = re.compile(r"[A-Za-z0-9_.:=/+-]{1,64}\Z")
_PRINTABLE = re.compile(r"[\x20-\x7e]*\Z")
_NON_PRINTABLE = re.compile(r"[^\x20-\x7e]")
_NON_TOKEN = re.compile(r"[^A-Za-z0-9_.:=/+-]")
_SECRET = re.compile(r"[A-Za-z0-9_.:=/+-]{16,64}\Z")


class MalformedLineError(ProtocolError, ValueError):
    """A line that does not follow the protocol grammar.

    ``request_id`` is the id of the request if it could be read, else 0.
    """

    def __init__(self, message: str, request_id: int = 0) -> None:
        super().__init__(message)
        self.request_id = request_id


class LineTooLongError(MalformedLineError):
    """A line longer than :data:`MAX_LINE_BYTES`."""


class InvalidParametersError(MalformedLineError):
    """A ``RUN`` line whose parameter set, peg or timeout fails the range check."""


class SecretError(PegimpError, ValueError):
    """No usable shared secret (the message names the source, never the value)."""


def check_secret(secret: str, source: str = "the secret") -> str:
    """Return ``secret`` if it is 16-64 characters of ``[A-Za-z0-9_.:=/+-]``.

    :raises SecretError: otherwise (without showing the value).
    """
    if not _SECRET.match(secret):
        raise SecretError(f"{source} must be 16 to 64 characters of A-Z a-z 0-9 _ . : = / + - "
                          f"(got {len(secret)} characters)")
    return secret


def load_secret(secret_file: str | os.PathLike[str] | None = None,
                environ: Mapping[str, str] | None = None) -> str:
    """The shared secret of the Sunrise channel, never from a command line.

    Taken from ``secret_file`` if given, else from the file named by
    ``$PEGIMP_SUNRISE_SECRET_FILE``, else from ``$PEGIMP_SUNRISE_SECRET``; a file's first line
    counts, surrounding white space removed.

    :raises SecretError: none configured, the file cannot be read, or the value is unusable.
    """
    return resolve_secret(secret_file, environ)[0]


def resolve_secret(secret_file: str | os.PathLike[str] | None = None,
                   environ: Mapping[str, str] | None = None) -> tuple[str, str]:
    """The shared secret as :func:`load_secret` finds it, and where it came from, for messages
    (e.g. ``the file /etc/pegimp/sunrise.secret (secret_file)``, ``$PEGIMP_SUNRISE_SECRET``).

    :raises SecretError: as :func:`load_secret`.
    """
    env = os.environ if environ is None else environ
    path = secret_file if secret_file else env.get(SECRET_FILE_ENV) or None
    if path:
        try:
            text = Path(path).read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError) as error:
            raise SecretError(f"cannot read the Sunrise secret file {os.fspath(path)}: "
                              f"{getattr(error, 'strerror', None) or error}") from error
        first = text.splitlines()[0].strip() if text.strip() else ""
        named_by = "secret_file" if secret_file else f"${SECRET_FILE_ENV}"
        return (check_secret(first, f"the secret in {os.fspath(path)}"),
                f"the file {os.fspath(path)} ({named_by})")
    value = env.get(SECRET_ENV)
    if value is None or not value.strip():
        raise SecretError(f"no Sunrise secret: set {SECRET_FILE_ENV} to a file holding it (or "
                          f"{SECRET_ENV}), or give a secret file")
    return check_secret(value.strip(), f"${SECRET_ENV}"), f"${SECRET_ENV}"


# --- messages -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Hello:
    """``HELLO <app> <version> <secret>``: the client's first line (the secret is not shown)."""

    app: str = CLIENT_APP
    version: int = PROTOCOL_VERSION
    secret: str = field(default="", repr=False)


@dataclass(frozen=True)
class FriStatus:
    """The robot application's FRI monitoring session as ``WELCOME`` and ``STATUS`` report it:
    ``<state> <client> <period_ms> <quality> [<text>]``.

    ``client`` is the PC's FRI address ``ip:port`` (``-`` without FRI), ``period_ms`` the send
    period (0 without FRI), ``text`` a free-text reason (e.g. why opening failed).
    """

    state: str = "none"
    client: str = "-"
    period_ms: int = 0
    quality: str = "-"
    text: str = ""

    def diagnostic_values(self) -> dict[str, str]:
        """Key/values for ``/diagnostics``."""
        return {"fri_state": self.state, "fri_client": self.client,
                "fri_send_period_ms": str(self.period_ms), "fri_quality": self.quality,
                "fri_detail": self.text}

    def describe(self) -> str:
        """One line for logs, e.g. ``monitoring_ready (quality good) to 10.0.0.5:30200 every
        5 ms``."""
        if self.state == "none":
            return "none (FRI not configured on the robot)"
        line = f"{self.state} (quality {self.quality}) to {self.client} every {self.period_ms} ms"
        return f"{line}: {self.text}" if self.text else line


@dataclass(frozen=True)
class Welcome:
    """``WELCOME <app> <version> <robot_state> <fri...>``: handshake accepted; ``fri`` is None
    only for a ``WELCOME`` of another protocol version (then the client refuses it)."""

    app: str
    version: int = PROTOCOL_VERSION
    fri: FriStatus | None = FriStatus()
    robot_state: str = "ready"


@dataclass(frozen=True)
class StatusRequest:
    """``STATUS <id>``: the client asks for the robot side's status."""

    request_id: int


@dataclass(frozen=True)
class Status:
    """``STATUS <id> <robot_state> <fri...>``: the robot side's answer to ``STATUS <id>``."""

    request_id: int
    fri: FriStatus
    robot_state: str = "ready"


@dataclass(frozen=True)
class RunTrial:
    """``RUN``: run one trial with a validated parameter set."""

    request_id: int
    trial_id: int
    peg: str
    timeout_s: float
    parameters: ImpedanceParameters


@dataclass(frozen=True)
class Accepted:
    """``ACCEPTED <id> <trial>``: the robot accepted the trial and starts moving."""

    request_id: int
    trial_id: int


@dataclass(frozen=True)
class Wrench:
    """``W``: one streamed wrench sample of the trial started by ``request_id``."""

    request_id: int
    sample: WrenchSample


@dataclass(frozen=True)
class Result:
    """``RESULT``: the trial started by ``request_id`` ended."""

    request_id: int
    outcome: str
    insertion_depth_m: float
    final_z_m: float
    duration_s: float
    samples: int
    rot_damping: str
    break_condition: str
    detail: str = ""


@dataclass(frozen=True)
class Abort:
    """``ABORT <id> <run_id>``: stop the trial started by ``run_id``."""

    request_id: int
    run_id: int


@dataclass(frozen=True)
class Ok:
    """``OK <id>``: abort accepted."""

    request_id: int


@dataclass(frozen=True)
class Ping:
    """``PING <id>``: heartbeat request."""

    request_id: int


@dataclass(frozen=True)
class Pong:
    """``PONG <id>``: heartbeat answer."""

    request_id: int


@dataclass(frozen=True)
class Error:
    """``ERROR <id> <code> <text>``: request ``request_id`` refused (0: not attributable)."""

    request_id: int
    code: str
    text: str = ""


Message: TypeAlias = (Hello | Welcome | RunTrial | Accepted | Wrench | Result | Abort | Ok | Ping
                      | Pong | Error | StatusRequest | Status)


# --- field helpers ------------------------------------------------------------------------------
def _fmt_num(value: float, name: str) -> str:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {number}")
    return repr(number)


def _fmt_meas(value: float, name: str) -> str:
    number = float(value)
    if math.isnan(number):
        return "nan"
    if math.isinf(number):
        raise ValueError(f"{name} must be finite or NaN, got {number}")
    return repr(number)


def _fmt_id(value: int, name: str, low: int = 1, high: int = MAX_REQUEST_ID) -> str:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return str(value)


def _fmt_token(value: str, name: str) -> str:
    if not _TOKEN.match(value):
        raise ValueError(f"{name} must match {_TOKEN.pattern[:-2]}, got {value!r}")
    return value


def sanitize_text(text: str, limit: int = 400) -> str:
    """Return ``text`` as printable ASCII of at most ``limit`` characters (others become ``?``)."""
    return _NON_PRINTABLE.sub("?", text)[:limit]


def sanitize_token(text: str) -> str:
    """Return ``text`` as a valid ``<token>`` (``none`` for empty text)."""
    token = _NON_TOKEN.sub("_", text)[:64]
    return token or "none"


def _parse_num(token: str, name: str, request_id: int = 0) -> float:
    if not _NUMBER.match(token):
        raise MalformedLineError(f"{name}: {token!r} is not a finite decimal number", request_id)
    return float(token)


def _parse_meas(token: str, name: str, request_id: int = 0) -> float:
    if token.lower() == "nan":
        return math.nan
    return _parse_num(token, name, request_id)


def _parse_int(token: str, name: str, high: int, low: int = 0, request_id: int = 0) -> int:
    if not _ID.match(token):
        raise MalformedLineError(f"{name}: {token!r} is not a decimal integer", request_id)
    value = int(token)
    if not low <= value <= high:
        raise MalformedLineError(f"{name} {value} outside [{low}, {high}]", request_id)
    return value


def _parse_token(token: str, name: str, request_id: int = 0) -> str:
    if not _TOKEN.match(token):
        raise MalformedLineError(f"{name}: {token!r} is not a valid token", request_id)
    return token


# --- encoding -----------------------------------------------------------------------------------
def encode(message: Message) -> bytes:
    """Encode ``message`` as one ``\\n``-terminated US-ASCII line.

    :raises pegimp_ros.core.impedance.ImpedanceError: a :class:`RunTrial` with an invalid
        parameter set or peg (nothing is produced).
    :raises ValueError: a field outside the protocol's grammar, or a line over the limit.
    """
    line = _encode_fields(message)
    data = (line + "\n").encode("ascii")
    if len(data) > MAX_LINE_BYTES:
        raise ValueError(f"encoded line is {len(data)} bytes, limit {MAX_LINE_BYTES}")
    return data


def _encode_fields(message: Message) -> str:
    if isinstance(message, RunTrial):
        return _encode_run(message)
    if isinstance(message, Wrench):
        return _encode_wrench(message)
    if isinstance(message, Result):
        return _encode_result(message)
    if isinstance(message, Error):
        if message.code not in ERROR_CODES:
            raise ValueError(f"error code must be one of {', '.join(ERROR_CODES)}")
        if not _PRINTABLE.match(message.text):
            raise ValueError("error text must be printable ASCII")
        line = f"ERROR {_fmt_id(message.request_id, 'request_id', 0)} {message.code}"
        return f"{line} {message.text}" if message.text else line
    if isinstance(message, (Hello, Welcome)):
        verb = "HELLO" if isinstance(message, Hello) else "WELCOME"
        line = (f"{verb} {_fmt_token(message.app, 'app')} "
                f"{_fmt_id(message.version, 'version', 1, MAX_REQUEST_ID)}")
        if isinstance(message, Hello) and message.secret:
            line += " " + check_secret(message.secret)
        if isinstance(message, Welcome) and message.fri is not None:
            line += f" {_fmt_robot_state(message.robot_state)} {_encode_fri(message.fri)}"
        return line
    if isinstance(message, Status):
        return (f"STATUS {_fmt_id(message.request_id, 'request_id')} "
                f"{_fmt_robot_state(message.robot_state)} {_encode_fri(message.fri)}")
    if isinstance(message, Accepted):
        return (f"ACCEPTED {_fmt_id(message.request_id, 'request_id')} "
                f"{_fmt_id(message.trial_id, 'trial_id', 0, MAX_TRIAL_ID)}")
    if isinstance(message, Abort):
        return (f"ABORT {_fmt_id(message.request_id, 'request_id')} "
                f"{_fmt_id(message.run_id, 'run_id')}")
    if isinstance(message, (Ok, Ping, Pong, StatusRequest)):
        verb = {Ok: "OK", Ping: "PING", Pong: "PONG", StatusRequest: "STATUS"}[type(message)]
        return f"{verb} {_fmt_id(message.request_id, 'request_id')}"
    raise TypeError(f"not a protocol message: {message!r}")


def _encode_run(message: RunTrial) -> str:
    if not isinstance(message.parameters, ImpedanceParameters):
        raise ImpedanceError("RUN needs an ImpedanceParameters value")
    # Check every value again: the last guard before the robot's socket (an ImpedanceParameters
    # is valid by construction, but one can be forged around its constructor).
    checked = [check_value(n, v) for n, v in zip(PARAMETER_NAMES, message.parameters.as_tuple())]
    peg = validate_peg(message.peg)
    timeout = float(message.timeout_s)
    if not (0.0 < timeout <= MAX_TRIAL_TIMEOUT_S):
        raise ValueError(f"timeout_s must be in (0, {MAX_TRIAL_TIMEOUT_S:g}], got {timeout}")
    values = " ".join(_fmt_num(v, n) for n, v in zip(PARAMETER_NAMES, checked))
    return (f"RUN {_fmt_id(message.request_id, 'request_id')} "
            f"{_fmt_id(message.trial_id, 'trial_id', 0, MAX_TRIAL_ID)} {peg} "
            f"{_fmt_num(timeout, 'timeout_s')} {values}")


def _fmt_robot_state(state: str) -> str:
    if state not in ROBOT_STATES:
        raise ValueError(f"robot state must be one of {', '.join(ROBOT_STATES)}, got {state!r}")
    return state


def _encode_fri(fri: FriStatus) -> str:
    if fri.state not in FRI_STATES:
        raise ValueError(f"FRI state must be one of {', '.join(FRI_STATES)}, got {fri.state!r}")
    if fri.quality not in FRI_QUALITIES:
        raise ValueError(f"FRI quality must be one of {', '.join(FRI_QUALITIES)}")
    if not _PRINTABLE.match(fri.text):
        raise ValueError("FRI text must be printable ASCII")
    line = (f"{fri.state} {_fmt_token(fri.client, 'fri_client')} "
            f"{_fmt_id(fri.period_ms, 'fri_period_ms', 0, MAX_FRI_PERIOD_MS)} {fri.quality}")
    return f"{line} {fri.text}" if fri.text else line


def _encode_wrench(message: Wrench) -> str:
    sample = message.sample
    fields = [_fmt_num(sample.t_s, "t_s")]
    fields += [_fmt_meas(v, "force") for v in sample.force]
    fields += [_fmt_meas(v, "torque") for v in sample.torque]
    fields.append(_fmt_meas(sample.tcp_z_m, "tcp_z_m"))
    return f"W {_fmt_id(message.request_id, 'request_id')} {' '.join(fields)}"


def _encode_result(message: Result) -> str:
    if message.outcome not in OUTCOMES:
        raise ValueError(f"outcome must be one of {', '.join(OUTCOMES)}, got "
                         f"{message.outcome!r}")
    if message.rot_damping not in ROT_DAMPING_MODES:
        raise ValueError(f"rot_damping must be one of {', '.join(ROT_DAMPING_MODES)}")
    text = message.detail
    if not _PRINTABLE.match(text):
        raise ValueError("detail must be printable ASCII")
    line = (f"RESULT {_fmt_id(message.request_id, 'request_id')} {message.outcome} "
            f"{_fmt_meas(message.insertion_depth_m, 'insertion_depth_m')} "
            f"{_fmt_meas(message.final_z_m, 'final_z_m')} "
            f"{_fmt_num(message.duration_s, 'duration_s')} "
            f"{_fmt_id(message.samples, 'samples', 0, MAX_TRIAL_ID)} {message.rot_damping} "
            f"{_fmt_token(message.break_condition, 'break_condition')}")
    return f"{line} {text}" if text else line


# --- decoding -----------------------------------------------------------------------------------
_FIELD_COUNTS: Final = {
    "HELLO": 3, "RUN": 13, "ACCEPTED": 3, "W": 10, "ABORT": 3,
    "OK": 2, "PING": 2, "PONG": 2, "STATUS": 2,
}


#: Messages that carry only a request id, by verb.
_ID_ONLY: Final[dict[str, type[Ok] | type[Ping] | type[Pong] | type[StatusRequest]]] = {
    "OK": Ok, "PING": Ping, "PONG": Pong, "STATUS": StatusRequest}


def decode(line: str | bytes) -> Message:
    """Decode one line (without its ``\\n``; one trailing ``\\r`` is tolerated).

    :raises InvalidParametersError: a well-formed ``RUN`` whose parameters, peg or timeout fail
        the range check (``request_id`` says which request to refuse).
    :raises MalformedLineError: anything else that does not follow the grammar.
    """
    if isinstance(line, bytes):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError as error:
            raise MalformedLineError("line is not US-ASCII") from error
    if line.endswith("\r"):
        line = line[:-1]
    if len(line) + 1 > MAX_LINE_BYTES:
        raise LineTooLongError(f"line of {len(line) + 1} bytes exceeds {MAX_LINE_BYTES}")
    if not _PRINTABLE.match(line):
        raise MalformedLineError("line contains control or non-ASCII characters")
    if not line:
        raise MalformedLineError("empty line")
    verb, _, rest = line.partition(" ")
    if verb in ("RESULT", "ERROR"):
        return _decode_with_text(verb, rest)
    if verb == "WELCOME" or (verb == "STATUS" and rest.count(" ") >= 5):
        return _decode_fri_line(verb, rest)
    if verb not in _FIELD_COUNTS:
        raise MalformedLineError(f"unknown verb {verb[:32]!r}")
    fields = line.split(" ")
    request_id = 0
    if verb != "HELLO" and len(fields) > 1 and _ID.match(fields[1]):
        request_id = int(fields[1]) if int(fields[1]) <= MAX_REQUEST_ID else 0
    if verb == "HELLO" and len(fields) == 4 and fields[3]:
        return Hello(_parse_token(fields[1], "app"),
                     _parse_int(fields[2], "version", MAX_REQUEST_ID, 1), fields[3])
    if len(fields) != _FIELD_COUNTS[verb] or "" in fields:
        raise MalformedLineError(
            f"{verb} needs {_FIELD_COUNTS[verb] - 1} single-space-separated fields, "
            f"got {len(fields) - 1}", request_id)
    if verb == "HELLO":
        return Hello(_parse_token(fields[1], "app"),
                     _parse_int(fields[2], "version", MAX_REQUEST_ID, 1))
    rid = _parse_int(fields[1], "request_id", MAX_REQUEST_ID, 1)
    if verb == "RUN":
        return _decode_run(rid, fields[2:])
    if verb == "ACCEPTED":
        return Accepted(rid, _parse_int(fields[2], "trial_id", MAX_TRIAL_ID, request_id=rid))
    if verb == "W":
        t_s = _parse_num(fields[2], "t_s", rid)
        v = [_parse_meas(token, "wrench", rid) for token in fields[3:]]
        return Wrench(rid, WrenchSample(t_s, (v[0], v[1], v[2]), (v[3], v[4], v[5]), v[6]))
    if verb == "ABORT":
        return Abort(rid, _parse_int(fields[2], "run_id", MAX_REQUEST_ID, 1, rid))
    return _ID_ONLY[verb](rid)


def decode_request(line: str) -> Message:
    """Decode one line a client sent after the handshake, by the rules both robot-side servers
    follow (``docs/sunrise_protocol.md`` section 4): only ``RUN``, ``ABORT``, ``PING`` and
    ``PONG`` are requests; anything else is malformed with request id 0.

    :raises InvalidParametersError: a ``RUN`` whose parameters, peg or timeout fail the check.
    :raises MalformedLineError: anything else that is not a valid request.
    """
    if not _PRINTABLE.match(line):
        raise MalformedLineError("control or non-ASCII character")
    verb = line.split(" ", 1)[0]
    if verb not in CLIENT_VERBS:
        raise MalformedLineError(f"unknown or unexpected verb {verb[:32]!r}")
    if verb == "STATUS" and line.count(" ") != 1:
        # A client's STATUS is the 2-field request (the 7-field form is the robot's answer).
        fields = line.split(" ")
        rid = int(fields[1]) if len(fields) > 1 and _ID.match(fields[1]) \
            and int(fields[1]) <= MAX_REQUEST_ID else 0
        raise MalformedLineError(f"STATUS needs 1 single-space-separated fields, got "
                                 f"{len(fields) - 1}", rid)
    return decode(line)


def _decode_run(rid: int, fields: list[str]) -> RunTrial:
    trial_id = _parse_int(fields[0], "trial_id", MAX_TRIAL_ID, request_id=rid)
    peg_token = fields[1]
    try:
        timeout = _parse_num(fields[2], "timeout_s", rid)
        values = [_parse_num(token, name, rid) for token, name in zip(fields[3:], PARAMETER_NAMES)]
    except MalformedLineError as error:
        raise InvalidParametersError(str(error), rid) from error
    if not (0.0 < timeout <= MAX_TRIAL_TIMEOUT_S):
        raise InvalidParametersError(
            f"timeout_s {timeout:g} outside (0, {MAX_TRIAL_TIMEOUT_S:g}]", rid)
    try:
        peg = validate_peg(peg_token)
        parameters = ImpedanceParameters.from_sequence(values)
    except ImpedanceError as error:
        raise InvalidParametersError(str(error), rid) from error
    return RunTrial(rid, trial_id, peg, timeout, parameters)


def _decode_fri_line(verb: str, rest: str) -> Welcome | Status:
    """``WELCOME <app> <version> <robot_state> <fri...>`` (a ``WELCOME`` of another version
    decodes with ``fri`` None: the client refuses it by its version) or
    ``STATUS <id> <robot_state> <fri...>``."""
    fixed = 7 if verb == "WELCOME" else 6   # fields before the free text
    parts = rest.split(" ", fixed)
    if "" in parts[:fixed]:
        raise MalformedLineError(f"{verb}: empty field")
    if verb == "WELCOME":
        if len(parts) < 2:
            raise MalformedLineError("WELCOME needs <app> <version> <robot_state> <fri_state> "
                                     "<fri_client> <fri_period_ms> <fri_quality> [text]")
        app = _parse_token(parts[0], "app")
        version = _parse_int(parts[1], "version", MAX_REQUEST_ID, 1)
        try:
            return Welcome(app, version, _decode_fri(parts[3:], "WELCOME"),
                           _parse_robot_state(parts[2:3]))
        except MalformedLineError:
            if version == PROTOCOL_VERSION:
                raise
            return Welcome(app, version, None)   # another version's layout
    rid = _parse_int(parts[0], "request_id", MAX_REQUEST_ID, 1)
    try:
        return Status(rid, _decode_fri(parts[2:], "STATUS"), _parse_robot_state(parts[1:2]))
    except MalformedLineError as error:
        raise MalformedLineError(str(error), rid) from error


def _parse_robot_state(parts: list[str]) -> str:
    if not parts or parts[0] not in ROBOT_STATES:
        raise MalformedLineError(f"robot state must be one of {', '.join(ROBOT_STATES)}")
    return parts[0]


def _decode_fri(parts: list[str], verb: str) -> FriStatus:
    """The FRI block ``<state> <client> <period_ms> <quality> [text]`` (the rest of the line)."""
    if len(parts) < 4:
        raise MalformedLineError(f"{verb} needs <fri_state> <fri_client> <fri_period_ms> "
                                 f"<fri_quality> [text]")
    state, client, period, quality = parts[:4]
    if state not in FRI_STATES:
        raise MalformedLineError(f"unknown FRI state {state[:32]!r}")
    if quality not in FRI_QUALITIES:
        raise MalformedLineError(f"unknown FRI quality {quality[:32]!r}")
    text = " ".join(parts[4:])
    return FriStatus(state, _parse_token(client, "fri_client"),
                     _parse_int(period, "fri_period_ms", MAX_FRI_PERIOD_MS), quality, text)


def _decode_with_text(verb: str, rest: str) -> Message:
    if verb == "ERROR":
        parts = rest.split(" ", 2)
        if len(parts) < 2:
            raise MalformedLineError("ERROR needs <id> <code> [text]")
        rid = _parse_int(parts[0], "request_id", MAX_REQUEST_ID)
        code = _parse_token(parts[1], "code", rid)
        return Error(rid, code, parts[2] if len(parts) == 3 else "")
    parts = rest.split(" ", 8)
    rid = 0
    if parts and _ID.match(parts[0]) and int(parts[0]) <= MAX_REQUEST_ID:
        rid = int(parts[0])
    if len(parts) < 8 or "" in parts[:8]:
        raise MalformedLineError("RESULT needs <id> <outcome> <depth_m> <final_z_m> "
                                 "<duration_s> <samples> <rot_damping> <break> [text]", rid)
    rid = _parse_int(parts[0], "request_id", MAX_REQUEST_ID, 1)
    outcome = parts[1]
    if outcome not in OUTCOMES:
        raise MalformedLineError(f"unknown outcome {outcome[:32]!r}", rid)
    rot_damping = parts[6]
    if rot_damping not in ROT_DAMPING_MODES:
        raise MalformedLineError(f"unknown rot_damping {rot_damping[:32]!r}", rid)
    return Result(
        request_id=rid, outcome=outcome,
        insertion_depth_m=_parse_meas(parts[2], "depth_m", rid),
        final_z_m=_parse_meas(parts[3], "final_z_m", rid),
        duration_s=_parse_num(parts[4], "duration_s", rid),
        samples=_parse_int(parts[5], "samples", MAX_TRIAL_ID, request_id=rid),
        rot_damping=rot_damping,
        break_condition=_parse_token(parts[7], "break", rid),
        detail=parts[8] if len(parts) == 9 else "")


# --- framing ------------------------------------------------------------------------------------
class LineReader:
    """Reassemble ``\\n``-terminated lines from arbitrary byte chunks.

    Feed chunks with :meth:`feed` and take lines with :meth:`next_line`. A line longer than
    ``max_line_bytes`` (including its ``\\n``) raises :class:`LineTooLongError` once, in its
    place; its bytes are discarded up to the next ``\\n`` and reading continues with the line
    after it. At most ``max_line_bytes`` bytes of an incomplete line are ever buffered.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        if max_line_bytes < 2:
            raise ValueError("max_line_bytes must be at least 2")
        self.max_line_bytes = max_line_bytes
        self._buffer = bytearray()
        self._items: deque[bytes | LineTooLongError] = deque()
        self._discarding = False

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        start = 0
        size = len(data)
        while start < size:
            newline = data.find(b"\n", start)
            end = size if newline < 0 else newline
            if not self._discarding:
                self._buffer += data[start:end]
                # The line plus its newline must fit: len(buffer) + 1 <= max_line_bytes.
                if len(self._buffer) >= self.max_line_bytes:
                    self._items.append(LineTooLongError(
                        f"line exceeds {self.max_line_bytes} bytes; discarded up to its newline"))
                    self._buffer.clear()
                    self._discarding = True
            if newline < 0:
                break
            if self._discarding:
                self._discarding = False
            else:
                self._items.append(bytes(self._buffer))
                self._buffer.clear()
            start = newline + 1

    def next_line(self) -> str | None:
        """Return the next complete line without ``\\n`` (and one ``\\r``), or None if none.

        :raises LineTooLongError: in place of an oversized line (once per such line).
        :raises MalformedLineError: a line that is not US-ASCII (the line is skipped).
        """
        if not self._items:
            return None
        item = self._items.popleft()
        if isinstance(item, LineTooLongError):
            raise item
        if item.endswith(b"\r"):
            item = item[:-1]
        try:
            return item.decode("ascii")
        except UnicodeDecodeError as error:
            raise MalformedLineError("line is not US-ASCII") from error

    @property
    def pending_bytes(self) -> int:
        """Bytes of an incomplete line currently buffered."""
        return len(self._buffer)
