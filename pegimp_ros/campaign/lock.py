"""One writer per campaign directory: an OS lock (``flock``) on ``<campaign>/.lock``.

The lock belongs to an open file, so it lasts exactly as long as the holding process (and the
children it hands the descriptor to): a crash or SIGKILL releases it, nothing stale is left
behind. The file names the holder (PID, host) so that a refused writer can say who holds it.
"""

from __future__ import annotations

import fcntl
import os
import socket
import time
from pathlib import Path
from typing import Final

from pegimp_ros.core.errors import PegimpError

LOCK_FILE: Final = ".lock"
#: Environment variable through which a parent hands its locked descriptor to a child.
LOCK_FD_ENV: Final = "PEGIMP_CAMPAIGN_LOCK_FD"


class CampaignLockedError(PegimpError, RuntimeError):
    """Another process writes to this campaign directory."""


class CampaignLock:
    """An exclusive lock on one campaign directory. Release with :meth:`release` or ``with``."""

    _fd: int | None = None

    def __init__(self, directory: Path, fd: int, inherited: bool) -> None:
        self.directory = directory
        self._fd = fd
        self.inherited = inherited

    @classmethod
    def acquire(cls, directory: str | os.PathLike[str], wait_s: float = 0.0,
                use_inherited: bool = True) -> CampaignLock:
        """Lock ``directory``, waiting up to ``wait_s`` for a holder to go away.

        A descriptor handed down in ``$PEGIMP_CAMPAIGN_LOCK_FD`` that refers to this directory's
        lock file is used as is (the parent already holds the lock for its children).

        :raises CampaignLockedError: another process holds the lock, naming its PID and host.
        """
        path = Path(directory) / LOCK_FILE
        if use_inherited:
            inherited = _inherited_fd(path)
            if inherited is not None:
                fcntl.flock(inherited, fcntl.LOCK_EX | fcntl.LOCK_NB)  # same lock: succeeds
                return cls(Path(directory), inherited, inherited=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as error:
                if time.monotonic() >= deadline:
                    holder = _holder(path)
                    os.close(fd)
                    raise CampaignLockedError(
                        f"{directory} is in use by another pegimp campaign ({holder}); stop it "
                        "first, or choose another --out") from error
                time.sleep(0.1)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} host {socket.gethostname()}\n".encode(), 0)
        return cls(Path(directory), fd, inherited=False)

    @property
    def fd(self) -> int:
        if self._fd is None:
            raise ValueError("campaign lock released")
        return self._fd

    def release(self) -> None:
        """Release the lock (an inherited descriptor is closed, the parent keeps its lock)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        if not self.inherited:
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def __enter__(self) -> CampaignLock:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _inherited_fd(path: Path) -> int | None:
    text = os.environ.get(LOCK_FD_ENV, "")
    if not text.isdigit():
        return None
    fd = int(text)
    try:
        mine, wanted = os.fstat(fd), os.stat(path)
    except OSError:
        return None
    if (mine.st_dev, mine.st_ino) != (wanted.st_dev, wanted.st_ino):
        return None
    return fd


def _holder(path: Path) -> str:
    try:
        text = path.read_text().strip()
    except OSError:
        text = ""
    return f"held by {text}" if text else "holder unknown"


def holder_pid(directory: str | os.PathLike[str]) -> int | None:
    """PID written by the last holder of the directory's lock (None if unknown)."""
    try:
        words = (Path(directory) / LOCK_FILE).read_text().split()
        return int(words[1]) if words[:1] == ["pid"] else None
    except (OSError, ValueError, IndexError):
        return None
