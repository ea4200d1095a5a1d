"""Ctrl-C while the ``hmenv`` command starts up: one line on stderr and exit code 130.

Most of the command's start-up is imports: ``import hmenv`` (gymnasium and numpy, for the
environment's registration) and then the command's own modules. :func:`start_up` guards both,
in the command only: a program or an interactive session that imports hmenv gets its
KeyboardInterrupt as usual (a SystemExit there would end the session).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C


def running_the_command() -> bool:
    """Whether this process runs the ``hmenv`` command: its console script (``bin/hmenv``), or
    ``python -m`` of a module of hmenv's (``python -m hmenv``, ``python -m hmenv.cli``). While
    ``-m`` imports its module's packages, ``sys.argv[0]`` is ``"-m"``; then ``__main__`` is
    the module."""
    argv = getattr(sys, "argv", None) or [""]
    main = getattr(sys.modules.get("__main__"), "__spec__", None)
    return (
        argv[0] == "-m"
        or Path(argv[0]).stem == "hmenv"
        or (main is not None and main.name.partition(".")[0] == "hmenv")
    )


@contextlib.contextmanager
def start_up() -> Iterator[None]:
    """A KeyboardInterrupt in the block ends the ``hmenv`` command with ``hmenv: interrupted``
    and exit code 130 (SystemExit); elsewhere it propagates."""
    try:
        yield
    except KeyboardInterrupt:
        if not running_the_command():
            raise
        sys.stderr.write("hmenv: interrupted\n")
        raise SystemExit(EXIT_INTERRUPTED) from None
