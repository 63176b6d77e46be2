"""Small helpers for the text the package prints."""

from __future__ import annotations


def plural(count: int, word: str) -> str:
    """``1 success``, ``2 successes``, ``0 trials``: a count with its noun."""
    if count == 1:
        return f"1 {word}"
    return f"{count} {word}{'es' if word.endswith(('s', 'sh', 'x')) else 's'}"
