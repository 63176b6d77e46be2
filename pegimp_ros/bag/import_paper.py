"""Convert the authors' published data files into a bag of TrialCommand/TrialResult messages.

Each row of ``parameters_<peg>.txt`` becomes one ``/pegimp/trial_command`` and one
``/pegimp/trial_result``: campaign ``paper-<peg>``, trial_id = row index in the file,
attempt 1, backend ``paper``, outcome SUCCESS (success), PARTIAL (partialSuccess and not
success) or FAILURE.
The files hold only the parameters and the labels, so the measured quantities of a result
(duration, depth, final z, peak wrench) are NaN and wrench_samples is 0. Timestamps are
synthetic and strictly increasing in row order (pegs in the order of ``PEGS``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Final

from pegimp_ros.bag.errors import BagError
from pegimp_ros.bag.qos import QosProfile
from pegimp_ros.bag.writer import BagWriter
from pegimp_ros.core.impedance import PEGS
from pegimp_ros.core.outcome import TRIAL_COMMAND_TYPE, TRIAL_RESULT_TYPE
from pegimp_ros.core.paper_data import PaperDataError, PaperTrials, paper_file, read_paper_file

if TYPE_CHECKING:
    from pegimp_msgs.msg import TrialCommand, TrialResult

COMMAND_TOPIC: Final = "/pegimp/trial_command"
RESULT_TOPIC: Final = "/pegimp/trial_result"
COMMAND_TYPE: Final = TRIAL_COMMAND_TYPE
RESULT_TYPE: Final = TRIAL_RESULT_TYPE
BACKEND: Final = "paper"
#: Synthetic clock: the first command at START_NS, one trial every TRIAL_PERIOD_NS, the
#: result half a period after its command.
START_NS: Final = 1_600_000_000 * 1_000_000_000
TRIAL_PERIOD_NS: Final = 10 * 1_000_000_000
_NAN: Final = math.nan


def campaign_id(peg: str) -> str:
    """Campaign name of the imported trials of ``peg``."""
    return f"paper-{peg}"


def import_paper(txt_dir: str | Path, out_dir: str | Path, compression: str = "zstd") -> Path:
    """Write the trials of every ``parameters_<peg>.txt`` in ``txt_dir`` as the bag ``out_dir``.

    :returns: the bag directory.
    :raises BagError: no data file in ``txt_dir``, a malformed file, or ``out_dir`` exists.
    """
    from rclpy.serialization import serialize_message

    trials = _read_trials(Path(txt_dir))
    qos = [QosProfile(history="keep_last", depth=10, reliability="reliable",
                      durability="volatile")]
    out = Path(out_dir)
    with BagWriter(out, compression=compression,
                   custom_data={"source": "published impedance data (Lachner et al.)"}) as bag:
        bag.add_topic(COMMAND_TOPIC, COMMAND_TYPE, qos)
        bag.add_topic(RESULT_TOPIC, RESULT_TYPE, qos)
        slot = 0
        for peg, data in trials:
            for row in range(len(data)):
                command_ns = START_NS + slot * TRIAL_PERIOD_NS
                result_ns = command_ns + TRIAL_PERIOD_NS // 2
                command, result = _messages(peg, data, row, command_ns, result_ns)
                bag.write(COMMAND_TOPIC, serialize_message(command), command_ns, command_ns)
                bag.write(RESULT_TOPIC, serialize_message(result), result_ns, result_ns)
                slot += 1
    return out


def _read_trials(source: Path) -> list[tuple[str, PaperTrials]]:
    """The trials of each peg with a data file in ``source``, in the order of ``PEGS``."""
    if not source.is_dir():
        expected = ", ".join(paper_file(Path(), peg).name for peg in PEGS)
        raise BagError(f"{source} {'is not a directory' if source.exists() else 'does not exist'}"
                       f": expected the authors' data directory, a folder with any of {expected}")
    files = [(peg, paper_file(source, peg)) for peg in PEGS]
    files = [(peg, path) for peg, path in files if path.is_file()]
    if not files:
        raise BagError(f"no parameters_<peg>.txt file in {source}")
    try:
        return [(peg, read_paper_file(path, peg)) for peg, path in files]
    except PaperDataError as error:
        raise BagError(str(error)) from error


def _messages(peg: str, data: PaperTrials, row: int, command_ns: int,
              result_ns: int) -> tuple[TrialCommand, TrialResult]:
    """The command and the result of one row of the authors' data."""
    from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg
    from pegimp_msgs.msg import TrialCommand, TrialResult

    campaign = campaign_id(peg)
    values = [float(v) for v in data.x[row]]
    parameters = ImpedanceParametersMsg(
        k_x=values[0], k_y=values[1], k_z=values[2], k_a=values[3], k_b=values[4],
        k_c=values[5], zeta_t=values[6], zeta_r=values[7])
    command = TrialCommand()
    command.header.stamp.sec, command.header.stamp.nanosec = divmod(command_ns, 1_000_000_000)
    command.campaign_id = campaign
    command.trial_id = row
    command.attempt = 1
    command.peg = peg
    command.parameters = parameters
    command.timeout_s = 0.0
    result = TrialResult()
    result.header.stamp.sec, result.header.stamp.nanosec = divmod(result_ns, 1_000_000_000)
    result.campaign_id = campaign
    result.trial_id = row
    result.attempt = 1
    result.peg = peg
    result.parameters = parameters
    if data.success[row]:
        result.outcome = TrialResult.SUCCESS
    elif data.partial[row]:
        result.outcome = TrialResult.PARTIAL
    else:
        result.outcome = TrialResult.FAILURE
    result.detail = "published data: outcome label only"
    result.duration_s = _NAN
    result.insertion_depth_m = _NAN
    result.final_z_m = _NAN
    for vector in (result.peak_wrench.force, result.peak_wrench.torque):
        vector.x = vector.y = vector.z = _NAN
    result.backend = BACKEND
    result.wrench_samples = 0
    return command, result
