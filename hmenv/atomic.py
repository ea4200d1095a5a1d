"""Atomic file writes: the previous file survives any failure.

Every output file hmenv writes goes through :func:`replacing`: the content is written to a
temporary file in the same folder (``.NAME.tmp-PID-XXXXXXXX.SUFFIX``: the writer's process id,
and the suffix kept for writers that infer a format from it), flushed to disk (fsync), then
renamed over ``path`` with ``os.replace``. A failure on the way (a full disk, an exception,
Ctrl-C) removes the temporary file and leaves whatever was at ``path`` untouched; a kill -9 can
leave only the hidden temporary file, never a partial ``path``, and the next write of ``path``
removes the temporary files of its writers that are no longer running.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from .folderlock import left_by_the_dead


def temporary_path(path: str | os.PathLike[str]) -> Path:
    """A fresh, not yet existing temporary path beside ``path``, with its suffix."""
    path = Path(path)
    return path.with_name(f"{_prefix(path)}{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def _prefix(path: Path) -> str:
    """The start of the names of ``path``'s temporary files, before the writer's pid."""
    return f".{path.name}.tmp-"


def commit(tmp: Path, path: str | os.PathLike[str]) -> Path:
    """Fsync the finished file ``tmp`` and rename it over ``path`` (then fsync the folder, so
    the rename itself survives a power cut), and remove the temporary files of ``path`` that
    killed writers left; returns ``path`` as a Path."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    with contextlib.suppress(OSError):  # not every file system can fsync a folder
        fd = os.open(Path(path).parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    path = Path(path)
    for stale in left_by_the_dead(path.parent, _prefix(path)):
        stale.unlink(missing_ok=True)
    return path


@contextlib.contextmanager
def replacing(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path for a writer that needs one (``savefig``, a CSV writer, a
    recording's file sink); when the block ends without an exception, the file written there
    replaces ``path`` (:func:`commit`). On an exception it is removed and ``path`` is left as
    it was; an OSError that names no file, or the temporary one, is made to name ``path``
    (a full disk: ``[Errno 28] No space left on device: 'out/design.json'``). The folder
    must exist.

    Nested, the blocks replace their files together: ``with replacing(a) as ta,
    replacing(b) as tb:`` writes both, then replaces b and a, or neither if a writer fails."""
    tmp = temporary_path(path)
    try:
        yield tmp
        commit(tmp, path)
    except OSError as exc:
        if exc.filename is None or str(exc.filename) == str(tmp):
            exc.filename = str(path)
        raise
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace ``path`` by ``data`` atomically; returns ``path`` as a Path."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Replace ``path`` by ``text`` (encoded with ``encoding``) atomically; returns the Path."""
    return write_bytes(path, text.encode(encoding))


def savefig(fig: object, path: str | os.PathLike[str], **kwargs: object) -> Path:
    """``fig.savefig`` (a matplotlib Figure; ``kwargs`` passed on) into ``path`` atomically;
    returns ``path`` as a Path."""
    with replacing(path) as tmp:
        fig.savefig(tmp, **kwargs)  # type: ignore[attr-defined]
    return Path(path)
