"""Garbage in never escapes as an uncaught exception; runs are deterministic and atomic."""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from camkit.errors import CamkitError
from camkit.io.motion_file import read_motion
from camkit.io.pipeline_config import load_pipeline
from camkit.io.surface_file import load_surface, surface_from_dict
from camkit.post.apt import read_apt

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(
        st.sampled_from(["type", "degree", "control_points", "weights", "knots_u", "knots_v",
                         "name", "units", "patches", "x"]), children, max_size=6),
    max_leaves=30)

GARBAGE = settings(max_examples=150, deadline=None, database=None,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])


@GARBAGE
@given(json_values)
def test_random_surface_dicts_give_input_errors_only(data):
    try:
        surface_from_dict(data if isinstance(data, dict) else {"control_points": data}, source="g.json")
    except CamkitError as e:
        assert "\n" not in str(e) and "g.json" in str(e)


@GARBAGE
@given(st.binary(max_size=400))
def test_random_bytes_as_any_input_file(tmp_path, blob):
    for name, reader in (("s.json", load_surface), ("s.yaml", load_surface), ("p.yaml", load_pipeline),
                         ("t.apt", read_apt), ("m.json", read_motion)):
        p = tmp_path / name
        p.write_bytes(blob)
        try:
            reader(p)
        except CamkitError as e:
            assert "\n" not in str(e) and name in str(e)


@GARBAGE
@given(st.text(alphabet="GOTO/RAPIDFNI,.-+e0123456789 \n$", max_size=300))
def test_apt_like_text(tmp_path, text):
    p = tmp_path / "x.apt"
    p.write_text(text)
    try:
        read_apt(p)
    except CamkitError as e:
        assert "\n" not in str(e)


def _run(out, **kw):
    return subprocess.Popen([sys.executable, "-m", "camkit", "run", str(PIPELINE), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


@pytest.mark.slow
def test_two_runs_are_byte_identical_and_rerun_is_idempotent(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b, b):
        assert _run(out).wait(timeout=600) == 0
    for name in ("motion.json", "toolpath.apt", "cl.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for s in (sa, sb):  # the wall-clock figures differ, nothing else may
        s.pop("timings_s"), s.pop("created")
        for p in s["passes"]:
            p["certificate"].pop("seconds")
    assert sa == sb
    assert sorted(p.name for p in b.iterdir()) == ["cl.csv", "motion.json", "summary.json", "toolpath.apt"]


def _children(pid):
    """Process ids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="workers die with the run through prctl, a Linux call")
def test_a_run_killed_outright_leaves_no_worker_behind(tmp_path):
    """The one-pass run's certificate helper dies with the run: after a SIGKILL during
    planning nothing holds the run's pipes and no helper is left."""
    proc = _run(tmp_path / "out")
    for line in iter(proc.stderr.readline, b""):
        if b"round 0" in line:  # planning: the helper is up
            break
    helpers = _children(proc.pid)
    assert helpers
    proc.kill()
    proc.wait(timeout=60)
    proc.communicate(timeout=60)  # returns: no worker holds the pipes
    deadline = time.monotonic() + 30
    while any(Path(f"/proc/{p}").exists() for p in helpers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{p}").exists() for p in helpers)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_a_killed_run_leaves_the_previous_outputs_intact(tmp_path, sig):
    out = tmp_path / "out"
    assert _run(out).wait(timeout=600) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for started, delay in ((False, 0.3), (True, 0.0), (True, 1.0)):
        proc = _run(out)
        if started:  # the run's first progress line: Python is up and the handlers are set
            assert proc.stderr.readline().startswith(b"camkit:")
        time.sleep(delay)
        proc.send_signal(sig)
        code = proc.wait(timeout=600)
        proc.communicate()
        after = {p.name: p.read_bytes() for p in out.iterdir()}
        if code == 0:  # finished before the signal: a complete new run, same bytes
            before["summary.json"] = after["summary.json"]
        assert after == before
        if code == 130:  # Ctrl-C / SIGTERM handled: exit 130, the temporary directory removed
            assert not list(tmp_path.glob(".out.tmp-*"))
        elif sig == signal.SIGKILL or not started:  # killed outright, or before Python is up
            assert code == 0 or code < 0
        else:  # once the command runs, an interrupt always ends cleanly
            assert code == 0
