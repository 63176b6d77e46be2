"""The cell checked before a campaign (``pegimp check``; ``pegimp campaign`` runs the cheap ones).

ROS-free. Each check returns :class:`Check` lines: ``ok``, ``warn``, ``FAIL`` (with what to do
about it) or ``skip`` (with why). The robot checks speak the Sunrise protocol themselves over
one short connection (:class:`RobotLink`); the FRI checks answer the robot's FRI datagrams with
an :class:`~pegimp_ros.robot.fri.monitor.FriMonitor` on the PC's FRI port; the campaign checks
look at the output directory, the disk and the models. Nothing here prints; the commands do.
docs/check.md lists every check and what to do on FAIL.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import ipaddress
import math
import os
import shutil
import socket
import stat
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Final

from pegimp_ros.robot.errors import RobotConfigurationError, RobotError
from pegimp_ros.robot.sunrise import protocol as p
from pegimp_ros.robot.sunrise.backend import check_welcome

OK: Final = "ok"
WARN: Final = "warn"
FAIL: Final = "FAIL"
SKIP: Final = "skip"
#: FRI qualities good enough for a campaign (the controller's MONITORING_READY needs GOOD).
GOOD_QUALITIES: Final = ("good", "excellent")
#: Wrench rate of the robot application's sampler, Hz (docs/sunrise_protocol.md 5.2).
SUNRISE_WRENCH_RATE_HZ: Final = 200.0
#: Trials of one peg of the paper design (its full factorial).
PAPER_ROWS: Final = 6561
_RECV_BYTES: Final = 65536

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig


@dataclass(frozen=True)
class Check:
    """One line of the report: ``status`` ok/warn/FAIL/skip, ``name`` of the check, ``detail``
    (what was found) and ``fix`` (what to do, for warn and FAIL)."""

    status: str
    name: str
    detail: str
    fix: str = ""
    #: A failure the campaign waits out (robot unreachable, busy, halted), not a final one.
    outage: bool = False

    @property
    def failed(self) -> bool:
        return self.status == FAIL

    def line(self) -> str:
        """``FAIL robot reach: ... -> fix: ...`` (no secret ever)."""
        text = f"{self.status:<4} {self.name}: {self.detail}"
        return f"{text} -> {self.fix}" if self.fix else text

#: ROS_DOMAIN_ID values that work on every PC (docs/deployment.md): each domain has its own
#: UDP ports, and above 101 they run into the ephemeral ports on Linux.
ROS_DOMAIN_IDS: Final = range(0, 102)


def failed(checks: Sequence[Check]) -> bool:
    """True when any check failed."""
    return any(c.failed for c in checks)


# --- the shared secret --------------------------------------------------------------------------
def secret_checks(secret_file: str | None,
                  environ: Mapping[str, str] | None = None) -> tuple[list[Check], str | None, str]:
    """The shared secret as the sunrise backend finds it: ``(checks, secret, source)``; the
    secret is None when it is missing or unusable. A file readable by others is a warning."""
    try:
        secret, source = p.resolve_secret(secret_file or None, environ)
    except p.SecretError as error:
        return [Check(FAIL, "secret", str(error),
                      "make one (docs/sunrise_protocol.md 9), put it in a file only you can "
                      f"read and give --secret-file FILE or set ${p.SECRET_FILE_ENV}; the "
                      "robot's process data pegimp_secret holds the same")], None, ""
    checks = [Check(OK, "secret", f"found in {source}")]
    env = os.environ if environ is None else environ
    path = secret_file or env.get(p.SECRET_FILE_ENV) or ""
    if path:
        info = os.stat(path)
        mode = stat.S_IMODE(info.st_mode)
        if mode & 0o077 or info.st_uid != os.getuid():
            owner = "" if info.st_uid == os.getuid() else f", owned by uid {info.st_uid}"
            checks.append(Check(WARN, "secret file", f"{path} has mode {mode:04o}{owner}: others "
                                "on this PC can read the secret", f"chmod 600 {path} (as its "
                                "owner, the cell user)"))
        else:
            checks.append(Check(OK, "secret file", f"{path} is readable by its owner only "
                                f"({mode:04o})"))
    else:
        checks.append(Check(WARN, "secret file", f"the secret is in ${p.SECRET_ENV}, which "
                            "other processes of this user see",
                            f"keep it in a chmod 600 file named by ${p.SECRET_FILE_ENV}"))
    return checks, secret, source


# --- the robot ----------------------------------------------------------------------------------
class RobotLink:
    """One synchronous connection to the robot application, for the checks (not for trials:
    it never sends ``RUN``). Every read is bounded by ``timeout_s``."""

    def __init__(self, sock: socket.socket, address: str, welcome: p.Welcome,
                 timeout_s: float) -> None:
        self.sock = sock
        self.address = address
        self.welcome = welcome
        self.timeout_s = timeout_s
        self._reader = p.LineReader()
        self._next_id = 0

    def _new_id(self) -> int:
        self._next_id = self._next_id % p.MAX_REQUEST_ID + 1
        return self._next_id

    def _request(self, message: p.Message) -> None:
        self.sock.sendall(p.encode(message))

    def _answer(self, kind: type, request_id: int) -> p.Message:
        """The reply of type ``kind`` with ``request_id``; other lines are skipped (the robot's
        own ``PING`` is answered)."""
        deadline = time.monotonic() + self.timeout_s
        while True:
            while (line := self._next_line()) is not None:
                message = p.decode(line)
                if isinstance(message, p.Ping):
                    self._request(p.Pong(message.request_id))
                elif isinstance(message, kind) and getattr(message, "request_id", 0) == \
                        request_id:
                    return message
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise TimeoutError(f"no {kind.__name__.upper()} {request_id} from "
                                   f"{self.address} within {self.timeout_s:g} s")
            self.sock.settimeout(remaining)
            data = self.sock.recv(_RECV_BYTES)
            if not data:
                raise ConnectionError(f"the Sunrise app at {self.address} closed the connection")
            self._reader.feed(data)

    def _next_line(self) -> str | None:
        while True:
            try:
                return self._reader.next_line()
            except p.MalformedLineError:
                continue

    def ping(self) -> float:
        """One ``PING``/``PONG`` round trip, s."""
        rid = self._new_id()
        started = time.perf_counter()
        self._request(p.Ping(rid))
        self._answer(p.Pong, rid)
        return time.perf_counter() - started

    def status(self) -> p.Status:
        """The robot's ``STATUS``: robot state and FRI session now."""
        rid = self._new_id()
        self._request(p.StatusRequest(rid))
        answer = self._answer(p.Status, rid)
        assert isinstance(answer, p.Status)
        return answer

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


def _reach_failure(address: str, host: str, error: OSError, timeout_s: float) -> Check:
    """The line of a failed TCP connect: refused, no route, timeout or another error."""
    if isinstance(error, socket.timeout):
        return Check(FAIL, "robot reach", f"timeout: no TCP answer from {address} within "
                     f"{timeout_s:g} s", f"check the cable and the cell network, that {host} is "
                     "the controller's KLI address (process data pegimp_bind_address) and that "
                     "no firewall drops the port", outage=True)
    if isinstance(error, ConnectionRefusedError):
        return Check(FAIL, "robot reach", f"refused: nothing listens on {address}",
                     "start the application PegimpTrialApp on the controller (or `pegimp "
                     "fake-sunrise`); --port must be its process data pegimp_port", outage=True)
    if error.errno in (errno.EHOSTUNREACH, errno.ENETUNREACH):
        return Check(FAIL, "robot reach", f"no route to {host}: {error.strerror}",
                     f"give this PC an address on the controller's network (KLI) and check "
                     f"--host {host} (`ip addr`, `ip route get {host}`)", outage=True)
    return Check(FAIL, "robot reach", f"cannot reach {address}: {error.strerror or error}",
                 "check --host and --port against the robot's process data", outage=True)


def open_robot(host: str, port: int, secret: str, secret_source: str,
               timeout_s: float) -> tuple[list[Check], RobotLink | None]:
    """Connect and shake hands within ``timeout_s`` each: the reach, handshake and robot-state
    lines, and the open link (None when a step failed)."""
    address = f"{host}:{port}"
    started = time.perf_counter()
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except socket.gaierror as error:
        return [Check(FAIL, "robot reach", f"cannot resolve {host}: {error.strerror}",
                      "give --host as the controller's address")], None
    except OSError as error:
        return [_reach_failure(address, host, error, timeout_s)], None
    checks = [Check(OK, "robot reach", f"{address} accepts TCP "
                    f"({1000 * (time.perf_counter() - started):.1f} ms)")]
    try:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.sendall(p.encode(p.Hello(secret=secret)))
        link = RobotLink(sock, address, p.Welcome("-"), timeout_s)
        line = _first_line(link)
        welcome = check_welcome(p.decode(line), line, address, secret_source)
    except (OSError, p.MalformedLineError, RobotError) as error:
        sock.close()
        checks.append(_handshake_failure(address, error, timeout_s))
        return checks, None
    link.welcome = welcome
    checks.append(Check(OK, "handshake", f"protocol {p.PROTOCOL_VERSION} on both sides, "
                        f"application {welcome.app}"))
    checks.append(robot_state_check(welcome.robot_state, address))
    return checks, link


def _first_line(link: RobotLink) -> str:
    """The robot's answer to ``HELLO`` (within the link's timeout)."""
    deadline = time.monotonic() + link.timeout_s
    while (line := link._next_line()) is None:
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            raise TimeoutError("no WELCOME")
        link.sock.settimeout(remaining)
        data = link.sock.recv(_RECV_BYTES)
        if not data:
            raise ConnectionError("closed the connection during the handshake")
        link._reader.feed(data)
    return line


def _handshake_failure(address: str, error: BaseException, timeout_s: float) -> Check:
    if isinstance(error, RobotConfigurationError):
        fix = ("put the same secret in the robot's process data pegimp_secret and in this PC's "
               "secret file" if "shared secret" in str(error) else
               "install the robot application of this pegimp version (sunrise/README.md) and "
               "update both sides together")
        return Check(FAIL, "handshake", str(error), fix)
    if isinstance(error, TimeoutError):
        return Check(FAIL, "handshake", f"no WELCOME from {address} within {timeout_s:g} s",
                     "the port answers but is not the pegimp application: check --port "
                     "against process data pegimp_port, restart PegimpTrialApp", outage=True)
    text = str(error)
    if ": busy:" in text:
        return Check(FAIL, "handshake", text, "another client (a robot_bridge, `pegimp cell` or "
                     "campaign) holds the robot: stop it, or wait for the robot's client "
                     "timeout (5 s) after it died", outage=True)
    return Check(FAIL, "handshake", f"{address}: {text}",
                 "check --port against process data pegimp_port; restart PegimpTrialApp",
                 outage=True)


def robot_state_check(state: str, address: str) -> Check:
    """``ready``, or ``halted`` with what an operator must do (the reason is not in
    ``WELCOME``/``STATUS``: the robot shows it on the smartPAD and in its log)."""
    if state == "halted":
        return Check(FAIL, "robot state", f"halted: the application at {address} refuses every "
                     "trial since a motion error (a collision, a safety stop, a joint limit)",
                     "look at the cell, then answer 'Resume trials' on the smartPAD (its dialog "
                     "and the controller's log name the motion error)", outage=True)
    return Check(OK, "robot state", f"{state}: the application runs trials")


def heartbeat_check(link: RobotLink, pings: int, read_timeout_s: float = 2.0) -> Check:
    """``pings`` round trips one after the other: p50 and p99 (nearest rank)."""
    try:
        times = sorted(link.ping() for _ in range(pings))
    except (OSError, p.MalformedLineError) as error:
        return Check(FAIL, "heartbeat", f"PING to {link.address} failed: {error}",
                     "the link drops: check the cable and the network")
    p50 = times[max(0, math.ceil(0.50 * len(times)) - 1)]
    p99 = times[max(0, math.ceil(0.99 * len(times)) - 1)]
    detail = (f"{len(times)} pings, round trip p50 {1000 * p50:.2f} ms, p99 "
              f"{1000 * p99:.2f} ms")
    if p99 > read_timeout_s / 4:
        return Check(WARN, "heartbeat", detail + f"; the PC drops the link after "
                     f"{read_timeout_s:g} s of silence", "a slow or loaded link: check the "
                     "network between this PC and the controller")
    return Check(OK, "heartbeat", detail)


def robot_checks(host: str, port: int, secret: str, secret_source: str, *, timeout_s: float,
                 pings: int) -> tuple[list[Check], RobotLink | None]:
    """Reach, handshake, robot state and (``pings`` > 0) the heartbeat; the link stays open
    for the FRI checks (close it)."""
    checks, link = open_robot(host, port, secret, secret_source, timeout_s)
    if link is not None and pings > 0:
        checks.append(heartbeat_check(link, pings))
    return checks, link


def campaign_robot_checks(host: str, ports: Sequence[int], secret: str, secret_source: str,
                          timeout_s: float = 1.0, fri_ports: Sequence[int] = ()) -> list[Check]:
    """What ``pegimp campaign`` checks of its robots before it starts: one connection and
    handshake per cell (no heartbeat loop). A refused secret or protocol version fails; an
    outage (unreachable, busy, halted) is a warning, since the campaign waits for the cell.
    With ``fri_ports`` (cell k's FRI port), the FRI client address and state the ``WELCOME``
    reports: a warning, since trials run without FRI (no wait for the session)."""
    checks: list[Check] = []
    for index, port in enumerate(ports):
        found, link = open_robot(host, port, secret, secret_source, timeout_s)
        if link is not None:
            link.close()
            fri = link.welcome.fri or p.FriStatus()
            if fri_ports:
                found.append(fri_address_check(fri, fri_ports[index]))
            if fri_ports and fri.state == "error":
                found.append(Check(FAIL, "FRI session", f"opening the FRI session failed on "
                                   f"the robot: {fri.text or 'no reason given'}", "check the "
                                   "FRI process data (pegimp_fri_*); restart PegimpTrialApp"))
        checks += [_campaign_warning(c) for c in found]
    return checks


def _campaign_warning(check: Check) -> Check:
    """A failure the campaign runs with, as a warning saying so (others unchanged)."""
    if check.failed and check.outage:
        return Check(WARN, check.name, check.detail, check.fix + "; the campaign waits for the "
                     "cell (--max-outage ends it)", outage=True)
    if check.failed and check.name.startswith("FRI"):
        return Check(WARN, check.name, check.detail, check.fix + "; the campaign runs its "
                     "trials without FRI data")
    return check


# --- FRI ----------------------------------------------------------------------------------------
def is_local_address(ip: str) -> bool:
    """True when ``ip`` is an address of this PC (a socket can be bound to it)."""
    try:
        parsed = ipaddress.ip_address(ip)
    except ValueError:
        return False
    family = socket.AF_INET6 if parsed.version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((ip, 0))
        except OSError:
            return False
    return True


def fri_port_check(port: int) -> Check:
    """The FRI UDP port is free on this PC (every address)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("", port))
        except OSError as error:
            return Check(FAIL, "FRI port", f"UDP port {port} is in use on this PC "
                         f"({error.strerror or error})", "another fri_monitor, FRI client or "
                         "campaign holds it: stop it, or use another --fri-port (and the "
                         "robot's process data pegimp_fri_client_port)")
    return Check(OK, "FRI port", f"UDP port {port} is free on this PC")


def fri_address_check(fri: p.FriStatus, port: int) -> Check:
    """The FRI client address the robot sends to is this PC's, on ``port``."""
    if fri.state == "none" or fri.client == "-":
        return Check(FAIL, "FRI address", "the robot reports no FRI session (FRI not "
                     "configured)", "set process data pegimp_fri_client_ip to this PC's "
                     "address on the KLI network and restart PegimpTrialApp (sunrise/README.md)")
    ip, _, port_text = fri.client.rpartition(":")
    if not is_local_address(ip):
        return Check(FAIL, "FRI address", f"the robot sends FRI to {fri.client}, and {ip} is "
                     "not an address of this PC", "set process data pegimp_fri_client_ip to "
                     "this PC's address on the KLI network (`ip addr`), or run this on the PC "
                     f"that has {ip}")
    if port_text != str(port):
        return Check(FAIL, "FRI address", f"the robot sends FRI to port {port_text}, this PC "
                     f"listens on {port}", f"give --fri-port {port_text}, or set process data "
                     f"pegimp_fri_client_port to {port}")
    return Check(OK, "FRI address", f"the robot sends FRI to {fri.client}, an address of this "
                 "PC")


def fri_session_checks(link: RobotLink, port: int, wait_s: float) -> list[Check]:
    """Answer the robot's FRI datagrams on ``port`` until its session reports
    ``monitoring_ready`` with quality GOOD or better (at most ``wait_s``): the session line and
    the FRI version seen."""
    from pegimp_ros.robot.fri.monitor import FriMonitor

    fri = link.welcome.fri or p.FriStatus()
    if fri.state == "error":
        return [Check(FAIL, "FRI session", f"opening the FRI session failed on the robot: "
                      f"{fri.text or 'no reason given'}", "check the FRI process data "
                      "(pegimp_fri_*) and the controller's FRI licence/option; restart "
                      "PegimpTrialApp")]
    try:
        monitor = FriMonitor("", port).start()
    except OSError as error:
        return [Check(FAIL, "FRI session", f"cannot listen on UDP port {port}: {error}",
                      "free the port (see the FRI port line)")]
    started = time.monotonic()
    try:
        while True:
            status = link.status().fri
            if status.state == "monitoring_ready" and status.quality in GOOD_QUALITIES:
                break
            if status.state == "error" or time.monotonic() - started >= wait_s:
                break
            time.sleep(0.1)
        stats = monitor.stats()
    except (OSError, p.MalformedLineError) as error:
        return [Check(FAIL, "FRI session", f"STATUS from {link.address} failed: {error}",
                      "the command channel dropped: run the check again")]
    finally:
        monitor.close()
    took = time.monotonic() - started
    checks: list[Check] = []
    if status.state == "monitoring_ready" and status.quality in GOOD_QUALITIES:
        checks.append(Check(OK, "FRI session", f"monitoring_ready, quality {status.quality}, "
                            f"every {status.period_ms} ms, after {took:.1f} s"))
    elif status.state == "error":
        checks.append(Check(FAIL, "FRI session", f"the robot's FRI session failed: "
                            f"{status.text or 'no reason given'}", "check the FRI process data "
                            "and restart PegimpTrialApp"))
    else:
        checks.append(Check(FAIL, "FRI session", f"{status.state}, quality {status.quality} "
                            f"after {wait_s:g} s (needs monitoring_ready with quality good)",
                            "datagrams are lost or late: check that nothing else uses the port, "
                            "the network between robot and PC (a dedicated link), and a firewall "
                            f"for UDP {port}"))
    if stats.version is not None:
        checks.append(Check(OK, "FRI version", f"FRI {stats.version.value} datagrams from "
                            f"{stats.peer[0] if stats.peer else '?'} ({stats.received} received, "
                            f"{stats.replied} answered)"))
    else:
        checks.append(Check(FAIL, "FRI version", f"no FRI datagram arrived on UDP port {port} "
                            f"within {took:.1f} s", "a firewall, or the robot sends elsewhere "
                            "(see the FRI address line)"))
    return checks


def fri_checks(link: RobotLink | None, port: int, wait_s: float) -> list[Check]:
    """Port free, the robot's FRI client address, the session and the version seen."""
    checks = [fri_port_check(port)]
    if link is None:
        return checks + [Check(SKIP, "FRI session", "the robot's command channel is not up "
                               "(see above): its FRI state is unknown")]
    fri = link.welcome.fri or p.FriStatus()
    checks.append(fri_address_check(fri, port))
    if failed(checks) and fri.state != "error":
        return checks
    return checks + fri_session_checks(link, port, wait_s)


# --- ROS ----------------------------------------------------------------------------------------
#: The colcon trap (docs/deployment.md): pegimp_msgs sits inside the pegimp_ros package.
COLCON_TRAP: Final = ("build both packages: colcon build --base-paths src/pegimp "
                      "src/pegimp/pegimp_msgs, then `source install/setup.bash` (a plain "
                      "`colcon build` silently skips the nested pegimp_msgs; docs/deployment.md)")


def pegimp_msgs_check() -> Check:
    """The message package imports (the nodes need it)."""
    try:
        importlib.import_module("pegimp_msgs.msg")
    except ImportError as error:
        return Check(FAIL, "pegimp_msgs", f"not importable ({error})", COLCON_TRAP)
    return Check(OK, "pegimp_msgs", "importable")


def ros_checks(environ: Mapping[str, str], remote_cells: Sequence[str] = (),
               discover: Callable[[Sequence[str]], dict[str, bool]] | None = None,
               wait_s: float = 0.0) -> list[Check]:
    """Domain id, discovery range, static peers, ``pegimp_msgs`` importable and (with
    ``remote_cells``) each cell's bridge discovered by ``discover`` within its bounded wait."""
    checks: list[Check] = []
    domain = environ.get("ROS_DOMAIN_ID", "").strip()
    if not domain:
        checks.append(Check(OK, "ROS domain", "ROS_DOMAIN_ID unset: domain 0"))
    elif domain.isdigit() and int(domain) in ROS_DOMAIN_IDS:
        checks.append(Check(OK, "ROS domain", f"ROS_DOMAIN_ID={domain}"))
    else:
        checks.append(Check(FAIL, "ROS domain", f"ROS_DOMAIN_ID={domain} is not a usable domain",
                            f"export ROS_DOMAIN_ID=N with N in {ROS_DOMAIN_IDS.start}.."
                            f"{ROS_DOMAIN_IDS.stop - 1}, the same on every PC"))
    scope = environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip() or "SUBNET (unset)"
    peers = environ.get("ROS_STATIC_PEERS", "").strip()
    checks.append(Check(OK, "ROS discovery", f"ROS_AUTOMATIC_DISCOVERY_RANGE={scope}, "
                        f"ROS_STATIC_PEERS={peers or 'none'}"))
    if remote_cells and scope.startswith(("LOCALHOST", "OFF")) and not peers:
        checks.append(Check(WARN, "ROS discovery", f"range {scope} without static peers finds "
                            "no cell on another PC", "set ROS_STATIC_PEERS to the cell PCs' "
                            "addresses (or SUBNET on a dedicated lab network)"))
    checks.append(pegimp_msgs_check())
    if remote_cells and discover is not None:
        found = discover(remote_cells)
        for cell in remote_cells:
            if found.get(cell):
                checks.append(Check(OK, f"cell {cell}", "its robot_bridge is discovered"))
            else:
                checks.append(Check(FAIL, f"cell {cell}", f"no robot_bridge in {cell} "
                                    f"discovered within {wait_s:g} s", f"start `pegimp cell "
                                    f"--namespace {cell} ...` on its PC; same ROS_DOMAIN_ID, "
                                    "discovery range/static peers and open UDP ports "
                                    "(docs/deployment.md)"))
    return checks


# --- the campaign -------------------------------------------------------------------------------
def planned_trials(config: CampaignConfig) -> int:
    """The trials the campaign plans (adaptive: its budget; suggested: count per peg), at most
    ``--limit``; 0 when unknown (an adaptive campaign without a budget)."""
    from pegimp_ros.campaign.plan import build_plan

    pegs = len(config.pegs)
    if config.design == "adaptive":
        count = config.budget * pegs
    elif config.design in ("suggested", "uniform"):
        count = config.count * pegs * config.repeats
    elif config.design == "paper":   # a seeded subset of count rows, or all of them
        count = min(config.count or PAPER_ROWS, PAPER_ROWS) * pegs * config.repeats
    else:
        count = len(build_plan(config))
    return min(count, config.limit) if config.limit else count


def output_checks(out: str | os.PathLike[str], resume: bool = False) -> list[Check]:
    """The output directory: writable (or creatable), not another campaign's, not locked."""
    from pegimp_ros.campaign.lock import LOCK_FILE, CampaignLock, CampaignLockedError
    from pegimp_ros.campaign.store import CAMPAIGN_FILE

    directory = Path(out).resolve()
    if (directory / CAMPAIGN_FILE).exists() and not resume:
        return [Check(FAIL, "output", f"{directory} holds another campaign ({CAMPAIGN_FILE} "
                      "present)", "choose a new --out, or continue it with `pegimp campaign "
                      f"--resume {directory}`")]
    if (directory / LOCK_FILE).exists():
        try:
            CampaignLock.acquire(directory, use_inherited=False).release()
        except CampaignLockedError as error:
            return [Check(FAIL, "output", str(error), "wait for that campaign to end, or "
                          "choose another --out")]
    existing = directory
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        return [Check(FAIL, "output", f"{existing} is not a directory", "choose another --out")]
    if not os.access(existing, os.W_OK | os.X_OK):
        return [Check(FAIL, "output", f"{existing} is not writable by this user",
                      "choose another --out, or fix its owner/mode")]
    what = "exists" if existing == directory else f"will be created in {existing}"
    return [Check(OK, "output", f"{directory} {what}, writable")]


@dataclass(frozen=True)
class BagEstimate:
    """Bytes the bag needs for a number of trials (uncompressed: an upper bound)."""

    trials: int
    wrench_rate_hz: float
    trial_s: float
    wrench_bytes: int
    fri_rate_hz: float = 0.0
    fri_bytes: int = 0

    @property
    def bytes_per_trial(self) -> int:
        return int(self.trial_s * (self.wrench_rate_hz * self.wrench_bytes
                                   + self.fri_rate_hz * self.fri_bytes))

    @property
    def total_bytes(self) -> int:
        return self.trials * self.bytes_per_trial


def nominal_trial_s() -> float:
    """The longest trial of Algorithm 1 (ptp, down, slide, pause, align, the full insertion,
    hold, lift), s: the sim's phase constants, which follow the authors' application."""
    from pegimp_ros.robot.sim import trajectory as t

    slide_m = math.sqrt(t.SLIDE_XY_M[0] ** 2 + t.SLIDE_XY_M[1] ** 2 + t.SLIDE_Z_M ** 2)
    return (t.PTP_S + t.DOWN_S + slide_m / t.SLIDE_SPEED + t.PAUSE_S + t.ALIGN_S
            + t.INSERT_TRAVEL_M / t.INSERT_SPEED + t.HOLD_S + t.LIFT_S)


def recorded_bytes() -> tuple[int, int | None]:
    """Bytes a bag spends per wrench sample and per FRI message (its four streams; None
    without pegimp_msgs): the CDR of real messages plus the writer's per-message overhead."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from pegimp_ros.bag.writer import MESSAGE_OVERHEAD

    wrench = WrenchStamped()
    wrench.header.frame_id = "lbr_tcp"   # robot_bridge's default frame_id
    wrench_bytes = len(serialize_message(wrench)) + MESSAGE_OVERHEAD
    joints = JointState()
    joints.name = [f"lbr_A{i}" for i in range(1, 8)]
    joints.position = joints.effort = [0.0] * 7
    fri_wrench = WrenchStamped()
    fri_wrench.header.frame_id = "lbr_link_ee"
    try:
        from pegimp_msgs.msg import FriState
    except ImportError:
        return wrench_bytes, None
    fri = 2 * len(serialize_message(joints)) + len(serialize_message(fri_wrench)) + len(
        serialize_message(FriState())) + 4 * MESSAGE_OVERHEAD
    return wrench_bytes, fri


def disk_check(out: str | os.PathLike[str], trials: int, wrench_rate_hz: float,
               fri_period_ms: int = 0) -> Check:
    """Free space where the bag goes against the estimated bag of ``trials`` trials."""
    try:
        wrench_bytes, fri_bytes = recorded_bytes()
    except ImportError as error:
        return Check(WARN, "disk", f"cannot size the messages ({error})", COLCON_TRAP)
    if fri_period_ms and fri_bytes is None:
        return Check(WARN, "disk", "cannot size the FRI messages (pegimp_msgs missing)",
                     COLCON_TRAP)
    estimate = BagEstimate(trials, wrench_rate_hz, nominal_trial_s(), wrench_bytes,
                           1000.0 / fri_period_ms if fri_period_ms else 0.0, fri_bytes or 0)
    existing = Path(out).resolve()
    while not existing.exists():
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    fri_text = (f" + FRI {estimate.fri_rate_hz:g} Hz x {estimate.fri_bytes} B"
                if fri_period_ms else "")
    detail = (f"{_size(free)} free in {existing}; the bag of {trials} trials needs about "
              f"{_size(estimate.total_bytes)} uncompressed ({estimate.trial_s:.1f} s a trial x "
              f"(wrench {wrench_rate_hz:g} Hz x {wrench_bytes} B{fri_text}) = "
              f"{_size(estimate.bytes_per_trial)} a trial)")
    if free < estimate.total_bytes:
        return Check(FAIL, "disk", detail, "free space, choose --out on a larger disk, or run "
                     "fewer trials (--count, --limit)")
    if free < 2 * estimate.total_bytes:
        return Check(WARN, "disk", detail, "logs and a --resume need more: free space")
    return Check(OK, "disk", detail)


def _size(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if count < 1024 or unit == "GiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    return f"{count:.1f} TiB"


def model_check(name: str, path: str) -> Check:
    """``--model``/``--prior`` loads with the predictor's own loader (torch: a few seconds)."""
    from pegimp_ros.learning.service import FeasibilityModel

    option = f"--{name}"
    try:
        model = FeasibilityModel.load(path or None)
    except (OSError, ValueError) as error:
        return Check(FAIL, name, f"{option} {path or '(shipped model)'}: {error}",
                     f"give {option} a model directory from `pegimp train` (or an authors' "
                     ".pth)")
    shown = path or "the shipped model"
    return Check(OK, name, f"{shown} loads ({model.model_id}, pegs {', '.join(model.pegs)})")
