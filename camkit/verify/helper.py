"""A second process beside a one-pass run: the pass's certificate, halves of its exact
checks while it has nothing else to do, and work offered to it.

A run of one pass plans it in its own process; the machine's other core would idle. A
:class:`Helper` wraps a one-worker process pool started before any scene is built (so it
does not inherit the scenes' memory) and does three things for the pass:

- its certificate (:meth:`~camkit.verify.verifier.Verifier.certify_in`), beside the
  checks between the motion's samples and of the machine's path that follow it;
- while idle, the second half of each large batch of exact pose checks and of surface
  points' intrusion tests (:meth:`split`): both are numpy only and need no FCL object, so
  the worker gets the :class:`~camkit.verify.interference.InterferenceChecker` and the
  :class:`~camkit.verify.scene.SurfaceSamples` once and the pose matrices of each batch;
- work offered to whichever process is free first (:meth:`offer`): a GOTO path's
  fitness, offered as soon as the motion's samples pass, is taken by the worker once the
  certificate leaves it idle, else done here when it is due; the pass's approach and
  retract, offered once the certificate is done (the worker tessellates their moves'
  bands as this process would). The GOTO path's pose checks are not offered: the worker
  would have to build the pass band's BVHs again (0.1-0.4 s at the speed cases'
  tolerances), which cost more than sharing the work saved.

Results do not depend on the split: each pose's figures are computed from that pose
alone (per-point seeds and Newton iterations, blocks of whole poses; a k-d tree ball and
its points), so a batch checked in two parts gives the same numbers, bit for bit, as in
one (tests/test_helper.py). The split is taken only when the worker is idle, so a
certificate is never delayed by it, and which batches were split and which process took
an offer (a matter of timing) changes no figure of a run.

A worker that fails costs only time: a failed task is computed here again (the same
numbers, or the same error), and once the pool is broken (the worker killed) everything
is done here.
"""
from __future__ import annotations

import itertools
import os
import signal
import threading
from concurrent.futures import Executor, Future
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool

__all__ = ["Helper", "Offer", "Here", "SPLIT_MIN_POSES", "SPLIT_SHARE"]

#: Batches of fewer poses are checked in this process (below it the worker's round trip,
#: about 1 ms, is a large part of the saving).
SPLIT_MIN_POSES = 8
#: The share of a split batch the worker checks (the two processes run at one speed).
SPLIT_SHARE = 0.5

#: In the worker: the objects it was sent, by token (a checker and the surface samples of
#: each context of the run: few).
_WORKER_OBJECTS: dict = {}


class Helper:
    """A one-worker process pool working for one run's pass (module notes).

    The objects it sends by token are kept on both sides for the run: a one-pass run has
    one checker and the surface samples of its band (a link's band shares them), so a
    few. Where the worker fails (a task raises, the pool breaks), that part is computed
    here instead: the same numbers, or the same error; a broken pool (:attr:`broken`)
    is given nothing more.

    Parameters
    ----------
    executor : concurrent.futures.Executor
        A process pool of one worker (``ProcessPoolExecutor(max_workers=1)``).
    pid : int, optional
        The worker's process id, for :meth:`abandon`.
    """

    def __init__(self, executor: Executor, pid: int | None = None):
        self.executor = executor
        self.pid = pid
        self.broken = False
        self._pending: list[Future] = []
        self._tokens: dict[int, tuple[int, object]] = {}
        self._count = itertools.count()
        self._offers: list[Offer] = []
        self._watcher: threading.Thread | None = None
        self._lock = threading.Lock()  # the offers' watcher thread shares the lists

    def submit(self, fn, *args) -> Future:
        """``executor.submit(fn, *args)``, remembered so that :meth:`idle` sees it; raises
        ``BrokenProcessPool`` once the pool is broken."""
        with self._lock:
            return self._submit(fn, args)

    def _submit(self, fn, args) -> Future:
        """:meth:`submit` with the lock held."""
        if self.broken:
            raise BrokenProcessPool("the helper's worker is gone")
        try:
            future = self.executor.submit(fn, *args)
        except Exception:
            self._break()
            raise
        self._pending.append(future)
        return future

    def _break(self):
        """The pool is broken (lock held): nothing more is given to it, and what was on
        offer is done here when due."""
        self.broken = True
        self._offers.clear()

    def idle(self) -> bool:
        """Whether every task given to the worker has finished (False once the pool is
        broken). When it has and work is on offer (:meth:`offer`), the oldest offer is
        given to the worker now, so the answer is then False."""
        with self._lock:
            return self._idle()

    def _idle(self) -> bool:
        """:meth:`idle` with the lock held."""
        if self.broken:
            return False
        done = [f for f in self._pending if f.done()]
        if any(not f.cancelled() and isinstance(f.exception(), BrokenProcessPool) for f in done):
            self._break()
            return False
        self._pending = [f for f in self._pending if not f.done()]
        if self._pending or not self._offers:
            return not self._pending
        offer = self._offers.pop(0)
        try:
            offer._future = self._submit(offer.fn, offer.args)
        except Exception:  # noqa: BLE001, S110 - a broken pool: the offer is done here when due
            pass
        return False

    def offer(self, fn, *args) -> Offer:
        """``fn(*args)`` for whichever process is free first: the worker, as soon as it is
        idle (one watcher thread waits for that), or this one, when :meth:`Offer.result`
        is called before the worker took it. ``fn`` and ``args`` must pickle; the result
        is the same either way.

        Work the worker has taken runs to its end even if withdrawn (:meth:`Offer.cancel`),
        its result ignored: until then the worker takes nothing else."""
        offer = Offer(self, fn, args)
        with self._lock:
            if self.broken:
                return offer
            self._offers.append(offer)
            self._idle()  # taken now if the worker is idle
            if offer in self._offers and (self._watcher is None or not self._watcher.is_alive()):
                self._watcher = threading.Thread(target=self._hand_over, daemon=True)
                self._watcher.start()
        return offer

    def _hand_over(self):
        """The watcher thread: wait until the worker is idle, then give it the oldest
        offer; done when no offer is left (or the pool is broken)."""
        while True:
            with self._lock:
                if self.broken or not self._offers:
                    self._watcher = None
                    return
                pending = list(self._pending)
            wait_futures(pending)
            self.idle()

    def abandon(self):
        """A run that fails stops its worker (SIGKILL, with :attr:`pid`) rather than wait
        for the certificates and offers it can no longer use; the pool then shuts down
        at once."""
        with self._lock:
            self._break()
            pid, self.pid = self.pid, None  # killed once: the id may be reused after
        if pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:  # already gone
                pass

    def split(self, obj, method: str, per_pose: dict, **fixed):
        """``getattr(obj, method)(**per_pose, **fixed)`` over a batch of poses, the worker
        taking the second part of it while this process computes the first, when the
        batch has at least ``SPLIT_MIN_POSES`` poses and the worker is idle; else here
        alone.

        Parameters
        ----------
        obj : object
            Picklable, with the per-pose method ``method`` (a result per pose computed
            from that pose alone): an ``InterferenceChecker``, a ``SurfaceSamples``. It
            is sent to the worker once.
        method : str
        per_pose : dict of str to ndarray
            The per-pose arguments, each of length ``n``.
        **fixed
            The other arguments, the same for every pose.

        Returns
        -------
        first, second
            The method's results on the two parts (``second`` None: not split).
        """
        n = len(next(iter(per_pose.values())))
        call = getattr(obj, method)
        if n < SPLIT_MIN_POSES or not self.idle():
            return call(**per_pose, **fixed), None
        h = n - int(round(SPLIT_SHARE * n))
        token, first = self._token(obj)
        rest = {k: a[h:] for k, a in per_pose.items()}
        try:
            far = self.submit(_call_part, token, obj if first else None, method, rest, fixed)
        except Exception:  # noqa: BLE001 - a broken pool takes nothing: all here
            self._tokens.pop(id(obj), None)
            return call(**per_pose, **fixed), None
        near = call(**{k: a[:h] for k, a in per_pose.items()}, **fixed)
        try:
            return near, far.result()
        except Exception:  # noqa: BLE001 - the worker failed (or lost the object): here
            self._tokens.pop(id(obj), None)  # sent again with the next task
            return near, call(**rest, **fixed)  # raises again if the input is at fault

    def _token(self, obj) -> tuple[int, bool]:
        """The worker's name for ``obj`` and whether it is sent for the first time. The
        object is held here, so its ``id`` is not reused while it has a token."""
        held = self._tokens.get(id(obj))
        if held is not None and held[1] is obj:
            return held[0], False
        token = next(self._count)
        self._tokens[id(obj)] = (token, obj)
        return token, True


class Offer:
    """Work offered by :meth:`Helper.offer`: taken by the worker, or done here when its
    result is due first."""

    def __init__(self, helper: Helper, fn, args):
        self.helper, self.fn, self.args = helper, fn, args
        self._future: Future | None = None

    @property
    def taken(self) -> bool:
        """Whether the worker took the work."""
        return self._future is not None

    def result(self):
        """The result: the worker's if it took the work (here again should it have
        failed), else computed here now."""
        if self._claim():
            return self.fn(*self.args)
        try:
            return self._future.result()
        except Exception:  # noqa: BLE001 - the worker failed: here (or the same error)
            return self.fn(*self.args)

    def cancel(self, wait: bool = False):
        """Withdraw the offer if the worker has not taken it (else it runs on, its result
        ignored; with ``wait``, this returns once it has ended, so that the helper is idle
        again unless it has other work)."""
        if not self._claim() and wait:
            wait_futures([self._future])

    def _claim(self) -> bool:
        """Take the offer back from the helper: whether the worker had not taken it."""
        with self.helper._lock:
            if self in self.helper._offers:
                self.helper._offers.remove(self)
            return self._future is None


def _call_part(token: int, obj, method: str, per_pose: dict, fixed: dict):
    """In the worker: one part of a batch (:meth:`Helper.split`). The worker is a single
    process and takes its tasks in order, so an object arrives with the first task of its
    token."""
    if obj is not None:
        _WORKER_OBJECTS[token] = obj
    return getattr(_WORKER_OBJECTS[token], method)(**per_pose, **fixed)


class Here:
    """Work done here when its result is asked for: what an :class:`Offer` is without a
    helper (``taken`` False, ``cancel`` nothing to withdraw)."""

    taken = False

    def __init__(self, work):
        self.work = work

    def result(self):
        return self.work()

    def cancel(self, wait: bool = False):
        pass
