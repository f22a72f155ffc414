"""``camkit verify`` end to end: a deliberately gouging APT is found at the right place
with the right depth; bad arguments give one line and exit 2."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"
SURFACE = ROOT / "data" / "paper_example.json"
LOWER = 0.05
R, L = 0.3, 3.0


def _camkit(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "camkit", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def paper_apt(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = _camkit("run", PIPELINE, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out / "toolpath.apt"


def _lower_apt(src: Path, dst: Path, lo: int, hi: int):
    """Copy ``src`` with GOTOs ``lo..hi-1`` (0-based, cutting ones) lowered by ``LOWER``
    along their axes; returns the lowered (tips, axes)."""
    lines, k, low = [], 0, []
    for line in src.read_text().splitlines():
        if line.startswith("GOTO/"):
            v = np.array([float(x) for x in line[5:].split(",")])
            if lo <= k < hi:
                v[:3] -= LOWER * v[3:] / np.linalg.norm(v[3:])
                low.append(v.copy())
                line = "GOTO/" + ",".join(f"{x:.6f}" for x in v)
            k += 1
        lines.append(line)
    dst.write_text("\n".join(lines) + "\n")
    low = np.array(low)
    return low[:, :3], low[:, 3:] / np.linalg.norm(low[:, 3:], axis=1, keepdims=True)


def _true_depth(tips, axes):
    """Independent: the deepest penetration, along the surface normal, of the lowered
    cylinders (densely interpolated between the lowered GOTOs) into the design surface.
    A surface point p inside a cutter leaves it downward through the flat bottom at
    depth ((p - tip) . a) / (n . a)."""
    import camkit
    from camkit.motion.linear import interpolate_tip_axis
    from camkit.toolpath.frames import tool_side_sign

    s = camkit.load_surface(SURFACE)
    side = tool_side_sign(s, "auto")
    ss = np.linspace(0, 1, 9)[:-1]
    tt, aa = interpolate_tip_axis(tips[:-1, None], axes[:-1, None], tips[1:, None],
                                  axes[1:, None], ss[None, :])
    T = np.concatenate([tt.reshape(-1, 3), tips[-1:]])
    A = np.concatenate([aa.reshape(-1, 3), axes[-1:]])
    uu, vv = np.meshgrid(np.linspace(0.15, 0.45, 121), np.linspace(0, 1, 801), indexing="ij")
    P = s.evaluate(uu.ravel(), vv.ravel())
    N = side * s.normal(uu.ravel(), vv.ravel())
    best, where = 0.0, None
    for t, a in zip(T, A, strict=False):
        d = P - t
        h = d @ a
        rho = np.linalg.norm(d - h[:, None] * a, axis=1)
        na = N @ a
        depth = h / na
        exitp = P - depth[:, None] * N - t         # where the ray leaves through the bottom
        rexit = np.linalg.norm(exitp - (exitp @ a)[:, None] * a, axis=1)
        ok = (h >= 0) & (h <= L) & (rho <= R) & (na > 0.05) & (rexit <= R)
        if ok.any():
            k = int(np.argmax(np.where(ok, depth, -np.inf)))
            if depth[k] > best:
                best, where = float(depth[k]), P[k]
    return best, where


@pytest.mark.slow
def test_gouging_apt_found_at_the_right_place_and_depth(paper_apt, tmp_path):
    n_goto = sum(1 for x in paper_apt.read_text().splitlines() if x.startswith("GOTO/"))
    lo, hi = int(0.45 * n_goto), int(0.6 * n_goto)
    bad = tmp_path / "gouge.apt"
    tips, axes = _lower_apt(paper_apt, bad, lo, hi)
    true_depth, true_at = _true_depth(tips, axes)
    assert 0.03 < true_depth < 0.08
    out = tmp_path / "out"
    proc = _camkit("verify", "--surface", SURFACE, "--apt", bad, "--radius", R, "--length", L,
                   "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "max gouge" in proc.stdout
    res = json.loads((out / "verify.json").read_text())
    for key in ("max_gouge", "max_excess", "gouge_points", "worst"):
        assert key in res
    assert res["gouge_points"] > 0
    assert res["max_gouge"] == pytest.approx(true_depth, rel=0.10)
    worst = np.array(res["worst"]["point"])
    # near the lowered segment: within a cutter radius of a lowered tip ...
    assert np.min(np.linalg.norm(tips - worst, axis=1)) < R + 0.05
    # ... and of the independently found deepest point
    assert np.linalg.norm(worst - true_at) < R
    assert lo - 2 <= res["worst"]["goto_index"] <= hi + 1
    assert res["gouge_regions"][0]["depth"] == pytest.approx(res["max_gouge"])
    for f in ("report.html", "machined.stl", "deviation.ply"):
        assert (out / f).stat().st_size > 1000
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "grid points gouged" in html


@pytest.mark.slow
def test_verify_clean_camkit_path(paper_apt, tmp_path):
    from camkit.report.verify_apt import verify_apt

    res = verify_apt(SURFACE, paper_apt, R, L, out_dir=None)
    assert res["gouge_points"] == 0
    assert res["max_gouge"] <= 0.001 + res["resolution"]
    assert res["worst"] is None


@pytest.mark.parametrize("args, needle", [
    (["--apt", "{apt}", "--radius", "0.3", "--length", "3", "--surface", "nope.json"],
     "nope.json"),
    (["--surface", str(SURFACE), "--apt", "missing.apt", "--radius", "0.3", "--length", "3"],
     "missing.apt"),
    (["--surface", str(SURFACE), "--apt", "{apt}", "--radius", "0", "--length", "3"],
     "radius"),
    (["--surface", str(SURFACE), "--apt", "{apt}", "--radius", "-1", "--length", "3"],
     "radius"),
    (["--surface", str(SURFACE), "--apt", "{apt}", "--radius", "0.3", "--length", "3",
      "--stock", "nostock.stl"], "nostock.stl"),
    (["--surface", str(SURFACE), "--apt", "{apt}", "--radius", "abc", "--length", "3"],
     "radius"),
])
def test_verify_bad_arguments(paper_apt, tmp_path, args, needle):
    args = [a.replace("{apt}", str(paper_apt)) for a in args]
    proc = _camkit("verify", *args, "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert any(needle in x for x in lines), proc.stderr
    err = [x for x in lines if x.startswith("camkit") or x.startswith("usage")]
    assert err and ("error" in err[-1])
    assert not (tmp_path / "o").exists()


def test_help_does_not_import_numpy():
    code = "import sys, camkit.cli; camkit.cli.build_parser(); print('numpy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "False"
