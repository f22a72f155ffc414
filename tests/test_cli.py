"""The command line (subprocess for the real entry point; in-process with a stand-in
pipeline for the success / internal-error paths) and the progress reporter."""
import io
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

import camkit
from camkit import cli
from camkit.errors import InfeasibleError
from camkit.progress import Progress

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"


def camkit_cmd(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "camkit", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=60)


def test_version():
    r = camkit_cmd("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"camkit {camkit.__version__}"


def test_help_is_light():
    r = camkit_cmd("--help")
    assert r.returncode == 0 and "run" in r.stdout and "usage: camkit" in r.stdout
    code = ("import sys; from camkit.cli import main; main(['--help']); "
            "print('HEAVY', sorted(m for m in ('numpy', 'scipy') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                       capture_output=True, text=True, timeout=60)
    assert "HEAVY []" in r.stdout


def test_usage_errors_exit_2_with_one_line():
    for args in ((), ("run",), ("frob",), ("run", "p.yaml", "--bogus")):
        r = camkit_cmd(*args)
        assert r.returncode == 2
        assert len(r.stderr.splitlines()) == 1 and "error:" in r.stderr and "--help" in r.stderr


def test_missing_pipeline_file(tmp_path):
    r = camkit_cmd("run", "nope.yaml", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr == "camkit: error: nope.yaml: pipeline file not found\n"
    assert r.stdout == ""


def test_invalid_pipeline(tmp_path):
    bad = DATA / "bad" / "pipeline_lead_90.yaml"
    r = camkit_cmd("run", bad)
    assert r.returncode == 2
    assert r.stderr == (f"camkit: error: {bad}:6, key 'operation.lead': 90 is out of range; "
                        "allowed: [0, 90)\n")


# ---------------------------------------------------------------- in-process, fake pipeline
@pytest.fixture
def fake_pipeline(monkeypatch):
    mod = types.ModuleType("camkit.pipeline")
    calls = []

    def run(pipeline, out_dir=None, progress=True):
        calls.append((pipeline, out_dir, progress))
        return mod.behaviour(pipeline, out_dir)

    mod.run = run
    mod.calls = calls
    monkeypatch.setitem(sys.modules, "camkit.pipeline", mod)
    return mod


def test_success_line(fake_pipeline, tmp_path, capsys):
    summary = {"format": "camkit.summary/1",
               "passes": [{"n_cl": 24, "max_gouge": 0.0, "max_deviation": 0.004,
                           "collisions": 0}, {"n_cl": 10, "max_deviation": 0.002}],
               "timings_s": {"total": 0.8}}
    fake_pipeline.behaviour = lambda p, o: types.SimpleNamespace(summary=summary,
                                                                 out_dir=tmp_path / "o")
    code = cli.main(["run", str(DATA / "pipeline_good.yaml"), "--out", str(tmp_path / "o")])
    out = capsys.readouterr()
    assert code == 0 and out.err == ""
    assert out.out == (f"camkit: paper_example: 2 passes, 34 CL points, max deviation 0.004, "
                       f"max gouge 0, 0 collisions -> {tmp_path / 'o'} (0.80 s)\n")
    assert fake_pipeline.calls == [(str(DATA / "pipeline_good.yaml"), str(tmp_path / "o"),
                                    True)]
    assert cli.main(["run", str(DATA / "pipeline_good.yaml"), "--quiet"]) == 0
    assert fake_pipeline.calls[-1][2] is False and capsys.readouterr().out == ""


def test_camkit_error_exit_code(fake_pipeline, capsys):
    def fail(p, o):
        raise InfeasibleError("pass 0 at v=0.3: no gouge-free lead up to max_lead 60")
    fake_pipeline.behaviour = fail
    assert cli.main(["run", str(DATA / "pipeline_good.yaml")]) == 3
    assert capsys.readouterr().err == \
        "camkit: error: pass 0 at v=0.3: no gouge-free lead up to max_lead 60\n"


def test_keyboard_interrupt(fake_pipeline, capsys):
    def interrupt(p, o):
        raise KeyboardInterrupt
    fake_pipeline.behaviour = interrupt
    assert cli.main(["run", str(DATA / "pipeline_good.yaml")]) == 130
    assert capsys.readouterr().err == "camkit: interrupted\n"


def test_internal_error_writes_log(fake_pipeline, tmp_path, capsys):
    def bug(p, o):
        raise ZeroDivisionError("float division\nby zero")
    fake_pipeline.behaviour = bug
    out = tmp_path / "o"
    assert cli.main(["run", str(DATA / "pipeline_good.yaml"), "--out", str(out)]) == 4
    err = capsys.readouterr().err
    log = out / cli.ERROR_LOG_NAME
    assert err == (f"camkit: internal error: ZeroDivisionError: float division by zero "
                   f"(traceback in {log})\n")
    assert "Traceback" in log.read_text() and "ZeroDivisionError" in log.read_text()


# ---------------------------------------------------------------- progress
class FakeTTY(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_tty_rate_limited():
    s, clock = FakeTTY(True), Clock()
    with Progress(100, "CC points", stream=s, clock=clock) as bar:
        for _ in range(100):
            clock.t += 0.01  # 1 s in all -> about 10 redraws
            bar.update()
    text = s.getvalue()
    assert 9 <= text.count("\r") - 1 <= 11 and text.endswith("\n")
    assert "CC points: 100/100 (100%) in 1.00 s" in text.splitlines()[-1]


def test_progress_not_tty():
    s, clock = FakeTTY(False), Clock()
    with Progress(3, "quick", stream=s, clock=clock) as bar:
        bar.update(3)
        clock.t = 0.5
    assert s.getvalue() == ""
    with Progress(None, "slow", stream=s, clock=clock) as bar:
        bar.update(2)
        clock.t = 2.0
    assert s.getvalue() == "slow: 2 in 1.50 s\n"


def test_progress_disabled_and_error():
    s, clock = FakeTTY(True), Clock()
    with Progress(5, "off", enabled=False, stream=s, clock=clock) as bar:
        bar.update()
    assert s.getvalue() == ""
    with pytest.raises(RuntimeError):
        with Progress(5, "fails", stream=s, clock=clock) as bar:
            bar.update()
            raise RuntimeError
    assert s.getvalue().endswith("\n") and s.getvalue().count("\n") == 1
