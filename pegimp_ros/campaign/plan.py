"""Turn a campaign configuration into its ordered list of trials."""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Final, Protocol

import numpy as np

from pegimp_ros.campaign.config import CampaignConfig, CampaignConfigError
from pegimp_ros.campaign.designs import (
    DesignError,
    paper_design,
    read_design_file,
    uniform_design,
)
from pegimp_ros.campaign.store import PlannedTrial
from pegimp_ros.core.impedance import PARAMETER_NAMES, PEGS, ImpedanceError, ImpedanceParameters

#: ``suggest(peg, count, min_probability, seed) -> (count, 8) array`` for the suggested design.
SuggestFunction = Callable[[str, int, float, int], np.ndarray]
#: Sets asked of the predictor in one request of the suggested design.
SUGGEST_BATCH: Final = 1000


@dataclass(frozen=True)
class SuggestRequest:
    """One request to the predictor's suggest service."""

    peg: str
    count: int
    min_probability: float
    seed: int


class SuggestedSets:
    """The suggested design's sets, asked of the predictor one request after the other.

    Send :meth:`next_request`, hand its answer to :meth:`take`, until :meth:`next_request`
    is None; then :meth:`suggest` gives :func:`build_plan` the sets. Each peg is asked for
    ``count`` sets in batches of at most :data:`SUGGEST_BATCH`, the first seeded by
    (seed + the peg's index), each further one by the next seed.
    """

    def __init__(self, config: CampaignConfig) -> None:
        self._config = config
        self._rows: dict[str, list[Sequence[float]]] = {peg: [] for peg in config.pegs}
        self._requests: dict[str, int] = {peg: 0 for peg in config.pegs}

    def next_request(self) -> SuggestRequest | None:
        """The next request to send (pegs in the campaign's order); None when all are done."""
        for peg in self._config.pegs:
            missing = self._config.count - len(self._rows[peg])
            if missing > 0:
                seed = self._config.seed + PEGS.index(peg) + self._requests[peg]
                return SuggestRequest(peg, min(SUGGEST_BATCH, missing),
                                      self._config.min_probability, seed % 2**32)
        return None

    def take(self, request: SuggestRequest, rows: Sequence[Sequence[float]],
             error: str) -> bool:
        """The predictor's answer to ``request``; True when its peg has all its sets.

        :raises CampaignConfigError: the predictor reported an error or returned no set.
        """
        self._rows[request.peg].extend(rows)
        self._requests[request.peg] += 1
        if error or not rows:
            raise CampaignConfigError(
                f"the predictor could not suggest {self._config.count} sets for {request.peg}: "
                f"{error or 'no sets returned'}")
        return len(self._rows[request.peg]) >= self._config.count

    def received(self, peg: str) -> int:
        """Sets received for ``peg`` so far."""
        return len(self._rows[peg])

    def suggest(self, peg: str, count: int, min_probability: float, seed: int) -> np.ndarray:
        """The received sets of ``peg`` (a :data:`SuggestFunction` for :func:`build_plan`)."""
        rows = np.asarray(self._rows[peg][:count], dtype=np.float64)
        return rows.reshape(-1, len(PARAMETER_NAMES))


class GrowingPlan(Protocol):
    """A plan that grows while the campaign runs, as :class:`~pegimp_ros.campaign.scheduler.
    CampaignRun` asks it: :class:`pegimp_ros.adaptive.planner.AdaptivePlanner` (a layer above,
    so the run knows it by this interface only)."""

    @property
    def config(self) -> CampaignConfig: ...

    def top_up(self, idle_cells: int, queued: int,
               busy: Collection[int]) -> list[PlannedTrial]:
        """New trials to queue, already written to ``trials.csv``; possibly none."""
        ...

    def cancelled(self, queued: Collection[PlannedTrial]) -> list[int]:
        """Ids of queued (not yet sent) trials that are not to run."""
        ...

    def blocked(self) -> bool:
        """Nothing more can be proposed in this run."""
        ...

    def all_done(self) -> bool:
        """The campaign reached its stop rules."""
        ...

    def stop_reason(self, peg: str) -> str:
        """Why the peg is done ('' while it is not)."""
        ...


def build_plan(config: CampaignConfig,
               suggest: SuggestFunction | None = None) -> list[PlannedTrial]:
    """The campaign's trials: pegs in the configured order, then repeats, then design rows.

    The adaptive design starts with an empty plan: its trials are proposed as it runs.
    For the paper design, ``count`` > 0 picks a seeded random subset of that many of the 6561
    rows (kept in the authors' loop order); 0 runs them all. Trial ids count from 0 over the
    whole campaign. Each peg gets its own random draw of the
    design, seeded by (seed, peg), so adding a peg does not change another peg's sets.

    :raises CampaignConfigError: the design cannot be built (file unreadable, invalid sets,
        no predictor for the suggested design).
    """
    if config.design == "adaptive":
        return []  # proposed while the campaign runs (pegimp_ros.adaptive.planner)
    try:
        if config.design == "file":
            per_peg = _file_design(config)
        else:
            per_peg = [(peg, _peg_design(config, peg, suggest)) for peg in config.pegs]
    except DesignError as error:
        raise CampaignConfigError(str(error)) from error
    plan: list[PlannedTrial] = []
    for peg, x in per_peg:
        for _ in range(config.repeats):
            for row_number, row in enumerate(x):
                try:
                    parameters = ImpedanceParameters.from_sequence(row)
                except ImpedanceError as error:
                    raise CampaignConfigError(
                        f"design row {row_number + 1} for {peg} is not renderable: {error}") \
                        from error
                plan.append(PlannedTrial(len(plan), peg, parameters))
    if not plan:
        raise CampaignConfigError("the design holds no trials for the configured pegs")
    return plan


def _file_design(config: CampaignConfig) -> list[tuple[str, np.ndarray]]:
    """The design file's rows for each peg: all rows for every peg, or, when the file has a
    peg column, each peg's own rows (a peg the campaign does not list is refused)."""
    x, pegs = read_design_file(config.design_file)
    if pegs is None:
        return [(peg, x) for peg in config.pegs]
    unknown = sorted(set(pegs) - set(config.pegs))
    if unknown:
        raise CampaignConfigError(
            f"design file {config.design_file} has rows for {', '.join(unknown)}, "
            f"which the campaign does not list (pegs: {', '.join(config.pegs)})")
    labels = np.asarray(pegs)
    return [(peg, x[labels == peg]) for peg in config.pegs]


def _peg_design(config: CampaignConfig, peg: str,
                suggest: SuggestFunction | None) -> np.ndarray:
    """One peg's rows of the paper, uniform or suggested design, seeded by (seed, peg)."""
    seed = [config.seed, PEGS.index(peg)]
    if config.design == "paper":
        x = paper_design(seed)
        if 0 < config.count < len(x):
            # A seeded random subset of the 3^8 rows, kept in the authors' order.
            rows = np.random.default_rng([config.seed, PEGS.index(peg), 1]).choice(
                len(x), size=config.count, replace=False)
            x = x[np.sort(rows)]
        return x
    if config.design == "uniform":
        return uniform_design(config.count, seed)
    if suggest is None:
        raise CampaignConfigError("the suggested design needs the predictor's suggest service")
    x = np.asarray(suggest(peg, config.count, config.min_probability,
                           config.seed + PEGS.index(peg)), dtype=np.float64)
    if x.shape[0] < config.count:
        raise CampaignConfigError(
            f"the predictor suggested only {x.shape[0]} of {config.count} sets "
            f"for {peg} at p >= {config.min_probability}")
    return x
