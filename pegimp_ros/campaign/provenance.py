"""What ran, recorded with the data: one entry per ``pegimp campaign`` run in ``campaign.yaml``
(its ``runs`` list) and the same, flattened, in each of the run's bags (metadata.yaml
``custom_data``). ROS-free.

An entry holds pegimp's version (and, in a git checkout, the commit and whether the tree was
dirty), the design, seed, backend and its options (never a secret), the sha256 of each model
the run loads, the host names of this PC and of each cell's bridge, what the robot application
said in ``WELCOME`` (sunrise), the FRI version and send period seen (``--fri``), when the run
started and ended and why it ended. A run whose command was killed has no end; the next run
records it as :data:`~pegimp_ros.records.runs.ENDED_WITHOUT_RECORD`. Every write replaces
``campaign.yaml`` atomically (:func:`~pegimp_ros.core.files.write_atomically`).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import shutil
import socket
import subprocess
import sys
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import Any, Final

import yaml

from pegimp_ros.bag.errors import BagError
from pegimp_ros.bag.metadata import METADATA_FILE, update_custom_data
from pegimp_ros.campaign.supervisor import ExitCode
from pegimp_ros.core.files import write_atomically
from pegimp_ros.records.campaign_dir import CAMPAIGN_FILE
from pegimp_ros.records.runs import (
    ENDED_WITHOUT_RECORD,
    RUNS_KEY,
    read_campaign_document,
    runs_of,
)

#: The longest a ``git`` call may take before the checkout counts as unknown.
GIT_TIMEOUT_S: Final = 5.0
NOT_A_CHECKOUT: Final = "not a git checkout"
#: The prefix of every key this module puts in a bag's custom_data.
CUSTOM_DATA_PREFIX: Final = "pegimp"
#: The repository root when pegimp runs from a checkout (the package's parent directory).
_SOURCE_ROOT: Final = Path(__file__).resolve().parent.parent.parent


def now_text() -> str:
    """The time now, local with its UTC offset, to the second (ISO 8601)."""
    return datetime.now().astimezone().isoformat(timespec="seconds")


def software(root: Path = _SOURCE_ROOT, timeout_s: float = GIT_TIMEOUT_S) -> dict[str, Any]:
    """pegimp's version (``pegimp``) and, when ``root`` is a git checkout of it, the commit
    and whether tracked files differ from it (``dirty``); else ``git: not a git checkout``."""
    try:
        version = importlib.metadata.version("pegimp_ros")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown (not installed)"
    return {"pegimp": version, **git_state(root, timeout_s)}


def git_state(root: Path, timeout_s: float = GIT_TIMEOUT_S) -> dict[str, Any]:
    """``{commit, dirty}`` of the checkout whose top is ``root``, or ``{git: why not}``."""
    git = shutil.which("git")
    if git is None:
        return {"git": f"{NOT_A_CHECKOUT} (no git command)"}

    def ask(*arguments: str) -> str | None:
        done = subprocess.run([git, "-C", str(root), *arguments], capture_output=True,
                              text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
        return done.stdout.strip() if done.returncode == 0 else None

    try:
        top = ask("rev-parse", "--show-toplevel")
        if top is None or Path(top).resolve() != root.resolve():
            return {"git": NOT_A_CHECKOUT}
        commit = ask("rev-parse", "HEAD")
        status = ask("status", "--porcelain", "--untracked-files=no")
    except subprocess.TimeoutExpired:
        return {"git": f"unknown (git did not answer within {timeout_s:g} s)"}
    except OSError as error:
        return {"git": f"unknown (git failed: {error.strerror or error})"}
    if commit is None or status is None:
        return {"git": NOT_A_CHECKOUT}
    return {"commit": commit, "dirty": bool(status)}


def tree_sha256(path: Path) -> str:
    """sha256 of a file, or of a directory: over each file's relative path and sha256, in
    name order (a model directory with its card)."""
    path = Path(path)
    if path.is_file():
        return _file_sha256(path)
    digest = hashlib.sha256()
    for entry in sorted(p for p in path.rglob("*") if p.is_file()):
        digest.update(f"{entry.relative_to(path).as_posix()}\0{_file_sha256(entry)}\n".encode())
    return digest.hexdigest()


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def model_entry(path: Path) -> dict[str, str]:
    """A model the run loads: its path and :func:`tree_sha256`."""
    try:
        return {"path": str(path), "sha256": tree_sha256(path)}
    except OSError as error:
        return {"path": str(path), "sha256": f"unknown ({error.strerror or error})"}


def public_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """Backend options fit to be recorded: every option naming a secret is left out."""
    return {name: value for name, value in options.items() if "secret" not in name.lower()}


def this_host() -> str:
    return socket.gethostname()


def describe_end(exit_code: int) -> str:
    """Why a run ended, from the command's exit code."""
    if exit_code == ExitCode.OK:
        return "completed"
    if exit_code == ExitCode.INTERRUPTED:
        return "interrupted (Ctrl-C or SIGTERM)"
    if exit_code == ExitCode.TRIALS_LEFT:
        return f"stopped with trials left (exit code {exit_code})"
    return f"stopped on an error (exit code {exit_code})"


def flatten(value: Any, prefix: str = CUSTOM_DATA_PREFIX) -> dict[str, str]:
    """``value`` as string to string pairs (rosbag2 custom_data): nested keys joined by
    ``.``, lists by ``,``, booleans ``true``/``false``, None empty."""
    if isinstance(value, Mapping):
        flat: dict[str, str] = {}
        for key, item in value.items():
            flat.update(flatten(item, f"{prefix}.{key}"))
        return flat
    if isinstance(value, (list, tuple)):
        return {prefix: ",".join(str(item) for item in value)}
    if isinstance(value, bool):
        return {prefix: "true" if value else "false"}
    return {prefix: "" if value is None else str(value)}


class RunLog:
    """This run's entry of ``directory/campaign.yaml`` ``runs``, written as it is learned.

    The entry is written once campaign.yaml exists (a new campaign's scheduler creates it):
    :meth:`begin` tries, and so does every :meth:`note` until it succeeds. Writes that fail are
    warned about on stderr, never raised: the record must not stop the campaign.
    """

    def __init__(self, directory: Path, campaign_id: str, entry: Mapping[str, Any]) -> None:
        self.directory = Path(directory)
        self.campaign_id = campaign_id
        previous = runs_of(read_campaign_document(self.directory))
        self.entry: dict[str, Any] = {"run": len(previous) + 1, **entry}
        #: This run's bags (the campaign run sets them), whose custom_data :meth:`finish` sets.
        self.bag_dirs: list[Path] = []
        self._index: int | None = None

    @property
    def written(self) -> bool:
        """True once the entry is in campaign.yaml."""
        return self._index is not None

    def begin(self) -> bool:
        """Append the entry to campaign.yaml if it exists (and record an earlier run without
        an end as :data:`ENDED_WITHOUT_RECORD`); True once written."""
        if self._index is not None:
            return True
        if not (self.directory / CAMPAIGN_FILE).is_file():
            return False
        document = read_campaign_document(self.directory)
        if "config" not in document:
            return False
        runs = runs_of(document)
        for run in runs:
            if "end" not in run:
                run["end"] = ENDED_WITHOUT_RECORD
        self.entry["run"] = len(runs) + 1
        runs.append(self.entry)
        document[RUNS_KEY] = runs
        if self._write(document):
            self._index = len(runs) - 1
        return self.written

    def note(self, section: str, key: str, values: Mapping[str, Any]) -> None:
        """Update ``entry[section][key]`` (e.g. ``cells``, a cell) with ``values``; written
        when it changed or the entry is not written yet."""
        current = self.entry.setdefault(section, {})
        updated = {**current.get(key, {}), **values}
        if current.get(key) == updated and self.written:
            return
        current[key] = updated
        self._save()

    def finish(self, exit_code: int, end: str | None = None) -> None:
        """Record the end (time, why: ``end`` or :func:`describe_end`, exit code) in
        campaign.yaml and every bag of the run."""
        self.entry.update(ended_at=now_text(), end=end or describe_end(exit_code),
                          exit_code=int(exit_code))
        self._save()
        data = self.custom_data()
        for bag in self.bag_dirs:
            if not (bag / METADATA_FILE).is_file():
                continue  # an unfinished bag (its recorder was killed): recover it first
            try:
                update_custom_data(bag, data)
            except (OSError, BagError) as error:
                _warn(f"warning: could not record what ran in {bag / METADATA_FILE}: {error}")

    def custom_data(self) -> dict[str, str]:
        """The campaign's id and the entry as a bag's custom_data (``pegimp.run``,
        ``pegimp.software.commit``, ``pegimp.cells./cell1.robot_application`` ...)."""
        return {f"{CUSTOM_DATA_PREFIX}.campaign_id": self.campaign_id, **flatten(self.entry)}

    def _save(self) -> None:
        if self._index is None:
            self.begin()
            return
        document = read_campaign_document(self.directory)
        runs = runs_of(document)
        if "config" not in document or self._index >= len(runs):
            return
        runs[self._index] = self.entry
        document[RUNS_KEY] = runs
        self._write(document)

    def _write(self, document: Mapping[str, Any]) -> bool:
        path = self.directory / CAMPAIGN_FILE
        try:
            write_atomically(path, yaml.safe_dump(dict(document), sort_keys=False))
        except OSError as error:
            _warn(f"warning: could not record this run in {path}: {error.strerror or error}")
            return False
        return True


def _warn(text: str) -> None:
    print(text, file=sys.stderr)
