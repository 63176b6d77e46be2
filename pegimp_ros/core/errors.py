"""The package's root error: every error pegimp raises on purpose derives from :class:`PegimpError`.

Subclasses add the standard-library mixin that fits (``ValueError`` for bad input,
``OSError``/``ConnectionError`` for I/O, ``TimeoutError``), so callers can catch either.
Raise with the cause kept (``raise X(...) from exc``); ``from None`` only where the cause
adds nothing a user can act on and the message already says it all.
"""

from __future__ import annotations


class PegimpError(Exception):
    """Root of every error pegimp raises on purpose."""
