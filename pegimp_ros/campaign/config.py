"""Campaign configuration: what to run, validated before anything starts."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Final

from pegimp_ros.campaign.designs import DESIGNS
from pegimp_ros.campaign.goals import ADAPTIVE_GOALS
from pegimp_ros.core.errors import PegimpError
from pegimp_ros.core.impedance import ImpedanceError, validate_peg

_NAMESPACE: Final = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)*$")
#: Fields that may differ between runs of one campaign without changing what it means.
#: An adaptive campaign's stop rules may change too: a resumed run with a larger budget or
#: target continues where the last one stopped.
RUNTIME_FIELDS: Final = frozenset({"limit", "output_dir", "target_successes", "budget"})


class CampaignConfigError(PegimpError, ValueError):
    """A campaign configuration that cannot run."""


@dataclass(frozen=True)
class CampaignConfig:
    """Everything that defines a campaign. ``cells`` are node namespaces ('' = none)."""

    campaign_id: str
    pegs: tuple[str, ...]
    design: str
    output_dir: str
    seed: int = 0
    count: int = 0
    repeats: int = 1
    trial_timeout_s: float = 60.0
    max_retries: int = 2
    cells: tuple[str, ...] = ("",)
    design_file: str = ""
    min_probability: float = 0.5
    limit: int = 0
    #: Adaptive design: stop a peg at this many verified successes (0 = no target).
    target_successes: int = 0
    #: Adaptive design: at most this many trials per peg (0 = no budget).
    budget: int = 0
    #: Adaptive design: sets per model update (0 = one per idle cell).
    batch: int = 0
    #: Adaptive design: candidate sets, ``paper`` (the peg's paper design, seeded by ``seed``),
    #: ``uniform`` (``pool_size`` sets, seeded), ``replay`` (the replay data's) or a design file
    #: ('' = free proposals inside the renderable limits).
    pool: str = ""
    #: Adaptive design with ``pool: uniform``: sets in the pool (0 with ``uniform``: 6561).
    pool_size: int = 0
    #: Adaptive design: feasibility model directory used as the prior ('' = none).
    prior: str = ""
    #: Adaptive design: ``successes`` or ``map``.
    goal: str = "successes"
    #: Adaptive design with ``pool: replay``: the replay data the pool is read from.
    replay_data: str = ""

    def __post_init__(self) -> None:
        if not self.campaign_id or not re.fullmatch(r"[A-Za-z0-9_.-]+", self.campaign_id):
            raise CampaignConfigError(
                f"campaign_id {self.campaign_id!r} must be non-empty letters, digits, _ . -")
        if not self.pegs:
            raise CampaignConfigError("no peg given; choose from triangle square hexagon cylinder")
        for peg in self.pegs:
            try:
                validate_peg(peg)
            except ImpedanceError as error:
                raise CampaignConfigError(str(error)) from error
        if len(set(self.pegs)) != len(self.pegs):
            raise CampaignConfigError(f"a peg is listed twice: {', '.join(self.pegs)}")
        if self.design not in DESIGNS:
            raise CampaignConfigError(
                f"unknown design {self.design!r}; known designs: {', '.join(DESIGNS)}")
        if self.design in ("uniform", "suggested") and self.count <= 0:
            raise CampaignConfigError(
                f"the {self.design} design needs count > 0 (sets per peg), got {self.count}")
        if self.design == "file" and not self.design_file:
            raise CampaignConfigError("the file design needs design_file (CSV, YAML or txt)")
        if self.repeats < 1:
            raise CampaignConfigError(f"repeats must be at least 1, got {self.repeats}")
        if self.design == "paper" and self.count > 6561:
            raise CampaignConfigError(
                f"the paper design has 6561 sets per peg; count {self.count} is more")
        if self.count < 0:
            raise CampaignConfigError(f"count must not be negative, got {self.count}")
        if not (self.trial_timeout_s > 0 and math.isfinite(self.trial_timeout_s)):
            raise CampaignConfigError(
                f"trial_timeout_s must be positive, got {self.trial_timeout_s}")
        if self.max_retries < 0:
            raise CampaignConfigError(f"max_retries must not be negative, got {self.max_retries}")
        if self.limit < 0:
            raise CampaignConfigError(f"limit must not be negative, got {self.limit}")
        if not 0.0 <= self.min_probability <= 1.0:
            raise CampaignConfigError(
                f"min_probability must lie in [0, 1], got {self.min_probability}")
        if not self.cells:
            raise CampaignConfigError("at least one cell is needed")
        for cell in self.cells:
            if not _NAMESPACE.match(cell):
                raise CampaignConfigError(
                    f"cell namespace {cell!r} is not a ROS namespace like /cell1 (or '')")
        if len(set(self.cells)) != len(self.cells):
            raise CampaignConfigError(f"a cell is listed twice: {self.cells}")
        if not self.output_dir:
            raise CampaignConfigError("output_dir is required")
        self._check_adaptive()

    def _check_adaptive(self) -> None:
        """The adaptive design's options: at least one stop rule, a known goal, a pool source."""
        if self.design != "adaptive":
            return
        if self.target_successes < 0 or self.budget < 0 or self.batch < 0:
            raise CampaignConfigError("target_successes, budget and batch must not be negative")
        if self.target_successes == 0 and self.budget == 0:
            raise CampaignConfigError("the adaptive design needs a stop rule: "
                                      "--target-successes K and/or --budget N")
        if self.goal not in ADAPTIVE_GOALS:
            raise CampaignConfigError(f"unknown goal {self.goal!r}; use one of "
                                      f"{', '.join(ADAPTIVE_GOALS)}")
        if self.pool == "replay" and not self.replay_data:
            raise CampaignConfigError("--pool replay needs --backend replay --replay-data PATH")
        if self.pool_size < 0:
            raise CampaignConfigError(f"pool_size must not be negative, got {self.pool_size}")
        if self.pool_size and self.pool != "uniform":
            raise CampaignConfigError("--pool-size N needs --pool uniform (the size of a "
                                      "uniform pool)")
        if self.repeats != 1:
            raise CampaignConfigError("the adaptive design runs each proposed set once "
                                      "(--repeats 1)")

    @property
    def directory(self) -> Path:
        return Path(self.output_dir)

    def identity(self) -> dict[str, Any]:
        """The fields that must match for a campaign directory to be resumed."""
        data = self.to_dict()
        for name in RUNTIME_FIELDS:
            data.pop(name, None)
        return data

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["pegs"] = list(self.pegs)
        data["cells"] = list(self.cells)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CampaignConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise CampaignConfigError(f"unknown campaign settings: {', '.join(sorted(unknown))}")
        values = dict(data)
        for name in ("pegs", "cells"):
            if name in values:
                values[name] = tuple(values[name])
        return cls(**values)


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Create the campaign directory if needed and check that it is writable."""
    directory = Path(path)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CampaignConfigError(f"cannot create output directory {directory}: "
                                  f"{error.strerror or error}") from error
    if not directory.is_dir():
        raise CampaignConfigError(f"output path {directory} is not a directory")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise CampaignConfigError(f"output directory {directory} is not writable")
    return directory
