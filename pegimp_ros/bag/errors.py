"""Exceptions of the bag package."""

from __future__ import annotations

from pegimp_ros.core.errors import PegimpError


class BagError(PegimpError, RuntimeError):
    """Base class of every bag error: the message is meant for the user as it is."""


class BagExistsError(BagError, FileExistsError):
    """The bag directory to create exists already; bags are never overwritten."""


class NotABagError(BagError, ValueError):
    """A path that is not a readable bag (no MCAP file, not MCAP, bad metadata)."""


class DefinitionNotFoundError(BagError, LookupError):
    """No installed interface definition (.msg or .idl) for a message type."""
