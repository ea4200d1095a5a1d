"""The lock that keeps one hmenv command writing into an output folder at a time.

:class:`FolderLock` (``<folder>/writer.lock``, holding the owner's pid) is held by
``hmenv design``, ``hmenv export``, ``hmenv benchmark`` and ``hmenv report`` while they write
into their ``--out``; a second of them on the same folder is refused
(:class:`FolderLockedError`) while the first one lives. A lock left by a dead process is taken
over with a warning. :func:`left_by_the_dead` finds what a killed writer left (the temporary
files of :mod:`hmenv.atomic`, an export's temporary folder), for the next writer to remove.
"""

from __future__ import annotations

import glob
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

LOCK_NAME = "writer.lock"


class FolderLockedError(RuntimeError):
    """Another live process holds the folder's lock."""


def alive(pid: int) -> bool:
    """Whether the process ``pid`` exists (someone else's counts)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # OverflowError: no process has such a pid
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def left_by_the_dead(folder: str | os.PathLike[str], prefix: str) -> list[Path]:
    """The entries of ``folder`` named ``PREFIX<pid>-...`` whose process ``pid`` is no longer
    running: what a writer killed midway left behind."""
    found = []
    for path in Path(folder).glob(f"{glob.escape(prefix)}*"):
        pid = path.name.removeprefix(prefix).partition("-")[0]
        if pid.isdigit() and not alive(int(pid)):
            found.append(path)
    return found


class FolderLock:
    """``<folder>/writer.lock``, created exclusively with this process's pid; a context manager.

    Entering creates ``folder`` if needed and raises :class:`FolderLockedError` (naming the
    folder and the owner's pid) while another live process holds it; a lock whose pid is
    dead, or that names no pid, is stale and is taken over with a warning. Exiting removes it.
    """

    def __init__(self, folder: str | os.PathLike[str]):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME

    def __enter__(self) -> FolderLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        while True:
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._clear_stale()
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            return self

    def _clear_stale(self) -> None:
        try:
            text = self.path.read_text().strip()
        except FileNotFoundError:
            return  # released meanwhile
        pid = int(text) if text.isdigit() else None
        if pid is not None and pid != os.getpid() and alive(pid):
            raise FolderLockedError(
                f"{self.folder}: another hmenv command (pid {pid}) is writing into this folder "
                f"(lock {self.path}); wait for it, or use another --out"
            )
        log.warning("%s: taking over a stale lock (pid %s is not running)", self.path, text)
        self.path.unlink(missing_ok=True)

    def __exit__(self, *exc: object) -> None:
        self.path.unlink(missing_ok=True)
