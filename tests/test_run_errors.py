"""Bad pipelines through the real command line: one line, exit 2, no output left behind."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOOD = {
    "name": "t", "surface": str(ROOT / "data" / "paper_example.json"),
    "cutter": {"type": "flat_end", "radius": 0.3, "length": 3.0},
    "operation": {"direction": "v", "passes": [0.3]},
}


def run_cli(tmp_path, text):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "camkit", "run", str(p), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    return proc, out


def dump(d):
    import yaml
    return yaml.safe_dump(d, sort_keys=False)


CASES = [
    ("unknown key", lambda d: d["operation"].update(leed=5),
     r"bad\.yaml:\d+, key 'operation\.leed'.*did you mean 'lead'"),
    ("wrong type", lambda d: d["cutter"].update(radius="big"), r"bad\.yaml:\d+, key 'cutter\.radius'"),
    ("radius zero", lambda d: d["cutter"].update(radius=0), r"key 'cutter\.radius'.*> 0"),
    ("missing surface file", lambda d: d.update(surface="nowhere.json"), r"key 'surface'.*nowhere\.json"),
    ("pass outside the domain", lambda d: d["operation"].update(passes=[0.3, 1.5]),
     r"bad\.yaml, key 'operation\.passes\[1\]': pass 1\.5 is outside the surface's u domain \[0, 1\]"),
    ("units differ", lambda d: d.update(units="inch"), r"key 'units'.*surface units 'mm'"),
]


@pytest.mark.parametrize("name,edit,pattern", CASES, ids=[c[0] for c in CASES])
def test_bad_pipeline_gives_one_line_and_no_output(tmp_path, name, edit, pattern):
    d = json.loads(json.dumps(GOOD))
    edit(d)
    proc, out = run_cli(tmp_path, dump(d))
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("camkit: error:")]
    assert len(lines) == 1, proc.stderr
    import re
    assert re.search(pattern, lines[0]), lines[0]
    assert not out.exists()
    assert not list(tmp_path.glob(".out.tmp-*"))


def test_bad_surface_file_is_named(tmp_path):
    s = tmp_path / "surf.json"
    s.write_text('{"type": "bezier", "degree": [1, 1], '
                 '"control_points": [[[0,0,0],[0,1,0]],[[1,0,0],[1,1,"x"]]]}')
    d = json.loads(json.dumps(GOOD))
    d["surface"] = str(s)
    proc, out = run_cli(tmp_path, dump(d))
    assert proc.returncode == 2
    assert "surf.json" in proc.stderr and "control_points" in proc.stderr
    assert not out.exists()


def test_unwritable_output_dir_fails_before_planning(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    p = tmp_path / "good.yaml"
    p.write_text(dump(GOOD))
    proc = subprocess.run([sys.executable, "-m", "camkit", "run", str(p), "--out", str(blocker / "out")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "key 'output.dir'" in proc.stderr and "round 0" not in proc.stderr
