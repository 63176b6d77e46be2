"""The error of the records layer."""

from __future__ import annotations

from pegimp_ros.core.errors import PegimpError


class RecordsError(PegimpError, ValueError):
    """Trial records that cannot be read: wrong kind of path, missing columns, bad values,
    a bag that cannot be opened, or no trial with an outcome. The message names the path."""
