"""camkit.verify.helper: the second process of a one-pass run checks half of a batch of
poses and gets the same numbers, bit for bit; it is used only while idle."""
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np
import pytest
import surfaces

from camkit.cutter import FlatEndCutter
from camkit.geometry import dualquat as dqm
from camkit.io.surface_file import surface_from_dict
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
from camkit.verify import helper as hmod
from camkit.verify.helper import SPLIT_MIN_POSES, Helper
from camkit.verify.interference import PoseChecks
from camkit.verify.verifier import Limits, build_verifier

R, L = 0.3, 2.0


@pytest.fixture(scope="module")
def verifier():
    s = surface_from_dict(surfaces.saddle())
    return build_verifier(s, FlatEndCutter(R, L), Limits(deviation=0.01, gouge=0.001), "+normal")


def _poses(verifier, n, seed=0):
    """``n`` poses along the pass ``u = 0.4`` with random lead, tilt and lift (some gouge,
    some are clear): ``(n, 4, 4)``."""
    rng = np.random.default_rng(seed)
    curve = PassCurve(verifier.surface, "v", 0.4, verifier.side)
    w = np.sort(rng.uniform(0.05, 0.95, n))
    origin, rot = local_frames(curve, w)
    lift = rng.uniform(-0.01, 0.01, (n, 1)) * np.array([0.0, 0.0, 1.0])
    poses = cutter_poses(origin + lift, rot, rng.uniform(0, 15, n), rng.uniform(-10, 10, n), R)
    return dqm.dq_to_matrix(poses)


def _same(a, b):
    for f in ("gouge", "gouge_uv", "collision", "collision_uv", "obstacle"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def test_a_batch_split_with_the_worker_gives_the_same_numbers_bit_for_bit(verifier):
    m = _poses(verifier, 3 * SPLIT_MIN_POSES + 5)
    side = np.random.default_rng(1).random(len(m)) < 0.5
    whole = verifier.checker.check(m, side_mask=side)
    assert whole.gouge.max() > 0 and (whole.gouge == 0).any()  # both kinds in the batch
    with ProcessPoolExecutor(max_workers=1) as pool:
        helper = Helper(pool)
        calls = []
        real = helper.submit
        helper.submit = lambda *a: calls.append(a) or real(*a)
        for _ in range(2):  # the second batch: the checker is not sent again
            near, far = helper.split(verifier.checker, "check", {"matrices": m, "side_mask": side})
            _same(PoseChecks.concatenate([near, far]), whole)
        assert len(calls) == 2 and calls[0][2] is verifier.checker and calls[1][2] is None
        assert 0 < len(calls[0][4]["matrices"]) < len(m)
        assert helper.idle()
        # the surface points' intrusion test, its k-d tree rebuilt in the worker
        samples = verifier.scene.samples
        shank = np.arange(len(m)) % 3 == 0
        args = {"radius": R, "length": L, "holder": None}
        whole = samples.intrusion(m, shank=shank, **args)
        assert whole[0].max() > 0 and np.isnan(whole[1]).any()
        near, far = helper.split(samples, "intrusion", {"matrices": m, "shank": shank}, **args)
        for a, b, c in zip(whole, near, far, strict=True):
            np.testing.assert_array_equal(a, np.concatenate([b, c]))


def test_the_verifier_splits_only_while_the_worker_is_idle(verifier):
    """A certificate still being computed keeps every batch in this process; small
    batches never go."""
    m = _poses(verifier, 2 * SPLIT_MIN_POSES, seed=2)
    side = np.zeros(len(m), bool)

    class Recording:
        def __init__(self):
            self.tasks = []

        def submit(self, fn, *args):
            self.tasks.append(fn)
            f = Future()
            f.set_result(fn(*args))
            return f

    ex = Recording()
    v = verifier.__class__(**{**verifier.__dict__, "helper": Helper(ex)})
    _same(v.exact(m[:SPLIT_MIN_POSES - 1], side[:SPLIT_MIN_POSES - 1]),
          verifier.checker.check(m[:SPLIT_MIN_POSES - 1], side_mask=side[:SPLIT_MIN_POSES - 1]))
    assert ex.tasks == []
    busy = Future()  # a certificate under way
    v.helper._pending.append(busy)
    _same(v.exact(m, side), verifier.checker.check(m, side_mask=side))
    assert ex.tasks == []
    busy.set_result(None)
    _same(v.exact(m, side), verifier.checker.check(m, side_mask=side))
    assert ex.tasks == [hmod._call_part]


def test_a_failing_worker_leaves_the_batch_to_this_process(verifier):
    """A worker that fails (a broken pool, an object it lost) costs only time: that part
    is checked here, the same numbers, and the object is sent again next time."""
    m = _poses(verifier, 2 * SPLIT_MIN_POSES, seed=3)
    side = np.ones(len(m), bool)

    class Broken:
        sent = []

        def submit(self, fn, *args):
            self.sent.append(args[1])
            f = Future()
            f.set_exception(RuntimeError("worker gone"))
            return f

    helper = Helper(Broken())
    for _ in range(2):
        near, far = helper.split(verifier.checker, "check", {"matrices": m, "side_mask": side})
        _same(PoseChecks.concatenate([near, far]), verifier.checker.check(m, side_mask=side))
    assert all(obj is verifier.checker for obj in Broken.sent) and len(Broken.sent) == 2


def test_a_pool_that_refuses_work_leaves_everything_to_this_process(verifier):
    """A broken pool raises at ``submit``: a split, a begun task and an offer are all
    computed here, the same numbers, and nothing is left waiting."""
    from concurrent.futures.process import BrokenProcessPool

    m = _poses(verifier, 2 * SPLIT_MIN_POSES, seed=8)
    side = np.ones(len(m), bool)

    class Refusing:
        def submit(self, fn, *args):
            raise BrokenProcessPool("gone")

    helper = Helper(Refusing())
    near, far = helper.split(verifier.checker, "check", {"matrices": m, "side_mask": side})
    whole = verifier.checker.check(m, side_mask=side)
    assert far is None
    _same(near, whole)
    offer = helper.offer(verifier.checker.check, m, side)
    assert not helper._offers and offer._future is None
    _same(offer.result(), whole)


def test_a_polylines_fitness_in_the_worker_is_the_same(verifier):
    """``verify_polyline`` measures its fitness in the helper while it checks the poses
    (a PolyLine pickles): the same check as without a helper."""
    from dataclasses import replace

    from camkit.verify.motion_check import PolyLine

    m = _poses(verifier, 40, seed=4)
    tips, axes = m[:, :3, 3], m[:, :3, 2]
    curve = PassCurve(verifier.surface, "v", 0.4, verifier.side)
    alone = verifier.verify_polyline(tips, axes, curve, 2, 200)
    with ProcessPoolExecutor(max_workers=1) as pool:
        helper = Helper(pool)
        begun = []
        real = helper.offer
        helper.offer = lambda fn, *a, **k: begun.append(a[0]) or real(fn, *a, **k)
        both = replace(verifier, helper=helper).verify_polyline(tips, axes, curve, 2, 200)
    assert len(begun) == 1 and isinstance(begun[0].__self__, PolyLine)
    np.testing.assert_array_equal(both.fit_h, alone.fit_h)
    np.testing.assert_array_equal(both.x, alone.x)
    _same(both.checks, alone.checks)


def _box_obstacle(lo, hi):
    import trimesh

    from camkit.verify.obstacles import Obstacles

    box = trimesh.creation.box(bounds=[lo, hi])
    return Obstacles(("box",), np.asarray(box.vertices, float), np.asarray(box.faces),
                     np.zeros(len(box.faces), int), (True,))


@pytest.fixture(scope="module")
def holder_band():
    """A pass band of the saddle, the cutter with a holder, a box in reach of the tool."""
    from camkit.cutter import Holder

    s = surface_from_dict(surfaces.saddle())
    v = build_verifier(s, FlatEndCutter(R, L, Holder(0.5, 1.0, 0.5)), Limits(0.01, 0.001),
                       "+normal", _box_obstacle([0.15, 0.0, 1.5], [0.6, 0.4, 2.5]))
    return v.for_pass(PassCurve(s, "v", 0.4, v.side))


def test_a_scene_and_obstacles_pickle_without_fcl_and_answer_the_same(holder_band):
    """Pickled as their meshes (a pass's approach and retract checked in the helper), the
    receiving side builds its own BVHs: the same swept, pose and obstacle answers."""
    import pickle

    v = holder_band
    m = _poses(v, 60, seed=5)
    c = v.cutter
    scene, obst = pickle.loads(pickle.dumps(v.scene)), pickle.loads(pickle.dumps(v.obstacles))
    assert scene._gouge is None and scene._clear is None and obst._bvh is None
    grown = pickle.loads(pickle.dumps(v.scene))  # its gouge BVH grown by other segments first
    grown.swept_bottom_gouges(m[-1:20:-1], m[-2:19:-1], R)
    for a, b in ((v.scene, scene), (v.scene, scene), (v.scene, grown)):  # fresh, built, grown
        g0, g1 = a.swept_bottom_gouges(m[:-1], m[1:], R), b.swept_bottom_gouges(m[:-1], m[1:], R)
        assert g0.any() and not g0.all()
        np.testing.assert_array_equal(g0, g1)
        z0 = v.checker.side_z_min
        np.testing.assert_array_equal(a.swept_shank_hits(m[:-1], m[1:], R, z0, L, c.holder),
                                      b.swept_shank_hits(m[:-1], m[1:], R, z0, L, c.holder))
    d0, d1 = v.obstacles.depth(m, c, 0.0)[0], obst.depth(m, c, 0.0)[0]
    assert d0.max() > 0
    np.testing.assert_array_equal(d0, d1)


def test_an_offer_is_taken_when_the_worker_is_free_or_done_here_when_due(verifier):
    """Offered while the worker is busy: its result asked for at once is computed here
    (and the worker never gets it); asked for later, the worker took it as soon as it
    was free. A withdrawn offer is never taken. Without a helper (``Verifier.begin``),
    the work is done here when due."""
    import time
    from dataclasses import replace

    m = _poses(verifier, 20, seed=7)
    side = np.ones(len(m), bool)
    whole = verifier.checker.check(m, side_mask=side)
    with ProcessPoolExecutor(max_workers=1) as pool:
        helper = Helper(pool)
        busy = helper.submit(time.sleep, 1.0)
        here = helper.offer(verifier.checker.check, m, side)
        _same(here.result(), whole)
        assert here._future is None
        dropped = helper.offer(verifier.checker.check, m, side)
        dropped.cancel()
        later = replace(verifier, helper=helper).begin(verifier.checker.check, m, side)
        busy.result()
        deadline = time.monotonic() + 30
        while later._future is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert later._future is not None and dropped._future is None
        _same(later.result(), whole)
        assert here._future is None and not helper._offers
    alone = verifier.begin(verifier.checker.check, m, side)
    assert not alone.taken
    _same(alone.result(), whole)


def test_a_killed_worker_leaves_everything_to_this_process(verifier):
    """The worker killed: its task fails, the pool is broken, and from then on splits,
    offers and begun work are all done here, with the same numbers; the watcher ends."""
    import os
    import signal
    import time
    from concurrent.futures.process import BrokenProcessPool

    m = _poses(verifier, 2 * SPLIT_MIN_POSES, seed=9)
    side = np.ones(len(m), bool)
    whole = verifier.checker.check(m, side_mask=side)
    with ProcessPoolExecutor(max_workers=1) as pool:
        helper = Helper(pool, pool.submit(os.getpid).result())
        busy = helper.submit(time.sleep, 60.0)
        waiting = helper.offer(verifier.checker.check, m, side)  # queued behind it
        os.kill(helper.pid, signal.SIGKILL)
        assert isinstance(busy.exception(timeout=30), BrokenProcessPool)
        assert not helper.idle() and helper.broken and not helper._offers
        _same(waiting.result(), whole)
        near, far = helper.split(verifier.checker, "check", {"matrices": m, "side_mask": side})
        assert far is None
        _same(near, whole)
        _same(helper.offer(verifier.checker.check, m, side).result(), whole)
        watcher = helper._watcher
        if watcher is not None:
            watcher.join(timeout=30)
        assert watcher is None or not watcher.is_alive()


def test_abandon_kills_the_worker_instead_of_waiting_for_it():
    """A failed run does not wait for its worker's long task: abandon kills the worker,
    the task fails at once and the pool shuts down."""
    import os
    import time
    from concurrent.futures.process import BrokenProcessPool

    with ProcessPoolExecutor(max_workers=1) as pool:
        helper = Helper(pool, pool.submit(os.getpid).result())
        long = helper.submit(time.sleep, 600.0)
        offer = helper.offer(int, "7")
        helper.abandon()
        assert isinstance(long.exception(timeout=60), BrokenProcessPool)
        assert helper.broken and offer.result() == 7  # done here


def test_a_path_check_does_its_pose_checks_before_it_waits_for_the_fitness():
    """A GOTO path's check begun: its pose checks are done here first, then its fitness
    is asked for (taken by the worker meanwhile, or done here)."""
    from camkit.verify.motion_check import PathCheck

    order = []

    class Part:
        taken = True

        def result(self):
            order.append("fitness")
            return np.zeros(4)

    def poses(at_blocks):
        order.append("poses")
        return np.array([0.0, 1.0]), PoseChecks.zeros(2), 3

    check = PathCheck(poses, Part(), np.linspace(0, 1, 4), Limits(0.01, 0.001)).result()
    assert order == ["poses", "fitness"]
    assert check.hull_flags == 3 and check.ok
