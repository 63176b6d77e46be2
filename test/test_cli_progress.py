"""Progress bars: redrawn in place on a terminal, whole lines in a log."""

from __future__ import annotations

import io
import os
import select

from tqdm import tqdm

from pegimp_ros.core.progress import LineProgress, progress_bar


def _run(stream: io.StringIO, interval: float, steps: int = 500) -> str:
    bar = progress_bar(total=steps, desc="campaign", unit="trial", file=stream,
                       interval=interval, dynamic_ncols=True)
    assert isinstance(bar, LineProgress)
    for _ in range(steps):
        bar.update(1)
        bar.refresh()  # as the campaign does five times a second
    bar.close()
    bar.close()  # closing twice writes nothing more
    return stream.getvalue()


def test_log_gets_whole_lines_not_redraws() -> None:
    text = _run(io.StringIO(), interval=3600.0)
    lines = text.splitlines()
    assert "\r" not in text and text.endswith("\n")
    # One line when it starts, one with the final state; nothing between within the interval.
    assert len(lines) == 2, lines
    assert lines[0].startswith("campaign:") and "0/500" in lines[0]
    assert "500/500" in lines[1]


def test_log_lines_follow_the_interval() -> None:
    text = _run(io.StringIO(), interval=0.0, steps=50)
    lines = text.splitlines()
    assert "\r" not in text
    assert len(lines) >= 50 and all(line.startswith("campaign:") for line in lines)
    assert [line for line in lines if "50/50" in line]


def test_terminal_gets_a_redrawn_bar() -> None:
    primary, secondary = os.openpty()
    try:
        with open(secondary, "w", closefd=False) as terminal:
            bar = progress_bar(total=3, desc="campaign", file=terminal)
            assert type(bar) is tqdm
            for _ in range(3):
                bar.update(1)
            bar.close()
            terminal.flush()
        written = b""
        while select.select([primary], [], [], 0.5)[0]:
            chunk = os.read(primary, 65536)
            if not chunk:
                break
            written += chunk
        assert b"\r" in written and b"3/3" in written
    finally:
        os.close(primary)
        os.close(secondary)


def test_disabled_bar_writes_nothing() -> None:
    stream = io.StringIO()
    for _ in progress_bar(range(100), file=stream, disable=True):
        pass
    assert stream.getvalue() == ""
