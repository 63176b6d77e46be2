"""Progress bars that suit both a terminal and a log file.

On a terminal :func:`progress_bar` is a plain ``tqdm`` bar, redrawn in place. When the stream
is not a terminal (a pipe, a log file, CI), redrawing with ``\\r`` would pile every redraw into
one very long line; there the bar writes one whole line at most every ``interval`` seconds and
a last line when it closes.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Final, TextIO

from tqdm import tqdm

#: Seconds between two progress lines when the stream is not a terminal.
LINE_INTERVAL_S: Final = 5.0


class LineProgress(tqdm):
    """A ``tqdm`` bar that prints whole lines (no ``\\r``), at most one per ``interval`` s."""

    def __init__(self, *args: Any, interval: float = LINE_INTERVAL_S, **kwargs: Any) -> None:
        self._interval = interval
        self._last_line_t: float | None = None
        self._last_text = ""
        kwargs["dynamic_ncols"] = False
        kwargs.setdefault("mininterval", min(interval, 1.0))
        super().__init__(*args, **kwargs)

    def _write_line(self) -> None:
        text = self.__str__().strip()
        if text and text != self._last_text:
            self.fp.write(text + "\n")
            self.fp.flush()
            self._last_text = text
        self._last_line_t = time.monotonic()

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        if msg is not None:  # tqdm clearing its line: there is nothing to clear
            return False
        now = time.monotonic()
        if self._last_line_t is None or now - self._last_line_t >= self._interval:
            self._write_line()
        return True

    def close(self) -> None:
        if not self.disable and hasattr(self, "last_print_t"):
            with self._lock:
                self._write_line()  # the final state, once
            self.leave = False  # tqdm's own last redraw and newline are not wanted
        super().close()


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an interactive terminal."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def progress_bar(*args: Any, file: TextIO | None = None, interval: float = LINE_INTERVAL_S,
                 **kwargs: Any) -> tqdm:
    """A ``tqdm`` bar on ``file`` (stderr by default): redrawn on a terminal, otherwise one
    line every ``interval`` seconds. Takes ``tqdm``'s arguments."""
    stream = sys.stderr if file is None else file
    if is_terminal(stream):
        return tqdm(*args, file=stream, **kwargs)
    return LineProgress(*args, file=stream, interval=interval, **kwargs)
