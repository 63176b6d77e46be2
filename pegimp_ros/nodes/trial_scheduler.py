"""``trial_scheduler``: runs a campaign, one trial in flight per cell, exactly once.

For each cell namespace (``''`` = this node's namespace) it publishes
``<cell>/pegimp/trial_command`` and listens to ``<cell>/pegimp/trial_result``. Finished trials go
to ``<output_dir>/results.csv`` before they count, every attempt to ``attempts.csv``;
restarting with the same directory resumes. One scheduler per directory (an OS lock). A cell
gets commands only while its bridge and every expected recorder subscribe to its command and
result topics. Publishes ``pegimp/campaign_status`` (transient-local) and logs progress with
success rate and ETA. Exits 0 when the campaign is complete (or stopped at its limit), 3 when
trials were left without an outcome (continue with a resumed run).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Final

from rclpy.node import Node

from pegimp_msgs.msg import CampaignStatus, RecorderStatus, TrialCommand, TrialResult
from pegimp_ros.adaptive.planner import AdaptivePlanner
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.designs import DESIGNS
from pegimp_ros.campaign.lock import CampaignLock, CampaignLockedError
from pegimp_ros.campaign.notices import Notice, NoticeKind
from pegimp_ros.campaign.plan import SuggestFunction, build_plan
from pegimp_ros.campaign.remote import DEFAULT_SKEW_WARN_S
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun, Dispatch, RunEnd
from pegimp_ros.campaign.store import (
    CAMPAIGN_FILE,
    RESULTS_FILE,
    CampaignStore,
    ResultRow,
    check_resumable,
)
from pegimp_ros.core.outcome import Outcome
from pegimp_ros.nodes.adaptive_parameters import ADAPTIVE_PARAMETERS, make_planner
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    CONFIRMATION_QOS,
    LATCHED_QOS,
    RECORDED_RESULTS_TOPIC,
    RECORDER_STATUS_TOPIC,
    RELIABLE_QOS,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    VIEWER_NODES,
    NodeParameterError,
    ParameterSpec,
    acknowledged,
    declare_parameters,
    interrupts_deferred,
    listeners,
    run_node,
)
from pegimp_ros.nodes.convert import parameters_to_msg
from pegimp_ros.nodes.remote_cells import RemoteCells
from pegimp_ros.nodes.suggest_client import SuggestedPlanClient

SCHEDULER_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("campaign_id", "campaign", "name of the campaign (letters, digits, _ . -)"),
    ParameterSpec("pegs", ["square"], "pegs to run, in order: triangle square hexagon cylinder"),
    ParameterSpec("design", "paper", "design", choices=DESIGNS),
    ParameterSpec("seed", 0, "seed of the design", 0, 2**31 - 1),
    ParameterSpec("count", 0, "sets per peg for the uniform and suggested designs", 0, 10**7),
    ParameterSpec("repeats", 1, "how often each set runs", 1, 1000),
    ParameterSpec("trial_timeout_s", 60.0, "time limit of one trial on the robot", 0.1, 3600.0),
    ParameterSpec("max_retries", 2, "retries of an aborted or timed-out trial", 0, 100),
    ParameterSpec("output_dir", "", "campaign directory (campaign.yaml, trials.csv, results.csv)"),
    ParameterSpec("cells", [""], "cell namespaces such as /cell1 ('' = this node's namespace)"),
    ParameterSpec("design_file", "", "CSV, YAML or authors' txt file for the file design"),
    ParameterSpec("min_probability", 0.5, "minimum predicted success for the suggested design",
                  0.0, 1.0),
    ParameterSpec("limit", 0, "stop after this many trials in this run (0 = no limit)", 0, 10**9),
    ParameterSpec("status_period_s", 1.0, "period of campaign_status and progress logs",
                  0.05, 60.0),
    ParameterSpec("command_subscribers", 1,
                  "subscribers each cell's command topic needs before the campaign starts "
                  "(its bridge, plus a recorder when one records)", 1, 100),
    ParameterSpec("discovery_timeout_s", 10.0,
                  "wait this long for every cell's bridge before starting with the ready ones",
                  0.0, 600.0),
    ParameterSpec("service_timeout_s", 10.0, "wait for the predictor's suggest service",
                  0.1, 600.0),
    ParameterSpec("result_subscribers", 1,
                  "subscribers each cell's result topic needs before the cell gets commands "
                  "(this scheduler, plus a recorder when one records)", 1, 100),
    ParameterSpec("max_outage_s", 0.0,
                  "end the run when every cell has failed for this long (0 = wait forever)",
                  0.0, 10.0**7),
    ParameterSpec("viewers", 0,
                  "viewer nodes (the live view) the first command waits for, at most "
                  "discovery_timeout_s, so that they see the campaign from its start; never "
                  "counted as subscribers", 0, 100),
    ParameterSpec("confirm_recording", False,
                  "count a trial only once the recorder confirms its result is in the bag"),
    ParameterSpec("cell_addresses", [""],
                  "robot address of each cell (host:port), for log lines; '' = unknown"),
    *ADAPTIVE_PARAMETERS,
    ParameterSpec("remote_cells", False,
                  "the cells' bridges run on other PCs: take results they kept while the "
                  "network was cut (transient-local), report cells that come and go"),
    ParameterSpec("clock_skew_warn_s", DEFAULT_SKEW_WARN_S,
                  "remote cells: warn when a cell's clock is off by more than this (0 = never)",
                  0.0, 3600.0),
)
#: Exit code when trials were left without an outcome (resume to run them).
EXIT_NOT_RUN: Final = 3
_TICK_S: Final = 0.05
_STARTUP_POLL_S: Final = 0.02
_LOG_PERIOD_S: Final = 5.0
#: Once stopping (SIGINT, or the campaign's end): how long the node stays for the results in
#: flight, the recorder's confirmations and the acknowledgement of every command it sent.
STOP_DRAIN_S: Final = 1.3
_SPECS: Final = {spec.name: spec for spec in SCHEDULER_PARAMETERS}


def _value_problem(spec: ParameterSpec, value: Any) -> str:
    """Why ``value`` is no value of ``spec`` ('' when it is one)."""
    if isinstance(spec.default, bool):
        fits = isinstance(value, bool)
    elif isinstance(spec.default, (int, float)):
        fits = (isinstance(value, (int, float)) and not isinstance(value, bool)
                and (isinstance(value, int) or not isinstance(spec.default, int))
                and math.isfinite(value))
    elif isinstance(spec.default, list):
        fits = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    else:
        fits = isinstance(value, type(spec.default))
    if not fits:
        kind = "list of strings" if isinstance(spec.default, list) else (
            f"finite {type(spec.default).__name__}" if isinstance(spec.default, float)
            else type(spec.default).__name__)
        return f"{value!r} is not a {kind}"
    if spec.min_value is not None and spec.max_value is not None \
            and not spec.min_value <= value <= spec.max_value:
        return f"{value!r} is outside {spec.min_value:g} .. {spec.max_value:g}"
    return ""


@dataclass(frozen=True)
class SchedulerSettings:
    """Validated parameters of the trial scheduler: the campaign and how the node runs it."""

    campaign: CampaignConfig
    status_period_s: float = _SPECS["status_period_s"].default
    command_subscribers: int = _SPECS["command_subscribers"].default
    discovery_timeout_s: float = _SPECS["discovery_timeout_s"].default
    service_timeout_s: float = _SPECS["service_timeout_s"].default
    result_subscribers: int = _SPECS["result_subscribers"].default
    max_outage_s: float = _SPECS["max_outage_s"].default
    confirm_recording: bool = _SPECS["confirm_recording"].default
    viewers: int = _SPECS["viewers"].default
    #: Robot address of each cell, in the order of ``campaign.cells`` ('' = unknown).
    cell_addresses: tuple[str, ...] = tuple(_SPECS["cell_addresses"].default)
    remote_cells: bool = _SPECS["remote_cells"].default
    clock_skew_warn_s: float = _SPECS["clock_skew_warn_s"].default
    #: Adaptive design: a prior that knows a peg of the campaign is used, not refused.
    allow_prior_on_target: bool = _SPECS["allow_prior_on_target"].default

    def __post_init__(self) -> None:
        for item in fields(self):
            spec = _SPECS.get(item.name)
            problem = _value_problem(spec, getattr(self, item.name)) if spec else ""
            if problem:
                raise NodeParameterError(f"parameter {item.name} = {problem}")
        if len(self.cell_addresses) > len(self.campaign.cells):
            raise NodeParameterError(
                f"parameter cell_addresses names {len(self.cell_addresses)} addresses for "
                f"{len(self.campaign.cells)} cell(s)")

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> SchedulerSettings:
        """The settings from the values of :data:`SCHEDULER_PARAMETERS`.

        :raises NodeParameterError: a missing, unknown or invalid value (one line).
        """
        campaign_names = {item.name for item in fields(CampaignConfig)}
        own_names = {item.name for item in fields(cls)} - {"campaign"}
        unknown = set(values) - campaign_names - own_names
        if unknown:
            raise NodeParameterError(f"unknown scheduler parameters: {', '.join(sorted(unknown))}")
        campaign = {name: value for name, value in values.items() if name in campaign_names}
        campaign["pegs"] = tuple(campaign.get("pegs", ()))
        campaign["cells"] = tuple(campaign.get("cells", ())) or ("",)
        try:
            config = CampaignConfig(**campaign)
        except (CampaignConfigError, TypeError) as error:
            raise NodeParameterError(str(error)) from error
        own = {name: value for name, value in values.items() if name in own_names}
        own["cell_addresses"] = tuple(own.get("cell_addresses", ("",)))
        return cls(campaign=config, **own)

    def cell_address(self, cell: str) -> str:
        """The robot address of ``cell`` ('' = unknown)."""
        index = self.campaign.cells.index(cell)
        return self.cell_addresses[index] if index < len(self.cell_addresses) else ""


def declare_settings(node: Node) -> SchedulerSettings:
    """Declare :data:`SCHEDULER_PARAMETERS` on ``node`` and return them validated.

    :raises NodeParameterError: a value the scheduler cannot run with.
    """
    return SchedulerSettings.from_parameters(declare_parameters(node, SCHEDULER_PARAMETERS))


def _topic(cell: str, name: str) -> str:
    return f"{cell}/{name}" if cell else name


class TrialScheduler(Node):
    """Thin shell over :class:`CampaignRun`: dispatches commands, feeds results back.

    Construction never waits: the suggested design of a new campaign first gets its sets from
    the predictor while the node spins (:class:`SuggestedPlanClient`), and the campaign starts
    (plan, results file, endpoints) once they are in. :attr:`started` tells when.
    """

    run: CampaignRun
    store: CampaignStore
    remote: RemoteCells | None

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("trial_scheduler", **node_kwargs)
        self.settings = declare_settings(self)
        self.config = self.settings.campaign
        self.done = False
        self.exit_code = 0
        #: When the node began to stop (no command is sent after it); None: not stopping.
        self._stop_deadline: float | None = None
        #: True once the plan is built and the campaign runs.
        self.started = False
        self._discovery_deadline = time.monotonic() + self.settings.discovery_timeout_s
        self._started_dispatching = False
        self._lock: CampaignLock | None = self._acquire_lock()
        self._suggesting: SuggestedPlanClient | None = None
        try:
            if self.config.design == "suggested" and not (self.config.directory
                                                          / CAMPAIGN_FILE).exists():
                self._suggesting = SuggestedPlanClient(self, self.config,
                                                       self.settings.service_timeout_s)
                self._startup_timer = self.create_timer(_STARTUP_POLL_S, self._on_startup_tick)
            else:
                self._start()
        except NodeParameterError:
            self._close()
            raise

    def _acquire_lock(self) -> CampaignLock:
        """The campaign directory's writer lock (the directory is created if needed).

        A new campaign of the suggested design is checked here too (no foreign results file),
        so that a refusal does not wait for the predictor first.
        """
        try:
            if self.config.design == "suggested":
                check_resumable(self.config)
            self.config.directory.mkdir(parents=True, exist_ok=True)
            return CampaignLock.acquire(self.config.directory)
        except (CampaignConfigError, CampaignLockedError, OSError) as error:
            raise NodeParameterError(str(error)) from error

    def _on_startup_tick(self) -> None:
        """Suggested design: ask the predictor; start the campaign once every set is in."""
        assert self._suggesting is not None
        sets = self._suggesting.poll()
        if sets is None:
            return
        self._suggesting.close()
        self._suggesting = None
        self.destroy_timer(self._startup_timer)
        self._start(sets.suggest)

    def _start(self, suggest: SuggestFunction | None = None) -> None:
        """Open the campaign (the plan, with ``suggest`` for the suggested design) and run it."""
        planner = self._open_store(suggest)
        self.run = CampaignRun(self.store, self.config.cells, self.config.trial_timeout_s,
                               self.config.max_retries, self.config.limit,
                               max_outage_s=self.settings.max_outage_s,
                               confirm_recording=self.settings.confirm_recording,
                               planner=planner)
        self._create_endpoints()
        self._recorders_checked = -math.inf
        self._tick_timer = self.create_timer(_TICK_S, self._on_tick)
        self._status_timer = self.create_timer(self.settings.status_period_s,
                                               self._publish_status)
        self._last_log = 0.0
        self._waiting_logged = False
        self.started = True
        resumed = len(self.store.finished)
        self.get_logger().info(
            f"campaign {self.config.campaign_id}: {len(self.store.plan)} trials "
            f"({self.config.design} design, pegs {', '.join(self.config.pegs)}, "
            f"{len(self.config.cells)} cell(s)) in {self.config.output_dir}"
            + (f"; resuming with {resumed} already done" if resumed else ""))
        self._publish_status()

    def _open_store(self, suggest: SuggestFunction | None) -> AdaptivePlanner | None:
        """The store (a new campaign's plan built now) and (adaptive design) the planner."""
        try:
            self.store = CampaignStore.open(self.config, lambda: build_plan(self.config, suggest))
        except (CampaignConfigError, OSError) as error:
            raise NodeParameterError(str(error)) from error
        try:
            return make_planner(self, self.config, self.store,
                                self.settings.allow_prior_on_target)
        except CampaignConfigError as error:
            raise NodeParameterError(str(error)) from error

    def _create_endpoints(self) -> None:
        """Command publishers, result subscriptions (local or remote cells), status."""
        self._command_pubs = {
            cell: self.create_publisher(TrialCommand, _topic(cell, TRIAL_COMMAND_TOPIC),
                                        RELIABLE_QOS) for cell in self.config.cells}
        # Remote cells: subscribed per cell once its bridge shows which QoS it offers.
        self.remote = RemoteCells(self, self.config.cells, self.settings.clock_skew_warn_s,
                                  self._on_result) if self.settings.remote_cells else None
        self._result_subs = [
            self.create_subscription(TrialResult, _topic(cell, TRIAL_RESULT_TOPIC),
                                     functools.partial(self._on_result, cell), RELIABLE_QOS)
            for cell in self.config.cells] if self.remote is None else []
        self._status_pub = self.create_publisher(CampaignStatus, CAMPAIGN_STATUS_TOPIC,
                                                 LATCHED_QOS)
        self._recorded_sub = self.create_subscription(
            TrialResult, RECORDED_RESULTS_TOPIC, self._on_recorded,
            CONFIRMATION_QOS) if self.settings.confirm_recording else None
        # Each RecorderStatus follows a flush: how long a running recorder has gone without a
        # result (CampaignRun.on_recorder_flushed).
        self._recorder_status_sub = self.create_subscription(
            RecorderStatus, RECORDER_STATUS_TOPIC, self._on_recorder_status, LATCHED_QOS) \
            if self.settings.confirm_recording else None

    # --- the campaign loop ----------------------------------------------------------------------
    def _cell_ready(self, cell: str) -> bool:
        """The cell's bridge is there, and every recorder listens to its commands and results."""
        result_topic = self.resolve_topic_name(_topic(cell, TRIAL_RESULT_TOPIC))
        if self.remote is not None:
            self.remote.subscribe_results(cell, result_topic)
        settings = self.settings
        publisher = self._command_pubs[cell]
        commands_heard = (listeners(self, publisher.topic_name, publisher.get_subscription_count())
                          >= settings.command_subscribers)
        results_heard = listeners(self, result_topic) >= settings.result_subscribers
        if commands_heard and not results_heard:
            self.get_logger().info(f"holding commands for {cell or '/'}: fewer than "
                                   f"{settings.result_subscribers} result subscribers", once=True)
        return (commands_heard and results_heard
                and self.count_publishers(result_topic) > 0)

    def _dispatch(self) -> None:
        if self.done or self._stop_deadline is not None:
            return
        for dispatch in self.run.next_dispatches_for(self._ready_cells()):
            self._send(dispatch)
        if self.run.finished:
            self._finish()

    def _ready_cells(self) -> tuple[str, ...]:
        ready = tuple(cell for cell in self.config.cells if self._cell_ready(cell))
        if self.remote is not None:
            for notice in self.remote.update(ready):
                self._log_notice(notice)
        if not self._started_dispatching:
            # Start when every cell is there, so that the work spreads over all of them.
            waiting = time.monotonic() < self._discovery_deadline
            if waiting and (len(ready) < len(self.config.cells) or not self._viewers_there()):
                ready = ()
            elif ready:
                self._started_dispatching = True
                missing = sorted(set(self.config.cells) - set(ready))
                if missing:
                    self.get_logger().warning(
                        f"starting without cell(s) {', '.join(missing)}: no bridge found; they "
                        "join when their bridge appears")
        if not ready and not self._waiting_logged:
            self.get_logger().info("waiting for robot bridges (and the recorder) on "
                                   + ", ".join(self.resolve_topic_name(
                                       _topic(c, TRIAL_COMMAND_TOPIC)) for c in self.config.cells))
            self._waiting_logged = True
        return ready

    def _viewers_there(self) -> bool:
        """Every cell's command topic has the ``viewers`` viewer subscriptions in the graph
        (their match is then waited for by :func:`listeners`)."""
        want = self.settings.viewers
        return not want or all(
            sum(1 for info in self.get_subscriptions_info_by_topic(publisher.topic_name)
                if info.node_name in VIEWER_NODES) >= want
            for publisher in self._command_pubs.values())

    def _cell_name(self, cell: str) -> str:
        """A cell as the log names it: its namespace, with its robot's address if known."""
        address = self.settings.cell_address(cell) if cell in self.config.cells else ""
        return (cell or "/") + (f" ({address})" if address else "")

    def _log_notice(self, notice: Notice) -> None:
        text = notice.text(self._cell_name)
        match notice.kind:
            case NoticeKind.BRIDGE_FOUND | NoticeKind.BRIDGE_BACK | NoticeKind.CONFIRM_FOUND:
                self.get_logger().info(text)
            case _:
                self.get_logger().warning(text)

    def _log_notices(self) -> None:
        for notice in self.run.notices:
            self._log_notice(notice)
        self.run.notices.clear()

    def _warn_incomplete(self, row: ResultRow | None) -> None:
        if row is not None and not row.samples_complete:
            self.get_logger().warning(
                f"trial {row.trial_id}: {row.outcome} with incomplete wrench data "
                f"({row.wrench_samples} of {row.wrench_samples_expected} samples)")

    def _send(self, dispatch: Dispatch) -> None:
        command = TrialCommand()
        command.header.stamp = self.get_clock().now().to_msg()
        command.campaign_id = self.config.campaign_id
        command.trial_id = dispatch.trial.trial_id
        command.attempt = dispatch.attempt
        command.peg = dispatch.trial.peg
        command.parameters = parameters_to_msg(dispatch.trial.parameters)
        command.timeout_s = dispatch.timeout_s
        self._command_pubs[dispatch.cell].publish(command)
        if self.remote is not None:
            self.remote.dispatched(dispatch.cell)

    def _on_result(self, cell: str, msg: TrialResult) -> None:
        if msg.campaign_id != self.config.campaign_id or self.done:
            return
        if self.remote is not None and not self.remote.take(self.run, cell, msg):
            return
        try:
            outcome = Outcome(msg.outcome)
        except ValueError:
            self.get_logger().error(f"trial {msg.trial_id}: unknown outcome {msg.outcome}")
            return
        with interrupts_deferred():  # a ledger row cut short would be dropped
            row = self.run.on_result(cell, AttemptResult(
                msg.trial_id, msg.attempt, outcome, msg.detail, msg.duration_s,
                msg.insertion_depth_m, msg.final_z_m, msg.backend, started=msg.trial_started,
                invalid=msg.command_invalid, wrench_samples=msg.wrench_samples,
                wrench_samples_expected=msg.wrench_samples_expected))
        if row is None and outcome in (Outcome.ABORTED, Outcome.REJECTED):
            self.get_logger().warning(f"trial {msg.trial_id} attempt {msg.attempt} on "
                                      f"{self._cell_name(cell)}: {outcome.name} ({msg.detail})")
        else:
            self._warn_incomplete(row)
        self._log_notices()
        self._dispatch()

    def _on_recorded(self, msg: TrialResult) -> None:
        if msg.campaign_id != self.config.campaign_id or self.done:
            return
        with interrupts_deferred():
            row = self.run.on_recorded(msg.trial_id, msg.attempt)
        self._warn_incomplete(row)
        self._log_notices()
        self._dispatch()

    def _on_recorder_status(self, msg: RecorderStatus) -> None:
        if not msg.closed:
            self.run.on_recorder_flushed()

    def drained(self) -> bool:
        """Stop (send no more commands); True once no result is awaited (in flight, or held
        for the recorder) and every command sent is acknowledged, or :data:`STOP_DRAIN_S`
        after the first call."""
        now = time.monotonic()
        if self._stop_deadline is None:
            self._stop_deadline = now + STOP_DRAIN_S
        if not self.started:
            return True
        # A command the recorder missed comes again only while this node runs.
        delivered = acknowledged(self._command_pubs.values())
        return (delivered and not self.run.awaiting()) or now >= self._stop_deadline

    def _on_tick(self) -> None:
        now = time.monotonic()
        if self._recorded_sub is not None and now - self._recorders_checked >= 0.5:
            self._recorders_checked = now
            self.run.set_recorders(frozenset(
                bytes(info.endpoint_gid)
                for info in self.get_publishers_info_by_topic(RECORDED_RESULTS_TOPIC)))
        if self.remote is not None:
            self.remote.check_replaced(self.run)
        with interrupts_deferred():
            rows = self.run.on_tick()
        for row in rows:
            self._warn_incomplete(row)
        self._log_notices()
        self._dispatch()
        now = time.monotonic()
        if now - self._last_log >= _LOG_PERIOD_S and self.run.progress.trials_done_this_run:
            self._last_log = now
            self.get_logger().info(self.run.update_elapsed().line())

    def _finish(self) -> None:
        self.done = True
        self._log_notices()
        progress = self.run.progress
        end = self.run.end()
        if end is RunEnd.COMPLETE:
            state = "complete"
        elif end is RunEnd.AT_LIMIT:
            state = f"stopped at the limit of {self.config.limit}"
        else:
            state = "stopped"
            self.exit_code = EXIT_NOT_RUN
        self._publish_status()
        if self.run.planner is not None:
            for peg in self.config.pegs:
                reason = self.run.planner.stop_reason(peg)
                self.get_logger().info(reason or f"{peg}: not finished")
        self.get_logger().info(f"campaign {self.config.campaign_id} {state}: {progress.line()}; "
                               f"results in {self.store.directory / RESULTS_FILE}")
        if self.exit_code:
            reason = ("every cell was out longer than --max-outage"
                      if self.run.stopped_by_outage else "they kept aborting")
            self.get_logger().error(f"{progress.trials_not_run} trials not run ({reason}); "
                                    "continue with --resume")

    def _publish_status(self) -> None:
        progress = self.run.update_elapsed()
        counts = progress.by_outcome
        status = CampaignStatus()
        status.header.stamp = self.get_clock().now().to_msg()
        status.campaign_id = self.config.campaign_id
        status.design = self.config.design
        status.trials_total = progress.trials_total
        status.trials_done = progress.trials_done
        status.succeeded = counts[Outcome.SUCCESS.name]
        status.partial = counts[Outcome.PARTIAL.name]
        status.failed = counts[Outcome.FAILURE.name]
        status.rejected = counts[Outcome.REJECTED.name]
        status.success_rate = progress.success_rate
        status.elapsed_s = progress.elapsed_s
        status.eta_s = progress.eta_s
        status.finished = self.done
        status.aborted_attempts = progress.aborted_attempts
        status.trials_not_run = progress.trials_not_run
        for waiting in self.run.waiting():
            status.waiting_cells.append(waiting.cell or "/")
            status.waiting_reasons.append(f"{self._cell_name(waiting.cell)}: {waiting.reason}")
            status.waiting_retry_in_s.append(max(0.0, waiting.retry_in_s))
        if self.remote is not None:
            self.remote.add_waiting(status, self._cell_name)
        self._status_pub.publish(status)

    def _close(self) -> None:
        """Close the results file and release the directory's lock (each once)."""
        if self._suggesting is not None:
            self._suggesting.close()
        store = getattr(self, "store", None)
        if store is not None:
            store.close()
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def destroy_node(self) -> None:
        """Log the attempts left without a result, close the results file (every finished
        trial is already on disk)."""
        if self.started and not self.done:
            self.run.stop("no result before the trial scheduler stopped")
        self._close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run pegimp_ros trial_scheduler``; exits when the campaign ends."""
    holder: list[TrialScheduler] = []

    def make() -> TrialScheduler:
        holder.append(TrialScheduler())
        return holder[0]

    return run_node(make, args, until=lambda: bool(holder) and holder[0].done
                    and holder[0].drained(), drain_s=STOP_DRAIN_S,
                    exit_code=lambda: holder[0].exit_code if holder and holder[0].done else 0,
                    parameters=SCHEDULER_PARAMETERS,
                    summary="Runs a campaign: sends each planned trial to a cell and writes "
                            "campaign.yaml, trials.csv and results.csv.")


if __name__ == "__main__":
    raise SystemExit(main())
