"""Ending a run from outside: Ctrl-C, ``kill``, a batch scheduler, a closed terminal.

SIGTERM and SIGHUP are handled like SIGINT: each raises ``Interrupted`` (a
KeyboardInterrupt) in the main thread, so the master stops at the current tick,
keeps what was recorded, marks the run incomplete and the command exits 1.
While a run shuts down (``shielded``), further signals are noted, not raised: a
second Ctrl-C cannot cut the recording short or leave extracted FMUs behind.
A signal raised inside a Python unit's step comes back as that unit's failure (pythonfmu turns the
exception into an error status): ``signalled()`` says a signal was raised, so that the failure is told
as the interrupt it was, with no unit blamed, in one process (master.run) as in a split side.
A hand-over that must not be cut in half (``deferred``: rows from the native loop
to the recorder, a block to the writer) raises the signal when it is complete.
"""
from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

HANDLED = {"SIGINT": "interrupted by the user (SIGINT)", "SIGTERM": "terminated (SIGTERM)",
           "SIGHUP": "the terminal closed (SIGHUP)"}


class Interrupted(KeyboardInterrupt):
    """A handled signal arrived; ``str()`` says which."""


_state = {"shielded": 0, "deferred": 0, "pending": None, "handled": 0, "signalled": None}


def _raise(signum, _frame):
    reason = HANDLED.get(signal.Signals(signum).name, f"signal {signum}")
    if _state["shielded"]:
        return                       # shutting down already: let the cleanup finish
    if _state["handled"]:
        _state["signalled"] = _state["signalled"] or reason
    if _state["deferred"]:
        _state["pending"] = _state["pending"] or reason    # raised when the hand-over is complete
        return
    raise Interrupted(reason)


@contextmanager
def handled():
    """Inside, SIGINT, SIGTERM and SIGHUP raise ``Interrupted``; the previous handlers come back after.

    Only in the main thread (signals are delivered there); elsewhere it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    names = [name for name in HANDLED if hasattr(signal, name)]
    previous = {name: signal.signal(getattr(signal, name), _raise) for name in names}
    if not _state["handled"]:
        _state["signalled"] = None
    _state["handled"] += 1
    try:
        yield
    finally:
        _state["handled"] -= 1
        if not _state["handled"]:       # outside, nothing is ours: a later run in this process starts clean
            _state["signalled"] = None
        for name, handler in previous.items():
            signal.signal(getattr(signal, name), handler)


def signalled() -> str | None:
    """The reason of the first signal raised (not shielded) in the outermost ``handled()`` (None outside it)."""
    return _state["signalled"]


@contextmanager
def shielded():
    """Signals arriving inside are remembered, not raised (cleanup runs to its end)."""
    _state["shielded"] += 1
    try:
        yield
    finally:
        _state["shielded"] -= 1


@contextmanager
def deferred():
    """A signal arriving inside is raised as ``Interrupted`` once the block has completed."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1
    if not _state["deferred"] and _state["pending"]:     # reached only when the block raised nothing
        pending, _state["pending"] = _state["pending"], None
        if not _state["shielded"]:
            raise Interrupted(pending)


def reason(error: BaseException) -> str:
    return str(error) if isinstance(error, Interrupted) and str(error) else HANDLED["SIGINT"]


def exit_quietly(prog: str) -> None:
    """Until ``handled()`` takes over: a handled signal ends the process at once, exit 1, with one line
    ``PROG: <reason>: stopped`` (not a traceback). For a command's start (its imports, its options), when
    it has written nothing yet; ``handled()`` brings these handlers back when it ends."""
    def stop(signum, _frame):
        reason = HANDLED.get(signal.Signals(signum).name, f"signal {signum}")
        os.write(2, f"{prog}: {reason}: stopped\n".encode("utf-8", "backslashreplace"))
        os._exit(1)
    for name in HANDLED:
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), stop)
