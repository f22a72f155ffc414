"""A second process beside a one-pass run: the pass's certificate, and halves of its
exact checks while it has nothing else to do.

A run of one pass plans it in its own process; the machine's other core would idle. A
:class:`Helper` wraps a one-worker process pool started before any scene is built (so it
holds none of the scenes' memory) and does two things for the pass:

- its certificate (:meth:`~camkit.verify.verifier.Verifier.certify_in`), beside the
  checks of the machine's path that follow it;
- until then, the second half of each large batch of exact pose checks
  (:meth:`split_check`): the exact narrow phase is numpy only and needs no FCL object, so
  the worker gets the :class:`~camkit.verify.interference.InterferenceChecker` once and
  the pose matrices of each batch.

Results do not depend on the split: the exact check of a pose is computed from that pose
alone (per-point seeds and Newton iterations, blocks of whole poses), so a batch checked
in two halves gives the same numbers, bit for bit, as in one (tests/test_helper.py). The
split is taken only when the worker is idle, so a certificate is never delayed by it, and
which batches were split (a matter of timing) changes no figure of a run.
"""
from __future__ import annotations

import itertools
from concurrent.futures import Executor, Future

import numpy as np

__all__ = ["Helper", "SPLIT_MIN_POSES", "SPLIT_SHARE"]

#: Batches of fewer poses are checked in this process (below it the worker's round trip,
#: about 1 ms, is a large part of the saving).
SPLIT_MIN_POSES = 32
#: The share of a split batch the worker checks (the two processes run at one speed).
SPLIT_SHARE = 0.5

#: In the worker: the checkers it was sent, by token (one per context of the run: few).
_WORKER_CHECKERS: dict = {}


class Helper:
    """A one-worker process pool working for one run's pass (module notes).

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

    def submit(self, fn, *args) -> Future:
        """``executor.submit(fn, *args)``, remembered so that :meth:`idle` sees it."""
        future = self.executor.submit(fn, *args)
        self._pending.append(future)
        return future

    def idle(self) -> bool:
        """Whether every task given to the worker has finished."""
        self._pending = [f for f in self._pending if not f.done()]
        return not self._pending

    def split_check(self, checker, matrices: np.ndarray, side_mask: np.ndarray):
        """``checker.check(matrices, side_mask)`` with the worker checking the second
        part of the batch while this process checks the first, when the batch has at
        least ``SPLIT_MIN_POSES`` poses and the worker is idle; else here alone.

        Parameters
        ----------
        checker : InterferenceChecker
        matrices : (n, 4, 4) ndarray
        side_mask : (n,) bool ndarray

        Returns
        -------
        PoseChecks
            Equal to ``checker.check(matrices, side_mask=side_mask)``.
        """
        from camkit.verify.interference import PoseChecks

        n = len(matrices)
        if n < SPLIT_MIN_POSES or not self.idle():
            return checker.check(matrices, side_mask=side_mask)
        h = n - int(round(SPLIT_SHARE * n))
        token, first = self._token(checker)
        far = self.submit(_check_part, token, checker if first else None, matrices[h:],
                          side_mask[h:])
        near = checker.check(matrices[:h], side_mask=side_mask[:h])
        return PoseChecks.concatenate([near, far.result()])

    def _token(self, checker) -> tuple[int, bool]:
        """The worker's name for ``checker`` and whether it is sent for the first time.
        The checker is held here, so its ``id`` is not reused while it has a token."""
        held = self._tokens.get(id(checker))
        if held is not None and held[1] is checker:
            return held[0], False
        token = next(self._count)
        self._tokens[id(checker)] = (token, checker)
        return token, True


def _check_part(token: int, checker, matrices, side_mask):
    """In the worker: the exact checks of one part of a batch (:meth:`Helper.split_check`).
    The worker is a single process and takes its tasks in order, so a checker arrives
    with the first task of its token."""
    if checker is not None:
        _WORKER_CHECKERS[token] = checker
    return _WORKER_CHECKERS[token].check(matrices, side_mask=side_mask)
