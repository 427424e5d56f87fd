"""Interruptions, handled once: SIGTERM behaves like Ctrl-C, and work that must finish whole
(saving a result, computing its metrics) is shielded from a second Ctrl-C.

Signal handlers can only be set in the main thread; elsewhere these helpers do nothing (a worker
thread is never interrupted by a signal anyway).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["deferred_interrupts", "exit_code", "handled_interrupt", "pending_interrupt",
           "raise_if_interrupted", "terminate_as_interrupt"]

log = logging.getLogger(__name__)

#: the last signal that interrupted this process (SIGINT or SIGTERM), for the exit code
_last: list[int] = []


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


#: a signal this soon [s] after the one that interrupted is recorded, not raised: the first
#: interrupt's handling (stopping the loop, keeping the log, saving) must not be cut short by a
#: double tap, whose second signal can land between two shielded blocks
SETTLE = 2.0
_raised_at: list[float] = []
#: non-empty inside :func:`terminate_as_interrupt` (a command, not ofsmc as a library)
_commanding: list[bool] = []


def _raise_interrupt(signum, frame) -> None:
    _last.append(signum)
    now = time.monotonic()
    if _raised_at and now - _raised_at[-1] < SETTLE:
        return
    _raised_at.append(now)
    if _swallowed_there(frame):  # raised there it would be printed ("Exception ignored in
        return  # ...") and lost: the next raise_if_interrupted() raises it instead
    raise KeyboardInterrupt(signal.Signals(signum).name)


_COMPILER = (f"{os.sep}llvmlite{os.sep}", f"{os.sep}numba{os.sep}")


def _swallowed_there(frame) -> bool:
    """Whether an exception raised in the interrupted code would be printed and swallowed:
    a ``__del__``, or numba compiling (llvmlite's ctypes callbacks and finalizers, where
    Python reports an exception as "ignored" and goes on)."""
    depth = 0
    while frame is not None and depth < 64:
        code = frame.f_code
        if code.co_name == "__del__" or any(p in code.co_filename for p in _COMPILER):
            return True
        frame, depth = frame.f_back, depth + 1
    return False


def pending_interrupt() -> bool:
    """Whether a signal interrupted this command and was not handled (raised where it would
    be swallowed, and no checkpoint came after)."""
    return bool(_raised_at)


def handled_interrupt() -> None:
    """The command handled its interrupt as its normal end (a live replay stopped by Ctrl-C)."""
    _raised_at.clear()


def _note_sigint(signum, frame) -> None:
    _raise_interrupt(signum, frame)


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Inside, SIGTERM raises ``KeyboardInterrupt`` like Ctrl-C does, so a run stops with status
    ``interrupted`` and keeps its log instead of dying with nothing saved. A second signal
    within :data:`SETTLE` seconds of the one that raised is recorded only."""
    if not _in_main_thread():
        yield
        return
    _last.clear()
    _raised_at.clear()
    _commanding.append(True)
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    old_int = signal.signal(signal.SIGINT, _note_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
        _commanding.pop()
        _raised_at.clear()  # raise_if_interrupted answers for this command only


@contextmanager
def deferred_interrupts(what: str = "saving what was computed") -> Iterator[list[int]]:
    """Inside, SIGINT and SIGTERM are recorded (and a line says so), not raised: the block runs to
    its end. The caller reads the list it gets to learn whether one came; inside a command
    (:func:`terminate_as_interrupt`) the signal is also kept for the next
    :func:`raise_if_interrupted`, so that it stops the work that follows."""
    received: list[int] = []
    if not _in_main_thread():
        yield received
        return

    def hold(signum, frame) -> None:
        received.append(signum)
        _last.append(signum)
        if _commanding and not _raised_at:  # deferred, not dropped: the command's next
            _raised_at.append(time.monotonic())  # checkpoint raises it, its exit code says so
        if len(received) == 1:
            log.warning("%s received: %s first, then stopping", signal.Signals(signum).name, what)

    old_int = signal.signal(signal.SIGINT, hold)
    old_term = signal.signal(signal.SIGTERM, hold)
    try:
        yield received
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)


def raise_if_interrupted(what: str = "starting") -> None:
    """Raise ``KeyboardInterrupt`` if a signal has interrupted this command already: a library
    that catches ``BaseException`` (trimesh's optional imports do) may have swallowed it, and
    new work must not begin after a Ctrl-C. Outside :func:`terminate_as_interrupt` (ofsmc as
    a library) nothing is recorded and this does nothing."""
    if _raised_at:
        raise KeyboardInterrupt(f"interrupted before {what}")


def exit_code() -> int:
    """The conventional exit code of an interrupted command: 128 + the signal (130 for SIGINT,
    143 for SIGTERM)."""
    signum = _last[-1] if _last else signal.SIGINT
    return 128 + int(signum)
