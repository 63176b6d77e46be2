"""2 kB of garbage in the middle chunk of a finished bag: ``pegimp bag info`` and
``pegimp analyze`` name the chunk and the repair (one line, exit 2); ``pegimp bag recover``
keeps every other chunk, read back by rosbags. Real bags from the project's writer, flushed
once per trial as the recorder does (one chunk per flush)."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from pegimp_ros.bag.check import format_time
from pegimp_ros.cli.main import main as pegimp

TRIALS = 9
WRENCH_PER_TRIAL = 400
DAMAGED = 4  # the trial (and chunk, from 0) that the garbage hits
START_NS = 1_700_000_000 * 10**9


def _write_bag(directory: Path) -> None:
    """One trial per flush: its wrench stream, then its TrialResult."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from pegimp_msgs.msg import TrialResult
    from pegimp_ros.bag import BagWriter

    rng = random.Random(1)
    with BagWriter(directory) as bag:
        bag.add_topic("/pegimp/wrench", "geometry_msgs/msg/WrenchStamped")
        bag.add_topic("/pegimp/trial_result", "pegimp_msgs/msg/TrialResult")
        for trial in range(TRIALS):
            for sample in range(WRENCH_PER_TRIAL):
                wrench = WrenchStamped()
                wrench.header.stamp.sec = trial
                wrench.header.stamp.nanosec = sample
                wrench.wrench.force.x = rng.uniform(-50, 50)  # noise: chunks compress poorly
                wrench.wrench.torque.z = rng.uniform(-5, 5)
                at = START_NS + trial * 10**9 + sample * 10**6
                bag.write("/pegimp/wrench", serialize_message(wrench), at)
            result = TrialResult()
            result.campaign_id = "damage"
            result.trial_id = trial
            result.attempt = 1
            result.peg = "square"
            result.parameters.k_x = result.parameters.k_y = result.parameters.k_z = 500.0
            result.parameters.k_a = result.parameters.k_b = result.parameters.k_c = 50.0
            result.parameters.zeta_t = result.parameters.zeta_r = 0.5
            result.outcome = TrialResult.SUCCESS if trial % 2 else TrialResult.FAILURE
            result.final_z_m = -0.2
            bag.write("/pegimp/trial_result", serialize_message(result),
                      START_NS + trial * 10**9 + WRENCH_PER_TRIAL * 10**6)
            bag.flush()


def _damage(file: Path, zero_crcs: bool) -> tuple[int, int, int]:
    """Overwrite 2 kB in the middle of chunk DAMAGED; return its offset and time range.

    With ``zero_crcs`` every chunk's CRC field is cleared first, as in bags written before
    chunk CRCs were on: the damage is then found by the record checks alone.
    """
    with open(file, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and len(summary.chunk_indexes) == TRIALS
    data = bytearray(file.read_bytes())
    if zero_crcs:
        for index in summary.chunk_indexes:
            crc_at = index.chunk_start_offset + 9 + 24
            data[crc_at:crc_at + 4] = bytes(4)
    chunk = summary.chunk_indexes[DAMAGED]
    assert chunk.chunk_length > 8 * 1024, chunk.chunk_length
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle - 1024:middle + 1024] = random.Random(2).randbytes(2048)
    file.write_bytes(bytes(data))
    return chunk.chunk_start_offset, chunk.message_start_time, chunk.message_end_time


@pytest.mark.parametrize("zero_crcs", [False, True], ids=["chunk-crc", "no-crc"])
def test_damaged_chunk_is_named_and_recovered(tmp_path: Path, zero_crcs: bool,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "run"
    _write_bag(bag)
    offset, start, end = _damage(bag / "run_0.mcap", zero_crcs)
    where = f"run_0.mcap chunk {DAMAGED + 1} of {TRIALS} at byte {offset}"
    held = (f"{WRENCH_PER_TRIAL + 1} messages on /pegimp/trial_result, /pegimp/wrench, "
            f"{format_time(start)} to {format_time(end)}")
    hint = f"run `pegimp bag recover {bag}`"

    assert pegimp(["bag", "info", str(bag)]) == 2
    out, err = capsys.readouterr()
    assert "Damaged:           1 chunk" in out and where in out and held in out
    assert err.count("\n") == 1 and where in err and hint in err, err
    if not zero_crcs:
        assert "CRC mismatch" in out

    assert pegimp(["analyze", str(bag), "--out", str(tmp_path / "report"),
                   "--no-figures", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("pegimp analyze: error: ") and where in err and hint in err, err

    assert pegimp(["bag", "recover", str(bag)]) == 0
    out = capsys.readouterr().out
    kept = (TRIALS - 1) * (WRENCH_PER_TRIAL + 1)
    assert (f"run_0.mcap: rebuilt with {kept} messages; 1 damaged chunk left out: "
            f"{WRENCH_PER_TRIAL + 1} messages lost, logged {format_time(start)} to "
            f"{format_time(end)} (original kept as run_0.mcap.orig)") in out, out
    assert f"left out: {where}" in out

    # rosbags (an independent reader) opens the rebuilt bag: every other chunk is intact
    with AnyReader([bag]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        wrench = [reader.deserialize(raw, "geometry_msgs/msg/WrenchStamped") for _, _, raw
                  in reader.messages(connections=[by_topic["/pegimp/wrench"]])]
        results = [reader.deserialize(raw, "pegimp_msgs/msg/TrialResult") for _, _, raw
                   in reader.messages(connections=[by_topic["/pegimp/trial_result"]])]
    trials = [t for t in range(TRIALS) if t != DAMAGED]
    assert [r.trial_id for r in results] == trials
    assert [(w.header.stamp.sec, w.header.stamp.nanosec) for w in wrench] == [
        (t, s) for t in trials for s in range(WRENCH_PER_TRIAL)]
    rng = random.Random(1)
    expected = [(rng.uniform(-50, 50), rng.uniform(-5, 5)) for _ in range(TRIALS)
                for _ in range(WRENCH_PER_TRIAL)]
    kept_values = [v for i, v in enumerate(expected) if i // WRENCH_PER_TRIAL != DAMAGED]
    assert [(w.wrench.force.x, w.wrench.torque.z) for w in wrench] == kept_values

    assert pegimp(["bag", "info", str(bag)]) == 0  # sound now
    assert "Damaged" not in capsys.readouterr().out


def test_damaged_chunk_of_a_torn_file_is_left_out(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """A killed recording with a damaged chunk: the linear rebuild skips that chunk only."""
    bag = tmp_path / "run"
    _write_bag(bag)
    offset, start, end = _damage(bag / "run_0.mcap", zero_crcs=False)
    file = bag / "run_0.mcap"
    with open(file, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    file.write_bytes(file.read_bytes()[:summary.chunk_indexes[-1].chunk_start_offset + 100])
    (bag / "metadata.yaml").unlink()

    assert pegimp(["bag", "recover", str(bag)]) == 0
    out = capsys.readouterr().out
    assert (f"{WRENCH_PER_TRIAL + 1} messages lost, logged {format_time(start)} to "
            f"{format_time(end)}") in out, out
    assert f"left out: run_0.mcap chunk {DAMAGED + 1} at byte {offset}" in out, out
    with AnyReader([bag]) as reader:
        connection = next(c for c in reader.connections if c.topic == "/pegimp/trial_result")
        ids = [reader.deserialize(raw, connection.msgtype).trial_id
               for _, _, raw in reader.messages(connections=[connection])]
    assert ids == [t for t in range(TRIALS - 1) if t != DAMAGED]  # the last chunk was torn
