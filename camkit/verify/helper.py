"""A second process beside a one-pass run: the pass's certificate, and halves of its
exact checks while it has nothing else to do.

A run of one pass plans it in its own process; the machine's other core would idle. A
:class:`Helper` wraps a one-worker process pool started before any scene is built (so it
holds none of the scenes' memory) and does two things for the pass:

- its certificate (:meth:`~camkit.verify.verifier.Verifier.certify_in`), beside the
  checks of the machine's path that follow it;
- until then, the second half of each large batch of exact pose checks and of surface
  points' intrusion tests (:meth:`split`): both are numpy only and need no FCL object, so
  the worker gets the :class:`~camkit.verify.interference.InterferenceChecker` and the
  :class:`~camkit.verify.scene.SurfaceSamples` once and the pose matrices of each batch;
  and a GOTO path's fitness, beside that path's pose checks (:meth:`begin`, an offer);
- work offered to whichever process is free first (:meth:`offer`): the checks of a GOTO
  path, offered while the motion it samples is still being confirmed, are taken by the
  worker as soon as the certificate leaves it idle, else done here when they are due.

Results do not depend on the split: each pose's figures are computed from that pose
alone (per-point seeds and Newton iterations, blocks of whole poses; a k-d tree ball and
its points), so a batch checked in two parts gives the same numbers, bit for bit, as in
one (tests/test_helper.py). The
split is taken only when the worker is idle, so a certificate is never delayed by it, and
which batches were split (a matter of timing) changes no figure of a run.
"""
from __future__ import annotations

import itertools
import threading
from concurrent.futures import Executor, Future, wait

__all__ = ["Helper", "Offer", "SPLIT_MIN_POSES", "SPLIT_SHARE"]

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

    The objects it sends are kept on both sides for the run: a one-pass run has one
    checker and the surface samples of its band (a link's band shares them), so a few.
    Where the worker fails (a task raises, the pool breaks), that part of the batch is
    computed here instead: the same numbers, or the same error.

    Parameters
    ----------
    executor : concurrent.futures.Executor
        A process pool of one worker (``ProcessPoolExecutor(max_workers=1)``).
    """

    def __init__(self, executor: Executor):
        self.executor = executor
        self._pending: list[Future] = []
        self._tokens: dict[int, tuple[int, object]] = {}
        self._count = itertools.count()
        self._offers: list[Offer] = []
        self._lock = threading.Lock()  # the offers' watcher thread shares the lists

    def submit(self, fn, *args) -> Future:
        """``executor.submit(fn, *args)``, remembered so that :meth:`idle` sees it."""
        future = self.executor.submit(fn, *args)
        with self._lock:
            self._pending.append(future)
        return future

    def idle(self) -> bool:
        """Whether every task given to the worker has finished. When it has and work is
        on offer (:meth:`offer`), the oldest offer is given to the worker now, so the
        answer is False."""
        with self._lock:
            self._pending = [f for f in self._pending if not f.done()]
            if self._pending or not self._offers:
                return not self._pending
            offer = self._offers.pop(0)
            try:
                offer._future = self.executor.submit(offer.fn, *offer.args)
            except Exception:  # noqa: BLE001 - a broken pool: the offer is done here when due
                return True
            self._pending.append(offer._future)
            return False

    def offer(self, fn, *args) -> Offer:
        """``fn(*args)`` for whichever process is free first: the worker, as soon as it is
        idle (a watcher thread waits for that), or this one, when :meth:`Offer.result`
        is called before the worker took it. ``fn`` and ``args`` must pickle; the result
        is the same either way."""
        offer = Offer(self, fn, args)
        with self._lock:
            self._offers.append(offer)
        self.idle()  # taken now if the worker is idle
        with self._lock:
            waiting = offer in self._offers
        if waiting:
            threading.Thread(target=self._hand_over, daemon=True).start()
        return offer

    def _hand_over(self):
        """Wait until the worker is idle, then give it the oldest offer (the watcher
        thread of :meth:`offer`); done when no offer is left."""
        while True:
            with self._lock:
                if not self._offers:
                    return
                pending = list(self._pending)
            wait(pending)
            self.idle()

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

    def begin(self, fn, *args):
        """``fn(*args)`` offered (:meth:`offer`): taken by the worker as soon as it is idle
        before the result is due, else done here then. A callable that returns the
        result. ``fn`` and ``args`` must pickle."""
        return self.offer(fn, *args).result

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

    def result(self):
        """The result: the worker's if it took the work (here again should it have
        failed), else computed here now."""
        if self._claim():
            return self.fn(*self.args)
        try:
            return self._future.result()
        except Exception:  # noqa: BLE001 - the worker failed: here (or the same error)
            return self.fn(*self.args)

    def cancel(self):
        """Withdraw the offer if the worker has not taken it (else it runs on, its result
        ignored)."""
        self._claim()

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
