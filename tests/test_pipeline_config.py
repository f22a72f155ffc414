"""Pipeline YAML loading: a good file parses; every bad class gives a one-line error
naming the file, the line and the key (expectations in each bad file's first line)."""
from pathlib import Path

import pytest

from camkit.errors import InputError
from camkit.io.pipeline_config import (
    MAX_PIPELINE_BYTES,
    CutterSpec,
    OperationSpec,
    OutputSpec,
    PipelineConfig,
    load_pipeline,
    pipeline_from_dict,
)

DATA = Path(__file__).parent / "data"
BAD = sorted((DATA / "bad").glob("pipeline_*.yaml"))
EXPECT = "# expect: "


def expected(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith(EXPECT), f"{path.name} lacks an '{EXPECT}' first line"
    return first[len(EXPECT):]


def test_good_pipeline_parses():
    cfg = load_pipeline(DATA / "pipeline_good.yaml")
    assert isinstance(cfg, PipelineConfig)
    assert cfg.name == "paper_example" and cfg.units == "mm"
    assert cfg.surface == (DATA / "pipeline_surface.json").resolve() and cfg.patch is None
    assert cfg.cutter == CutterSpec(type="flat_end", radius=0.3, length=3.0)
    op = cfg.operation
    assert op.passes == (0.3, 0.5, 7.0) and all(type(p) is float for p in op.passes)
    assert (op.strategy, op.direction, op.tool_side) == ("isoparametric", "v", "auto")
    assert (op.lead, op.tilt, op.max_lead) == (5.0, 0.0, 60.0) and type(op.lead) is float
    assert (op.cc_tolerance, op.tolerance, op.gouge_tolerance) == (0.05, 0.01, 0.001)
    assert cfg.output.dir == (DATA.parent / "out" / "paper_example").resolve()
    assert cfg.source == DATA / "pipeline_good.yaml"


def test_defaults_and_frozen():
    cfg = pipeline_from_dict({"surface": "pipeline_surface.json",
                              "cutter": {"radius": 1, "length": 4},
                              "operation": {"passes": 0.25}}, base_dir=DATA)
    assert cfg.operation == OperationSpec(passes=(0.25,))
    assert cfg.output == OutputSpec(dir=DATA.resolve() / "out" / "pipeline")
    assert cfg.name == "pipeline" and cfg.units == "mm"
    with pytest.raises(AttributeError):
        cfg.name = "x"
    with pytest.raises(AttributeError):
        cfg.operation.lead = 3.0


def test_all_keys_and_patch(tmp_path):
    (tmp_path / "model.json").write_text("{}")
    p = tmp_path / "all.yaml"
    p.write_text("""
name: every key
units: inch
surface: model.json#body_upper_0
cutter: {type: flat_end, radius: 0.125, length: 1}
operation:
  strategy: isoparametric
  direction: u
  passes: [0.1, 0.2]
  cc_tolerance: 1e-3
  tolerance: 2.0E-3
  gouge_tolerance: 0.002
  lead: 0
  tilt: -10
  max_lead: 0
  max_tilt: 10
  lead_step: 0.5
  tilt_step: 2
  tool_side: -normal
  orientation: curvature
  max_iterations: 3
  samples_per_segment: 4
  on_infeasible: skip
  end_condition: natural
output: {dir: results, report: true, feedrate: 2.5e2, rapid_clearance: 0.5}
""")
    cfg = load_pipeline(p)
    assert cfg.surface == tmp_path / "model.json" and cfg.patch == "body_upper_0"
    op = cfg.operation
    assert op.cc_tolerance == 1e-3 and op.tolerance == 2e-3 and op.gouge_tolerance == 2e-3
    assert (op.direction, op.tool_side, op.orientation) == ("u", "-normal", "curvature")
    assert (op.tilt, op.max_tilt, op.max_lead) == (-10.0, 10.0, 0.0)
    assert (op.max_iterations, op.samples_per_segment) == (3, 4)
    assert (op.on_infeasible, op.end_condition) == ("skip", "natural")
    assert cfg.output == OutputSpec(dir=tmp_path / "results", report=True, feedrate=250.0,
                                    rapid_clearance=0.5)
    assert cfg.units == "inch"


def test_out_dir_override_is_relative_to_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = load_pipeline(DATA / "pipeline_good.yaml", out_dir="elsewhere/run1")
    assert cfg.output.dir == tmp_path / "elsewhere" / "run1"


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_pipeline(path):
    with pytest.raises(InputError) as info:
        load_pipeline(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert expected(path) in msg
    assert msg.startswith(str(path))
    assert info.value.exit_code == 2


def test_bad_files_cover_every_class():
    assert len(BAD) >= 40


def test_surface_not_found_names_resolved_path():
    path = DATA / "bad" / "pipeline_surface_not_found.yaml"
    with pytest.raises(InputError) as info:
        load_pipeline(path)
    assert str((DATA / "nope.json").resolve()) in str(info.value)
    assert info.value.line == 2 and info.value.key == "surface"


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="pipeline file not found"):
        load_pipeline(tmp_path / "nope.yaml")


def test_too_large(tmp_path):
    p = tmp_path / "big.yaml"
    p.write_text("# " + "x" * MAX_PIPELINE_BYTES + "\n")
    with pytest.raises(InputError, match="limited to"):
        load_pipeline(p)


def test_not_utf8(tmp_path):
    p = tmp_path / "bin.yaml"
    p.write_bytes(b"name: a\nsurface: \xff\xfe\n")
    with pytest.raises(InputError, match=r"bin.yaml:2: not a UTF-8"):
        load_pipeline(p)


def test_unsafe_tags_refused(tmp_path):
    p = tmp_path / "evil.yaml"
    p.write_text("name: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(InputError, match="evil.yaml:1: not valid YAML"):
        load_pipeline(p)


def test_output_dir_is_a_file(tmp_path):
    (tmp_path / "s.json").write_text("{}")
    (tmp_path / "taken").write_text("")
    p = tmp_path / "p.yaml"
    p.write_text("surface: s.json\ncutter: {radius: 1, length: 2}\noperation: {passes: 0.5}\n"
                 "output:\n  dir: taken\n")
    with pytest.raises(InputError, match=r"p.yaml:5, key 'output.dir': .*not a directory"):
        load_pipeline(p)


def test_dict_errors_have_no_line():
    with pytest.raises(InputError) as info:
        pipeline_from_dict({"surface": "pipeline_surface.json", "cutter": {"radius": 1},
                            "operation": {"passes": [0.5]}}, source="cfg", base_dir=DATA)
    assert str(info.value) == "cfg, key 'cutter.length': required key is missing"


def test_alias_bomb_and_recursive_alias(tmp_path):
    bomb = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    bomb += [f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]"
             for p, c in zip("abcdefg", "bcdefgh", strict=False)]
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(bomb) + "\n")
    with pytest.raises(InputError, match="bomb.yaml:1, key 'a': unknown key"):
        load_pipeline(p)
    p.write_text("surface: &s [*s]\n")
    with pytest.raises(InputError, match="key 'surface'"):
        load_pipeline(p)
