"""``pegimp analyze INPUT --trial N --out DIR``: one trial's FRI torques next to its wrench."""

from __future__ import annotations

import math
from pathlib import Path

from pegimp_ros.cli.main import CommandError, plural


def plot_one_trial(source: Path, trial_id: int, out: Path) -> int:
    """Draw OUT/trial_N.png from a bag, a .mcap file or a campaign directory's bags."""
    from pegimp_ros.analysis.trial_plot import TrialPlotError, load_trial, plot_trial
    from pegimp_ros.records import RESULTS_FILE, campaign_bags

    if not source.exists():
        raise CommandError(f"{source}: no such file or directory")
    bags = campaign_bags(source) if (source / RESULTS_FILE).is_file() else [source]
    if not bags:
        raise CommandError(f"{source}: no bag to read trial {trial_id} from")
    try:
        streams = load_trial(bags, trial_id)
    except TrialPlotError as error:
        raise CommandError(str(error)) from error
    out.mkdir(parents=True, exist_ok=True)
    path = plot_trial(streams, out / f"trial_{trial_id}.png")
    span = (streams.end_ns - streams.start_ns) / 1e9
    robot = (f"{streams.duration_s:.2f} s on the robot, " if math.isfinite(streams.duration_s)
             else "")
    print(f"trial {trial_id} ({robot}{span:.2f} s recorded): "
          f"{plural(len(streams.external), 'external torque')}"
          f", {plural(len(streams.bridge_wrench), 'bridge wrench sample')}, "
          f"{plural(len(streams.fri_wrench), 'FRI wrench sample')}; figure: {path}")
    return 0
