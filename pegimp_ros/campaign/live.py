"""The live view's ROS-free core: the Foxglove WebSocket server, its bounded queue and the
campaign summary (the node is :mod:`pegimp_ros.nodes.live_view`).

The server (``foxglove-sdk``) serves ROS topics as foxglove_bridge does: one channel per topic,
schema name ``pkg/msg/Type``, schema encoding ``ros2msg`` with the definition text the bag
writer stores (:func:`pegimp_ros.bag.msgdef.message_definition`: the root ``.msg`` and its
dependencies, as rosbag2 concatenates them), message encoding ``cdr`` and the serialized bytes
as they came from DDS. Besides, one JSON channel :data:`SUMMARY_TOPIC` with a JSON schema
(:data:`SUMMARY_SCHEMA`). The server is read-only: no capability is advertised (no client
publishing, services or parameters).

A viewer never slows the campaign. Messages go from the ROS callbacks into a bounded queue
(:class:`DropQueue`, the oldest dropped and counted per topic when it is full) and a thread of
their own hands them to the SDK, whose per-viewer backlog (``message_backlog_size``) drops a
slow viewer's oldest messages in its turn; the SDK says so in its log (``outbox for client
ADDRESS full``), which :class:`LiveServer` counts per viewer.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import re
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from pegimp_ros.bag.msgdef import message_definition
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.outcome import Outcome

#: The campaign summary's channel (JSON): on the WebSocket only, never on ROS.
SUMMARY_TOPIC: Final = "/pegimp_live/summary"
SUMMARY_SCHEMA_NAME: Final = "pegimp.LiveSummary"
DEFAULT_PORT: Final = 8765
DEFAULT_HOST: Final = "127.0.0.1"
#: Messages the SDK buffers per viewer (its ``message_backlog_size``).
DEFAULT_BACKLOG: Final = 1024
#: Messages between the ROS callbacks and the server thread.
DEFAULT_QUEUE: Final = 10000
#: Proposals of an adaptive campaign the summary lists.
PROPOSALS_SHOWN: Final = 5

_PARAMETER_SCHEMA: Final = {
    "type": "object",
    "properties": {name: {"type": "number"} for name in
                   ("k_x", "k_y", "k_z", "k_a", "k_b", "k_c", "zeta_t", "zeta_r")}}
#: JSON schema of the summary channel's messages.
SUMMARY_SCHEMA: Final[dict[str, Any]] = {
    "title": SUMMARY_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "campaign_id": {"type": "string"},
        "design": {"type": "string"},
        "trials_done": {"type": "integer"},
        "trials_planned": {"type": "integer"},
        "successes": {"type": "integer"},
        "partials": {"type": "integer"},
        "failures": {"type": "integer"},
        "rejected": {"type": "integer"},
        "aborted_attempts": {"type": "integer"},
        "success_rate": {"type": "number", "description": "successes / trials done"},
        "trials_per_hour": {"type": ["number", "null"],
                            "description": "trials done per hour since the view started"},
        "eta_s": {"type": ["number", "null"], "description": "seconds to go (null: unknown)"},
        "elapsed_s": {"type": "number"},
        "finished": {"type": "boolean"},
        "cells": {"type": "array", "items": {
            "type": "object",
            "properties": {
                "cell": {"type": "string"},
                "state": {"type": "string", "enum": ["unknown", "idle", "running", "waiting"]},
                "state_code": {"type": "integer",
                               "description": "0 unknown, 1 idle, 2 running, 3 waiting"},
                "trial_id": {"type": ["integer", "null"]},
                "attempt": {"type": ["integer", "null"]},
                "peg": {"type": "string"},
                "parameters": _PARAMETER_SCHEMA,
                "last_outcome": {"type": "string"},
                "waiting_reason": {"type": "string"},
                "retry_in_s": {"type": ["number", "null"]}}}},
        "proposals": {"type": "array", "description": (
            "adaptive design: the learner's latest proposed sets without an outcome yet "
            "(trials.csv), newest first"), "items": {
                "type": "object",
                "properties": {"trial_id": {"type": "integer"}, "peg": {"type": "string"},
                               "parameters": _PARAMETER_SCHEMA}}},
        "live": {"type": "object", "description": "the live view's own counts", "properties": {
            "forwarded": {"type": "integer"}, "dropped": {"type": "integer"},
            "viewers_behind": {"type": "integer"}}}}}

_STATE_CODES: Final = {"unknown": 0, "idle": 1, "running": 2, "waiting": 3}
_OUTBOX_FULL: Final = re.compile(r"outbox for client (\S+) full")


class LiveViewError(PegimpError, RuntimeError):
    """The live view cannot serve (its port is taken, a type is not installed)."""


# -- the bounded queue ---------------------------------------------------------------------------

class DropQueue:
    """A bounded FIFO of ``(topic, data, time_ns)``: when full, the oldest item goes and is
    counted as dropped for its topic. Never blocks the producer (one producer, one consumer:
    the deque's appends and pops are atomic; no lock on the way in)."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError("queue size must be at least 1")
        self.size = size
        self._items: collections.deque[tuple[str, bytes, int]] = collections.deque()
        #: Dropped items per topic.
        self.dropped: collections.Counter[str] = collections.Counter()

    def put(self, topic: str, data: bytes, time_ns: int) -> None:
        items = self._items
        if len(items) >= self.size:
            with contextlib.suppress(IndexError):  # the consumer may take it meanwhile
                self.dropped[items.popleft()[0]] += 1
        items.append((topic, data, time_ns))

    def get(self, timeout_s: float) -> tuple[str, bytes, int] | None:
        """The oldest item, waiting up to ``timeout_s`` (in short naps); None when none."""
        end = time.monotonic() + timeout_s
        while True:
            try:
                return self._items.popleft()
            except IndexError:
                if time.monotonic() >= end:
                    return None
                time.sleep(min(0.005, max(0.0, end - time.monotonic())))

    def __len__(self) -> int:
        return len(self._items)


# -- the summary ---------------------------------------------------------------------------------

@dataclass
class CellView:
    """What the summary says of one cell."""

    cell: str
    state: str = "unknown"
    trial_id: int | None = None
    attempt: int | None = None
    peg: str = ""
    parameters: dict[str, float] = field(default_factory=dict)
    last_outcome: str = ""
    waiting_reason: str = ""
    retry_in_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"cell": self.cell or "/", "state": self.state,
                "state_code": _STATE_CODES[self.state], "trial_id": self.trial_id,
                "attempt": self.attempt, "peg": self.peg, "parameters": dict(self.parameters),
                "last_outcome": self.last_outcome, "waiting_reason": self.waiting_reason,
                "retry_in_s": self.retry_in_s}


class LiveSummary:
    """The campaign summary, from the campaign status, commands and results of each cell.

    Status fields are those of ``pegimp_msgs/CampaignStatus`` (a mapping of field to value).
    """

    def __init__(self, cells: Sequence[str] = (),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._cells: dict[str, CellView] = {c: CellView(c) for c in cells}
        self._status: dict[str, Any] = {}
        #: (trials done, clock) of the first status seen: the rate counts from there.
        self._first: tuple[int, float] | None = None
        self._latest_at: float | None = None
        self.proposals: list[dict[str, Any]] = []

    def cell(self, name: str) -> CellView:
        if name not in self._cells:
            self._cells[name] = CellView(name)
        return self._cells[name]

    def on_status(self, status: Mapping[str, Any]) -> None:
        now = self._clock()
        self._status = dict(status)
        done = int(status.get("trials_done", 0))
        if self._first is None or done < self._first[0]:
            self._first = (done, now)
        self._latest_at = now
        waiting = {("" if name == "/" else name): (reason, float(retry)) for name, reason, retry
                   in zip(status.get("waiting_cells", ()), status.get("waiting_reasons", ()),
                          status.get("waiting_retry_in_s", ()))}
        for name in waiting:
            self.cell(name)
        for name, view in self._cells.items():
            if name in waiting:
                view.state = "waiting"
                view.waiting_reason, view.retry_in_s = waiting[name]
            elif view.state == "waiting":
                view.state, view.waiting_reason, view.retry_in_s = "idle", "", None

    def on_command(self, cell: str, trial_id: int, attempt: int, peg: str,
                   parameters: Mapping[str, float]) -> None:
        view = self.cell(cell)
        view.state, view.trial_id, view.attempt, view.peg = "running", trial_id, attempt, peg
        view.parameters = {k: float(v) for k, v in parameters.items()}
        view.waiting_reason, view.retry_in_s = "", None

    def on_result(self, cell: str, trial_id: int, outcome: int) -> None:
        view = self.cell(cell)
        try:
            view.last_outcome = Outcome(outcome).name
        except ValueError:
            view.last_outcome = str(outcome)
        if view.trial_id == trial_id and view.state == "running":
            view.state = "idle"

    def trials_per_hour(self) -> float | None:
        """Trials done per hour since the first status this view saw (None: too early)."""
        if self._first is None or self._latest_at is None:
            return None
        span = self._latest_at - self._first[1]
        done = int(self._status.get("trials_done", 0)) - self._first[0]
        return done / span * 3600.0 if span > 0 and done > 0 else None

    def snapshot(self, live: Mapping[str, int] | None = None) -> dict[str, Any]:
        """The summary message (see :data:`SUMMARY_SCHEMA`)."""
        status = self._status
        eta = float(status.get("eta_s", -1.0))
        return {
            "campaign_id": str(status.get("campaign_id", "")),
            "design": str(status.get("design", "")),
            "trials_done": int(status.get("trials_done", 0)),
            "trials_planned": int(status.get("trials_total", 0)),
            "successes": int(status.get("succeeded", 0)),
            "partials": int(status.get("partial", 0)),
            "failures": int(status.get("failed", 0)),
            "rejected": int(status.get("rejected", 0)),
            "aborted_attempts": int(status.get("aborted_attempts", 0)),
            "success_rate": float(status.get("success_rate", 0.0)),
            "trials_per_hour": self.trials_per_hour(),
            "eta_s": eta if eta >= 0 else None,
            "elapsed_s": float(status.get("elapsed_s", 0.0)),
            "finished": bool(status.get("finished", False)),
            "cells": [view.as_dict() for _, view in sorted(self._cells.items())],
            "proposals": list(self.proposals),
            "live": dict(live or {})}


def adaptive_proposals(directory: Path, shown: int = PROPOSALS_SHOWN) -> list[dict[str, Any]]:
    """An adaptive campaign's latest proposals: the sets of ``trials.csv`` without an outcome
    in ``results.csv`` (queued or in flight), newest first; [] when the files cannot tell.

    The learner's predicted probabilities are in no file or message, so none is shown.
    """
    from pegimp_ros.campaign.config import CampaignConfigError
    from pegimp_ros.campaign.store import RESULTS_FILE, TRIALS_FILE, read_plan
    from pegimp_ros.records.campaign_dir import read_results
    from pegimp_ros.records.errors import RecordsError

    try:
        plan = read_plan(directory / TRIALS_FILE)
        done = read_results(directory / RESULTS_FILE)
    except (CampaignConfigError, RecordsError, OSError):
        return []
    open_trials = [t for t in plan if t.trial_id not in done]
    return [{"trial_id": t.trial_id, "peg": t.peg, "parameters": t.parameters.as_dict()}
            for t in reversed(open_trials[-shown:])]


# -- the server ----------------------------------------------------------------------------------

class _SdkLog(logging.Handler):
    """The SDK's log records: every one to ``say``, the viewers that fell behind counted."""

    def __init__(self, say: Callable[[int, str], None]) -> None:
        super().__init__(logging.INFO)
        self._say = say
        self.behind: collections.Counter[str] = collections.Counter()

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        match = _OUTBOX_FULL.search(text)
        if match:
            self.behind[match.group(1)] += 1
            text = (f"viewer {match.group(1)} cannot keep up: its oldest messages are dropped "
                    f"(time {self.behind[match.group(1)]})")
            self._say(logging.WARNING, text)
        else:
            self._say(record.levelno, f"foxglove: {text}")


@dataclass(frozen=True)
class LiveServerSettings:
    """Where and how the live view serves."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    backlog: int = DEFAULT_BACKLOG
    queue_size: int = DEFAULT_QUEUE
    name: str = "pegimp live view"


class LiveServer:
    """The Foxglove WebSocket server of the live view, with its forwarding thread.

    ``topics`` (name, ROS type) are advertised from the start: their channels exist before
    the server listens (a viewer that subscribes to a channel advertised while the server
    registers it is refused by the SDK). ``say(level, text)`` gets what the server has to
    tell (the node's logger).

    :raises LiveViewError: the server cannot listen on the address.
    :raises DefinitionNotFoundError: a type's definition is not installed.
    """

    def __init__(self, settings: LiveServerSettings, topics: Sequence[tuple[str, str]] = (),
                 say: Callable[[int, str], None] = lambda level, text: None) -> None:
        import foxglove
        from foxglove import Channel

        self.settings = settings
        self._say = say
        self._log = _SdkLog(say)
        sdk_logger = logging.getLogger("foxglove")
        sdk_logger.addHandler(self._log)
        sdk_logger.propagate = False
        foxglove.set_log_level("INFO")
        self._context = foxglove.Context()
        self._channel_class = Channel
        self._channels: dict[str, Any] = {}
        self._summary = Channel(SUMMARY_TOPIC, schema=SUMMARY_SCHEMA, context=self._context)
        for topic, type_name in topics:
            self.add_ros_topic(topic, type_name)
        try:
            self._server = foxglove.start_server(
                name=settings.name, host=settings.host, port=settings.port,
                capabilities=[], context=self._context,
                message_backlog_size=settings.backlog)
        except Exception as error:  # the SDK raises its own (Rust) errors
            sdk_logger.removeHandler(self._log)
            raise LiveViewError(f"cannot serve the live view on {settings.host}:"
                                f"{settings.port}: {error}") from error
        self.queue = DropQueue(settings.queue_size)
        #: Messages handed to the SDK per topic.
        self.forwarded: collections.Counter[str] = collections.Counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._forward, name="live-forward", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.settings.host}:{self.port}"

    @property
    def viewers_behind(self) -> dict[str, int]:
        """Viewers the SDK dropped messages for, with how often it said so."""
        return dict(self._log.behind)

    def add_ros_topic(self, topic: str, type_name: str) -> None:
        """Advertise ``topic`` of ROS type ``type_name`` (once).

        :raises DefinitionNotFoundError: the type's definition is not installed.
        """
        from foxglove import Schema

        if topic in self._channels:
            return
        definition = message_definition(type_name)
        schema = Schema(name=type_name, encoding=definition.encoding,
                        data=definition.text.encode("utf-8"))
        self._channels[topic] = self._channel_class(
            topic, schema=schema, message_encoding="cdr", context=self._context)

    def offer(self, topic: str, data: bytes, time_ns: int) -> None:
        """Queue one serialized message of an advertised topic (never blocks)."""
        self.queue.put(topic, data, time_ns)

    def publish_summary(self, summary: Mapping[str, Any]) -> None:
        self._summary.log(dict(summary), log_time=time.time_ns())

    def counts(self) -> dict[str, int]:
        """Forwarded and dropped messages, and viewers that fell behind."""
        return {"forwarded": sum(self.forwarded.values()),
                "dropped": sum(self.queue.dropped.values()),
                "viewers_behind": len(self._log.behind)}

    def _forward(self) -> None:
        while not self._stop.is_set():
            item = self.queue.get(0.1)
            if item is None:
                continue
            topic, data, time_ns = item
            channel = self._channels.get(topic)
            if channel is not None:
                channel.log(data, log_time=time_ns)
                self.forwarded[topic] += 1

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop forwarding and serving (idempotent), in at most about ``timeout_s``.

        The SDK's stop waits for every viewer's connection to close, which a viewer that does
        not read never lets happen: it runs in a thread of its own, left behind after
        ``timeout_s`` (the process is ending).
        """
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=timeout_s)
        stopper = threading.Thread(target=self._server.stop, name="live-stop", daemon=True)
        stopper.start()
        stopper.join(timeout=timeout_s)
        if stopper.is_alive():
            self._say(logging.WARNING, "a viewer did not let its connection close; the server "
                                       "stops without waiting for it")
        logging.getLogger("foxglove").removeHandler(self._log)
