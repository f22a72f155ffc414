"""The HTML report: self-contained, with the outputs beside it, and a real headless
browser screenshot of it (skipped without Chromium)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import camkit

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"


@pytest.fixture(scope="module")
def run_report(tmp_path_factory):
    from camkit.report.verify_apt import report_run

    out = tmp_path_factory.mktemp("report")
    result = camkit.run(str(PIPELINE), write=False, progress=False)
    res = report_run(result, out_dir=out)
    return out, res


@pytest.mark.slow
def test_report_is_self_contained(run_report):
    out, res = run_report
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 4     # path, map, histogram, pass
    assert not re.search(r"""src=["'](?!data:)""", html)  # nothing loaded from outside
    assert "before correction" in html and "after correction" in html
    assert res["gouge_points"] == 0
    import trimesh

    ply = trimesh.load(out / "deviation.ply", process=False)
    assert ply.visual.vertex_colors.shape[0] == len(ply.vertices)
    stl = trimesh.load(out / "machined.stl")
    assert stl.is_watertight


def _chromium():
    for c in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if c and Path(c).exists():
            return c
    return None


@pytest.mark.slow
@pytest.mark.skipif(_chromium() is None, reason="chromium not installed")
def test_screenshot_in_headless_chromium(run_report, tmp_path):
    out, _ = run_report
    png = tmp_path / "report.png"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "screenshot_report.py"),
                           str(out / "report.html"), str(png)],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
    from PIL import Image

    img = Image.open(png).convert("RGB")
    assert img.size == (1280, 2400)
    colors = img.resize((64, 120)).getcolors(64 * 120)
    assert colors is not None and len(colors) > 50            # not a blank page


@pytest.mark.slow
def test_camkit_run_writes_the_report_when_asked(tmp_path):
    import json
    from pathlib import Path

    import yaml

    import camkit

    root = Path(__file__).resolve().parents[1]
    cfg = yaml.safe_load((root / "pipelines" / "paper_example.yaml").read_text())
    cfg["surface"] = str(root / "data" / "paper_example.json")
    cfg["output"] = {"dir": str(tmp_path / "out"), "report": True}
    camkit.run(cfg)
    out = tmp_path / "out"
    for name in ("report.html", "machined.stl", "deviation.ply", "verify.json", "toolpath.apt"):
        assert (out / name).is_file()
    v = json.loads((out / "verify.json").read_text())
    assert v["gouge_points"] == 0 and v["max_gouge"] <= 0.001 + v["resolution"]
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page
    # the pass order and the routes the planner chose
    assert "<h2>Pass order and links</h2>" in page
    assert "<td>forward</td><td>axial</td><td>axial</td><td>-</td>" in page


def test_verdict_says_what_is_left_how_much_and_where():
    """The headline covers the finish: green only when nothing is gouged, nothing is left
    above the tolerance and everything was machined; otherwise each with its numbers."""
    from types import SimpleNamespace

    from camkit.report.html import _verdict_html as _verdict
    from camkit.report.html import verdict
    base = {"n_points": 1000, "gouge_points": 0, "max_gouge": 0.0, "excess_points": 0,
            "n_excess_beyond_band": 0, "max_excess": 0.004, "n_unmachined": 0, "n_not_covered": 0}
    region = {"uv_min": [0.1, 0.2], "uv_max": [0.3, 0.9]}

    def dm(**st):
        return SimpleNamespace(stats={**base, **st}, gouge_tolerance=0.001, tolerance=0.01,
                               band=0.2, worst={"point": [1.0, 2.0, 3.0]}, excess_regions=[region])

    assert 'class="ok"' in _verdict(dm()) and "Finished" in _verdict(dm())
    v = _verdict(dm(excess_points=270, max_excess=0.033))
    assert 'class="bad"' in v and "270 grid points (27.0 %)" in v and "up to 0.033" in v
    assert "(u, v) [0.1, 0.2] .. [0.3, 0.9]" in v
    v = _verdict(dm(n_unmachined=200, n_not_covered=70))
    assert "27.0 % of the surface not machined" in v and 'class="ok"' not in v
    v = _verdict(dm(gouge_points=3, max_gouge=0.002))
    assert "3 grid points gouged" in v and "deepest 0.002" in v
    # with a finish record: its scallop above the limit, and what no pass reaches, by why
    finish = {"max_scallop": 0.0246, "scallop_limit": 0.01, "worst_uv": [0.53, 0.8],
              "unreached": [{"grid_points": 448, "u": [0.086, 0.889], "v": [0.02, 0.143],
                             "patch": "body_upper_0",
                             "because": ["pass u=0: ... deg: the default posture touches an "
                                         "obstacle (patch spout_0)"]}]}
    ok, text = verdict(dm(), finish)
    assert not ok and "scallop up to 0.0246 above the limit 0.01" in text
    assert ("448 scallop grid points of patch body_upper_0 reached by no pass, u [0.086, 0.889], "
            "v [0.02, 0.143] (the default posture touches an obstacle (patch spout_0))") in text
    ok, text = verdict(dm(), dict(finish, max_scallop=0.009, unreached=None))
    assert ok and "scallop within 0.01" in text
