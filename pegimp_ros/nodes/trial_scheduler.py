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
from collections.abc import Sequence
from typing import Any, Final

import numpy as np
import rclpy
from rclpy.node import Node

from pegimp_msgs.msg import CampaignStatus, TrialCommand, TrialResult
from pegimp_msgs.srv import SuggestImpedance
from pegimp_ros.campaign.adaptive import AdaptivePlanner
from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.lock import CampaignLock, CampaignLockedError
from pegimp_ros.campaign.plan import build_plan
from pegimp_ros.campaign.remote import DEFAULT_SKEW_WARN_S
from pegimp_ros.campaign.scheduler import AttemptResult, CampaignRun, Dispatch
from pegimp_ros.campaign.store import CampaignStore
from pegimp_ros.core.impedance import PARAMETER_NAMES
from pegimp_ros.nodes.adaptive_parameters import ADAPTIVE_PARAMETERS, make_planner
from pegimp_ros.nodes.common import (
    CAMPAIGN_STATUS_TOPIC,
    LATCHED_QOS,
    RECORDED_RESULTS_TOPIC,
    RELIABLE_QOS,
    SUGGEST_SERVICE,
    TRIAL_COMMAND_TOPIC,
    TRIAL_RESULT_TOPIC,
    NodeParameterError,
    ParameterSpec,
    declare_parameters,
    run_node,
)
from pegimp_ros.nodes.convert import parameters_to_msg
from pegimp_ros.nodes.remote_cells import RemoteCells
from pegimp_ros.robot.base import Outcome

SCHEDULER_PARAMETERS: Final[tuple[ParameterSpec, ...]] = (
    ParameterSpec("campaign_id", "campaign", "name of the campaign (letters, digits, _ . -)"),
    ParameterSpec("pegs", ["square"], "pegs to run, in order: triangle square hexagon cylinder"),
    ParameterSpec("design", "paper", "design",
                  choices=("paper", "uniform", "file", "suggested", "adaptive")),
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
_LOG_PERIOD_S: Final = 5.0


def _topic(cell: str, name: str) -> str:
    return f"{cell}/{name}" if cell else name


class TrialScheduler(Node):
    """Thin shell over :class:`CampaignRun`: dispatches commands, feeds results back."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("trial_scheduler", **node_kwargs)
        values = declare_parameters(self, SCHEDULER_PARAMETERS)
        self._status_period_s = values.pop("status_period_s")
        self._service_timeout_s = values.pop("service_timeout_s")
        self._discovery_deadline = time.monotonic() + values.pop("discovery_timeout_s")
        self._command_subscribers = values.pop("command_subscribers")
        self._result_subscribers = values.pop("result_subscribers")
        max_outage_s = values.pop("max_outage_s")
        confirm_recording = bool(values.pop("confirm_recording"))
        addresses = [a for a in values.pop("cell_addresses")]
        remote = (bool(values.pop("remote_cells")), float(values.pop("clock_skew_warn_s")))
        self._started_dispatching = False
        planner = self._open_campaign(values)
        self._addresses = {cell: (addresses[i] if i < len(addresses) else "")
                           for i, cell in enumerate(self.config.cells)}
        self.run = CampaignRun(self.store, self.config.cells, self.config.trial_timeout_s,
                               self.config.max_retries, self.config.limit,
                               max_outage_s=max_outage_s,
                               confirm_recording=confirm_recording, planner=planner)
        self.done = False
        self.exit_code = 0
        self._create_endpoints(remote, confirm_recording)
        self._recorders_checked = -math.inf
        self._tick_timer = self.create_timer(_TICK_S, self._on_tick)
        self._status_timer = self.create_timer(self._status_period_s, self._publish_status)
        self._last_log = 0.0
        self._waiting_logged = False
        resumed = len(self.store.finished)
        self.get_logger().info(
            f"campaign {self.config.campaign_id}: {len(self.store.plan)} trials "
            f"({self.config.design} design, pegs {', '.join(self.config.pegs)}, "
            f"{len(self.config.cells)} cell(s)) in {self.config.output_dir}"
            + (f"; resuming with {resumed} already done" if resumed else ""))
        self._publish_status()

    def _open_campaign(self, values: dict[str, Any]) -> AdaptivePlanner | None:
        """Config, the directory's writer lock, the store and (adaptive design) the planner."""
        values["pegs"] = tuple(values["pegs"])
        values["cells"] = tuple(values["cells"]) or ("",)
        self._lock: CampaignLock | None = None
        try:
            self.config = CampaignConfig(**values)
            self.config.directory.mkdir(parents=True, exist_ok=True)
            self._lock = CampaignLock.acquire(self.config.directory)
            self.store = CampaignStore.open(
                self.config, lambda: build_plan(self.config, self._suggest))
        except (CampaignConfigError, CampaignLockedError, OSError) as error:
            if self._lock is not None:
                self._lock.release()
            raise NodeParameterError(str(error)) from error
        try:
            return make_planner(self, self.config, self.store)
        except CampaignConfigError as error:
            self.store.close()
            self._lock.release()
            raise NodeParameterError(str(error)) from error

    def _create_endpoints(self, remote: tuple[bool, float], confirm_recording: bool) -> None:
        """Command publishers, result subscriptions (local or remote cells), status."""
        self._command_pubs = {
            cell: self.create_publisher(TrialCommand, _topic(cell, TRIAL_COMMAND_TOPIC),
                                        RELIABLE_QOS) for cell in self.config.cells}
        # Remote cells: subscribed per cell once its bridge shows which QoS it offers.
        self.remote = RemoteCells(self, self.config.cells, remote[1], self._on_result) \
            if remote[0] else None
        self._result_subs = [
            self.create_subscription(TrialResult, _topic(cell, TRIAL_RESULT_TOPIC),
                                     functools.partial(self._on_result, cell), RELIABLE_QOS)
            for cell in self.config.cells] if self.remote is None else []
        self._status_pub = self.create_publisher(CampaignStatus, CAMPAIGN_STATUS_TOPIC,
                                                 LATCHED_QOS)
        self._recorded_sub = self.create_subscription(
            TrialResult, RECORDED_RESULTS_TOPIC, self._on_recorded, RELIABLE_QOS) \
            if confirm_recording else None

    # --- the suggested design -------------------------------------------------------------------
    def _suggest(self, peg: str, count: int, min_probability: float, seed: int) -> np.ndarray:
        client = self.create_client(SuggestImpedance, SUGGEST_SERVICE)
        try:
            if not client.wait_for_service(timeout_sec=self._service_timeout_s):
                raise CampaignConfigError(
                    f"the suggested design needs the predictor: service "
                    f"{self.resolve_service_name(SUGGEST_SERVICE)} is not available after "
                    f"{self._service_timeout_s:g} s (start it with `pegimp run predictor`)")
            rows: list[list[float]] = []
            batch_seed = seed
            while len(rows) < count:
                request = SuggestImpedance.Request(
                    peg=peg, count=min(1000, count - len(rows)),
                    min_probability=min_probability, seed=batch_seed % 2**32)
                future = client.call_async(request)
                rclpy.spin_until_future_complete(self, future,
                                                 timeout_sec=self._service_timeout_s + 60.0)
                response = future.result()
                if response is None:
                    raise CampaignConfigError("the predictor did not answer the suggest request")
                rows.extend([getattr(p, n) for n in PARAMETER_NAMES] for p in response.parameters)
                if response.error or not response.parameters:
                    raise CampaignConfigError(
                        f"the predictor could not suggest {count} sets for {peg}: "
                        f"{response.error or 'no sets returned'}")
                batch_seed += 1
            self.get_logger().info(f"predictor ({response.model_id}) suggested {len(rows)} "
                                   f"sets for {peg}")
            return np.asarray(rows[:count], dtype=np.float64)
        finally:
            self.destroy_client(client)

    # --- the campaign loop ----------------------------------------------------------------------
    def _cell_ready(self, cell: str) -> bool:
        """The cell's bridge is there, and every recorder listens to its commands and results."""
        result_topic = self.resolve_topic_name(_topic(cell, TRIAL_RESULT_TOPIC))
        if self.remote is not None:
            self.remote.subscribe_results(cell, result_topic)
        if (self._command_pubs[cell].get_subscription_count() >= self._command_subscribers
                and self.count_subscribers(result_topic) < self._result_subscribers):
            self.get_logger().info(f"holding commands for {cell or '/'}: fewer than "
                                   f"{self._result_subscribers} result subscribers", once=True)
        return (self._command_pubs[cell].get_subscription_count() >= self._command_subscribers
                and self.count_subscribers(result_topic) >= self._result_subscribers
                and self.count_publishers(result_topic) > 0)

    def _dispatch(self) -> None:
        if self.done:
            return
        for dispatch in self.run.next_dispatches_for(self._ready_cells()):
            self._send(dispatch)
        if self.run.finished:
            self._finish()

    def _ready_cells(self) -> tuple[str, ...]:
        ready = tuple(cell for cell in self.config.cells if self._cell_ready(cell))
        if self.remote is not None:
            self.remote.update(ready)
        if not self._started_dispatching:
            # Start when every cell is there, so that the work spreads over all of them.
            waiting = time.monotonic() < self._discovery_deadline
            if waiting and len(ready) < len(self.config.cells):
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

    def _cell_name(self, cell: str) -> str:
        address = self._addresses.get(cell, "")
        return (cell or "/") + (f" ({address})" if address else "")

    def _log_notices(self) -> None:
        for notice in self.run.notices:
            for cell in self.config.cells:
                prefix = f"cell {cell or '/'}"
                if notice.startswith(prefix + ":") or notice.startswith(prefix + " "):
                    notice = f"cell {self._cell_name(cell)}" + notice[len(prefix):]
                    break
            self.get_logger().warning(notice)
        self.run.notices.clear()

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
        row = self.run.on_result(cell, AttemptResult(
            msg.trial_id, msg.attempt, outcome, msg.detail, msg.duration_s,
            msg.insertion_depth_m, msg.final_z_m, msg.backend, started=msg.trial_started,
            invalid=msg.command_invalid, wrench_samples=msg.wrench_samples,
            wrench_samples_expected=msg.wrench_samples_expected))
        if row is None and outcome in (Outcome.ABORTED, Outcome.REJECTED):
            self.get_logger().warning(f"trial {msg.trial_id} attempt {msg.attempt} on "
                                      f"{self._cell_name(cell)}: {outcome.name} ({msg.detail})")
        elif row is not None and not row.samples_complete:
            self.get_logger().warning(
                f"trial {row.trial_id}: {row.outcome} with incomplete wrench data "
                f"({row.wrench_samples} of {row.wrench_samples_expected} samples)")
        self._log_notices()
        self._dispatch()

    def _on_recorded(self, msg: TrialResult) -> None:
        if msg.campaign_id != self.config.campaign_id or self.done:
            return
        row = self.run.on_recorded(msg.trial_id, msg.attempt)
        if row is not None and not row.samples_complete:
            self.get_logger().warning(
                f"trial {row.trial_id}: {row.outcome} with incomplete wrench data "
                f"({row.wrench_samples} of {row.wrench_samples_expected} samples)")
        self._log_notices()
        self._dispatch()

    def _on_tick(self) -> None:
        now = time.monotonic()
        if self._recorded_sub is not None and now - self._recorders_checked >= 0.5:
            self._recorders_checked = now
            self.run.set_recorders(frozenset(
                bytes(info.endpoint_gid)
                for info in self.get_publishers_info_by_topic(RECORDED_RESULTS_TOPIC)))
        if self.remote is not None:
            self.remote.check_replaced(self.run)
        self.run.on_tick()
        self._log_notices()
        self._dispatch()
        now = time.monotonic()
        if now - self._last_log >= _LOG_PERIOD_S and self.run.progress.done_this_run:
            self._last_log = now
            self.get_logger().info(self.run.update_elapsed().line())

    def _finish(self) -> None:
        self.done = True
        self._log_notices()
        progress = self.run.progress
        not_run = self.run.not_run()
        if self.run.complete:
            state = "complete"
        elif self.config.limit and not self.run.stopped_by_outage and \
                progress.done_this_run >= self.config.limit:
            state = f"stopped at the limit of {self.config.limit}"
        else:
            state = "stopped"
            self.exit_code = EXIT_NOT_RUN
        progress.not_run = len(not_run) if self.exit_code else progress.not_run
        self._publish_status()
        if self.run.planner is not None:
            for peg in self.config.pegs:
                reason = self.run.planner.stop_reason(peg)
                self.get_logger().info(reason or f"{peg}: not finished")
        self.get_logger().info(f"campaign {self.config.campaign_id} {state}: {progress.line()}; "
                               f"results in {self.store.directory / 'results.csv'}")
        if self.exit_code:
            reason = ("every cell was out longer than --max-outage"
                      if self.run.stopped_by_outage else "they kept aborting")
            self.get_logger().error(f"{len(not_run)} trials not run ({reason}); continue with "
                                    "--resume")

    def _publish_status(self) -> None:
        progress = self.run.update_elapsed()
        counts = progress.by_outcome
        status = CampaignStatus()
        status.header.stamp = self.get_clock().now().to_msg()
        status.campaign_id = self.config.campaign_id
        status.design = self.config.design
        status.trials_total = progress.total
        status.trials_done = progress.done
        status.succeeded = counts["SUCCESS"]
        status.partial = counts["PARTIAL"]
        status.failed = counts["FAILURE"]
        status.rejected = counts["REJECTED"]
        status.success_rate = progress.success_rate
        status.elapsed_s = progress.elapsed_s
        status.eta_s = progress.eta_s
        status.finished = self.done
        status.aborted_attempts = progress.aborted_attempts
        status.trials_not_run = progress.not_run
        for waiting in self.run.waiting():
            status.waiting_cells.append(waiting.cell or "/")
            status.waiting_reasons.append(f"{self._cell_name(waiting.cell)}: {waiting.reason}")
            status.waiting_retry_in_s.append(max(0.0, waiting.retry_in_s))
        if self.remote is not None:
            self.remote.add_waiting(status, self._cell_name)
        self._status_pub.publish(status)

    def destroy_node(self) -> None:
        """Close the results file (every finished trial is already on disk)."""
        store = getattr(self, "store", None)
        if store is not None:
            store.close()
        lock = getattr(self, "_lock", None)
        if lock is not None:
            lock.release()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run pegimp_ros trial_scheduler``; exits when the campaign ends."""
    holder: list[TrialScheduler] = []

    def make() -> TrialScheduler:
        holder.append(TrialScheduler())
        return holder[0]

    return run_node(make, args, until=lambda: bool(holder) and holder[0].done,
                    exit_code=lambda: holder[0].exit_code if holder and holder[0].done else 0,
                    parameters=SCHEDULER_PARAMETERS,
                    summary="Runs a campaign: sends each planned trial to a cell and writes "
                            "campaign.yaml, trials.csv and results.csv.")


if __name__ == "__main__":
    raise SystemExit(main())
