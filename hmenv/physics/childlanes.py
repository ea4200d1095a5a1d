"""Kernel groups compiled in child processes beside this one, and waiting for what they make.

:func:`hmenv.physics.warmup.compile_groups` runs one lane of kernel groups here and each other
lane in a :class:`ChildLane`. A kernel that one lane links in and another compiles
(``KernelGroup.entries``) is waited for (:func:`waiting_for`) and then loaded from numba's
on-disk cache, not compiled a second time: on two cores the static solver's continuation
compiles here while a child compiles the element assembly that it calls.
"""

from __future__ import annotations

import contextlib
import importlib
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

from .compilecache import KernelGroup

#: A child's line on stdout when a group is done: this prefix, the group's name and its
#: compile time in s.
DONE = "hmenv-compiled "


def max_wait(group: KernelGroup) -> float:
    """The longest wait for a kernel of ``group`` compiling in another lane, s (then this
    lane compiles it itself)."""
    return 60.0 + 4.0 * group.cold_seconds


class ChildLane:
    """A child process that compiles ``lane`` in order (``code``: the Python it runs, given
    the groups' names), with an event per group, set when the child reports it done or
    ends, and each group's compile time as the child reported it (``seconds``, s)."""

    def __init__(self, lane: Sequence[KernelGroup], code: str) -> None:
        self.lane = list(lane)
        self.done = {group.name: threading.Event() for group in self.lane}
        self.seconds: dict[str, float] = {}
        names = [group.name for group in self.lane]
        self.process = subprocess.Popen(
            [sys.executable, "-c", code.format(names)], stdout=subprocess.PIPE, text=True
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.startswith(DONE):
                name, seconds = line[len(DONE) :].split()
                self.seconds[name] = float(seconds)
                self.done[name].set()
        for event in self.done.values():  # it ended: nothing more to wait for
            event.set()

    def stop(self) -> None:
        """End the child now (this lane failed or was interrupted: its work is only a cache)."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def wait(self) -> None:
        """Wait for the child to end; RuntimeError if it failed."""
        if self.process.wait():
            failed = [group.name for group in self.lane]
            raise RuntimeError(f"compiling {failed} failed (exit {self.process.returncode})")


def _dispatcher(path: str):
    """The numba dispatcher ``module.function`` of :mod:`hmenv.physics`."""
    module, name = path.rsplit(".", 1)
    return getattr(importlib.import_module(f"{__package__}.{module}"), name)


@contextlib.contextmanager
def waiting_for(children: Sequence[ChildLane]) -> Iterator[None]:
    """Within: a compile of a kernel that a child's group makes (its ``entries``) first waits
    until the child has done that group, so that numba loads it from the cache (numba asks a
    dispatcher's ``compile`` for each callee a caller needs)."""
    patched = []  # (dispatcher, its own ``compile`` attribute or None)

    def waiting(compile_: Callable, event: threading.Event, timeout: float) -> Callable:
        def compile_after(sig):
            event.wait(timeout)
            return compile_(sig)

        return compile_after

    try:
        for child in children:
            for group in child.lane:
                for path in group.entries:
                    dispatcher = _dispatcher(path)
                    patched.append((dispatcher, vars(dispatcher).get("compile")))
                    event = child.done[group.name]
                    dispatcher.compile = waiting(dispatcher.compile, event, max_wait(group))
        yield
    finally:
        for dispatcher, own in reversed(patched):
            if own is None:
                del dispatcher.compile  # numba's method again
            else:
                dispatcher.compile = own
