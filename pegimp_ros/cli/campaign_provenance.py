"""``pegimp campaign``: the record of what ran (:mod:`pegimp_ros.campaign.provenance`) from the
command line, and the monitor that tells it what each cell's bridge and FRI monitor say."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import pegimp_ros
from pegimp_ros.cli import campaign_remote
from pegimp_ros.cli._arguments import backend_values

if TYPE_CHECKING:
    from pegimp_ros.campaign.config import CampaignConfig
    from pegimp_ros.campaign.provenance import RunLog
    from pegimp_ros.campaign.run import CampaignMonitor

#: The predictor's model when no ``--model`` is given (``learning.artifact.SHIPPED_MODEL_DIR``,
#: named here so that the record does not import torch).
SHIPPED_MODEL_DIR: Final = Path(pegimp_ros.__file__).resolve().parent / "models" / \
    "pegimp_feasibility"


def run_log(args: argparse.Namespace, config: CampaignConfig) -> RunLog:
    """This run's entry: software, host, design, seed, backend and options, models."""
    from pegimp_ros.campaign.provenance import (
        RunLog,
        now_text,
        public_options,
        software,
        this_host,
    )

    remote = bool(campaign_remote.remote_cells(args))
    entry: dict[str, Any] = {
        "started_at": now_text(), "resumed": bool(args.resume), "software": software(),
        "host": this_host(), "design": config.design, "seed": config.seed,
        "backend": "on the cell PCs (pegimp cell)" if remote else args.backend,
        "backend_options": {} if remote else public_options(backend_values(args,
                                                                            args.backend)),
        "models": _models(args, config), "cells": {}}
    if config.limit:
        entry["limit"] = config.limit
    return RunLog(Path(config.output_dir), config.campaign_id, entry)


def _models(args: argparse.Namespace, config: CampaignConfig) -> dict[str, dict[str, str]]:
    """Path and sha256 of each model the run loads: the predictor's, the adaptive prior."""
    from pegimp_ros.campaign.provenance import model_entry

    models = {}
    if not args.no_predictor:
        models["predictor"] = model_entry(Path(args.model).resolve() if args.model
                                          else SHIPPED_MODEL_DIR)
    if config.prior:
        models["prior"] = model_entry(Path(config.prior).resolve())
    return models


def end_at_limit(config: CampaignConfig, exit_code: int) -> str | None:
    """``stopped at --limit N`` for a run that ended well at its limit with trials left."""
    from pegimp_ros.campaign.run import finished_trials
    from pegimp_ros.campaign.supervisor import ExitCode

    if exit_code != ExitCode.OK or not config.limit or config.design == "adaptive" \
            or finished_trials(config):
        return None
    return f"stopped at --limit {config.limit}"


def monitor_opener(log: RunLog | None,
                   cells: tuple[str, ...]) -> Callable[[str], CampaignMonitor]:
    """How the run opens its monitor: one that reports each cell to ``log``, and lets it
    write its entry once the scheduler (which creates campaign.yaml) reports."""
    def open_monitor(campaign_id: str) -> CampaignMonitor:
        from pegimp_ros.nodes.campaign_monitor import CampaignMonitorNode

        if log is None:
            return CampaignMonitorNode(campaign_id)
        def on_status() -> None:
            if not log.written:
                log.begin()

        return CampaignMonitorNode(
            campaign_id, cells, on_cell=lambda cell, values: log.note("cells", cell, values),
            on_status=on_status)

    return open_monitor
