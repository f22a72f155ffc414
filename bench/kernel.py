"""Kernel speed: surface grid evaluation, motion poses, exact trajectory and swept patches.

Run by hand: ``python bench/kernel.py``. Prints rates measured in this run.
"""
import time

import numpy as np
from scipy.spatial.transform import Rotation

import camkit
from camkit.geometry import dualquat as dq
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.motion.swept import SweptCircle


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bicubic_nurbs(n=12, rng=None):
    rng = np.random.default_rng(0) if rng is None else rng
    x, y = np.meshgrid(np.linspace(0, 10, n), np.linspace(0, 10, n), indexing="ij")
    cp = np.stack([x, y, rng.normal(size=(n, n))], axis=-1)
    knots = np.concatenate([[0] * 4, np.linspace(0, 1, n - 2)[1:-1], [1] * 4])
    return camkit.load_surface({"type": "nurbs", "degree": [3, 3], "control_points": cp.tolist(),
                                "weights": rng.uniform(0.5, 2, (n, n)).tolist(),
                                "knots_u": knots.tolist(), "knots_v": knots.tolist()})


def main():
    s = bicubic_nurbs()
    u = np.linspace(0, 1, 1000)
    t = best_of(lambda: s.evaluate_grid(u, u, order=1))
    print(f"surface grid 1000 x 1000, points + Su + Sv: {t:.3f} s = {1e6 / t / 1e6:.1f} M points/s")
    uu, vv = np.random.default_rng(1).uniform(0, 1, (2, 1_000_000))
    t = best_of(lambda: s.derivatives(uu, vv, order=1), 3)
    print(f"surface scattered 1e6, points + Su + Sv: {t:.3f} s = {1e6 / t / 1e6:.2f} M points/s")

    rng = np.random.default_rng(2)
    rv = np.cumsum(rng.normal(scale=0.1, size=(101, 3)), axis=0)
    d = np.cumsum(rng.normal(size=(101, 3)), axis=0)
    poses = dq.dq_from_rotation_translation(Rotation.from_rotvec(rv).as_quat(), d)
    motion = interpolate_poses(poses, pose_knots(poses, 1.0))
    x = np.linspace(*motion.domain, 2_000_000)
    t = best_of(lambda: motion.tip_axis(x), 3)
    print(f"motion 100 segments, tip + axis at 2e6 parameters: {t:.3f} s = {2e6 / t / 1e6:.1f} M poses/s")
    t = best_of(lambda: motion.dual_quaternions(x), 3)
    print(f"motion 100 segments, raw dual quaternions at 2e6: {t:.3f} s = {2e6 / t / 1e6:.1f} M poses/s")
    t = best_of(lambda: interpolate_poses(poses, pose_knots(poses, 1.0)))
    print(f"C2 interpolation of 101 poses: {t * 1e3:.2f} ms")
    t = best_of(lambda: motion.trajectory_controls([0.3, 0.0, 0.0]))
    print(f"exact trajectory control points (100 segments x 7): {t * 1e3:.2f} ms")
    t = best_of(lambda: SweptCircle.from_motion(motion, 0.3))
    print(f"swept-circle patches (100 x degree (2, 6)): {t * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
