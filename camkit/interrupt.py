"""Stop requests (Ctrl-C, SIGTERM) as state, so that a run can honour them at the one
moment that matters: before its outputs are published.

The command line installs :func:`handler` for SIGINT and SIGTERM. While a run is
*armed*, a request raises ``KeyboardInterrupt`` at once (the usual path: the temporary
outputs are removed, exit 130) and is also remembered, because Python drops an exception
raised inside a finalizer (``__del__``) that the signal happened to interrupt.
:func:`raise_if_requested` before publishing catches such a lost request. Publishing
itself runs with the signals blocked (:func:`shielded`), and once published the run is
complete: later requests are noted and ignored, so a run either leaves the previous
outputs intact or publishes all of its own.
"""
from __future__ import annotations

import contextlib
import os
import signal

__all__ = ["handler", "arm", "disarm", "raise_if_requested", "shielded", "worker_pool_options",
           "STOP_SIGNALS"]

#: The signals that ask a run to stop.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_state = {"armed": False, "requested": False}
#: ``prctl`` option: the signal a process gets when the one that started it dies (Linux).
PR_SET_PDEATHSIG = 1


def worker_pool_options() -> dict:
    """Keyword arguments of every ``ProcessPoolExecutor`` of a run: its workers die with
    the run (:func:`_die_with`)."""
    return {"initializer": _die_with, "initargs": (os.getpid(),)}


def _die_with(run_pid: int) -> None:
    """Worker initializer: SIGKILL when the run dies. A run killed outright must not leave
    a worker behind, busy and holding the run's output pipes. Linux only (``prctl``);
    elsewhere a worker ends when its queue closes."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() != run_pid:  # the run died before the request took effect
        os._exit(1)


def handler(signum, frame):
    """Signal handler: remember the request; raise ``KeyboardInterrupt`` while armed."""
    _state["requested"] = True
    if _state["armed"]:
        raise KeyboardInterrupt


def arm() -> None:
    """A run starts: stop requests interrupt it."""
    _state.update(armed=True, requested=False)


def disarm() -> None:
    """The run is complete (or over): stop requests are noted, not raised."""
    _state["armed"] = False


def raise_if_requested() -> None:
    """Raise ``KeyboardInterrupt`` if a stop was requested while armed and got lost."""
    if _state["armed"] and _state["requested"]:
        raise KeyboardInterrupt


@contextlib.contextmanager
def shielded():
    """Block the stop signals inside the block (they are delivered after it), on
    platforms that can; elsewhere a plain block."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    except (AttributeError, ValueError, OSError):  # no sigmask here, or not allowed
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
