"""camkit.io.surface_file: loading, patch selection and one-line validation errors."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from camkit.errors import InputError
from camkit.geometry.surface import Surface
from camkit.io import surface_file
from camkit.io.surface_file import load_model, load_surface, surface_from_dict

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
BAD = Path(__file__).resolve().parent / "data" / "bad"

# bad file -> substring the message must contain (besides the file name)
EXPECT = {
    "surface_not_json.json": "not valid JSON",
    "surface_not_yaml.yaml": "not valid YAML",
    "surface_top_list.json": "top level must be a mapping",
    "surface_missing_degree.json": "missing required key(s): degree",
    "surface_missing_knots.json": "missing required key(s) for type 'bspline': knots_v",
    "surface_unknown_key.json": "did you mean 'knots_u'",
    "surface_unknown_type.json": "unknown surface type 'nurb'",
    "surface_bad_degree.json": "degree must be two positive integers",
    "surface_ragged.json": "ragged control net: row 1",
    "surface_point_not_3.json": "control_points[0][1] must be [x, y, z]",
    "surface_not_number.json": "expected a number at control_points[0][1][1]",
    "surface_nan.json": "non-finite value nan",
    "surface_inf.yaml": "non-finite value inf",
    "surface_bezier_size.json": "needs a 3 x 3 control net",
    "surface_weights_shape.json": "weights must have shape 3 x 2",
    "surface_weights_zero.json": "weights must be > 0",
    "surface_weights_negative.json": "weights[1][0] = -0.5",
    "surface_weights_nan.json": "weights: non-finite value inf",
    "surface_knots_length.json": "knot vector has length 5, expected 6",
    "surface_knots_decreasing.json": "must be non-decreasing",
    "surface_knots_not_list.json": "must be a list of 6 numbers",
    "surface_not_clamped.json": "must be clamped",
    "surface_multiplicity.json": "multiplicity 3, more than the degree 2",
    "surface_zero_domain.json": "zero-length parameter domain",
    "surface_units.json": "unknown units 'cm'",
    "surface_multi_patch.json": "alpha, beta",
    "surface_no_area.json": "the patch has no area",
}
KEYS = {
    "surface_unknown_key.json": "knot_u", "surface_units.json": "units",
    "surface_weights_zero.json": "weights", "surface_knots_decreasing.json": "knots_u",
    "surface_zero_domain.json": "knots_v", "surface_ragged.json": "control_points",
}


def test_every_bad_file_has_an_expectation():
    assert sorted(p.name for p in BAD.glob("surface_*")) == sorted(EXPECT)


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_bad_file_message(name):
    with pytest.raises(InputError) as ei:
        load_surface(BAD / name)
    msg = str(ei.value)
    assert "\n" not in msg
    assert name in msg
    assert EXPECT[name] in msg
    if name in KEYS:
        assert f"key '{KEYS[name]}'" in msg
    if name in ("surface_not_json.json", "surface_not_yaml.yaml"):
        assert "line 3" in msg


def test_paper_and_teapot_load():
    s = load_surface(DATA / "paper_example.json")
    assert isinstance(s, Surface) and s.degree == (5, 4) and s.kind == "bezier"
    assert s.control_points.shape == (6, 5, 3) and not s.is_rational
    assert s.domain == ((0.0, 1.0), (0.0, 1.0)) and s.units == "mm"
    pats = load_model(DATA / "utah_teapot.json")
    assert len(pats) == 32 and all(p.degree == (3, 3) for p in pats)
    assert pats[0].units == "inch"            # "in" in the file, inherited by the patch
    with pytest.raises(InputError, match="rim_0, rim_1"):
        load_surface(DATA / "utah_teapot.json")
    sp = load_surface(f"{DATA / 'utah_teapot.json'}#spout_2")
    assert sp.name == "spout_2"
    assert load_surface(DATA / "utah_teapot.json", patch=4).name == "body_upper_0"
    with pytest.raises(InputError, match="no patch named 'spuot_2' \\(did you mean 'spout_2'"):
        load_surface(DATA / "utah_teapot.json", patch="spuot_2")
    assert len(load_model(DATA / "paper_example.json")) == 1


def test_yaml_and_dict_and_size_limit(tmp_path, monkeypatch):
    d = json.loads((DATA / "paper_example.json").read_text())
    import yaml
    f = tmp_path / "p.yml"
    f.write_text(yaml.safe_dump(d))
    a, b = load_surface(f), load_surface(d)
    np.testing.assert_array_equal(a.control_points, b.control_points)
    f2 = tmp_path / "evil.yaml"
    f2.write_text("!!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_surface(f2)
    monkeypatch.setattr(surface_file, "MAX_FILE_BYTES", 100)
    with pytest.raises(InputError, match="surface files are limited to 100 bytes"):
        load_surface(DATA / "paper_example.json")
    with pytest.raises(InputError, match="file not found"):
        load_surface(tmp_path / "nope.json")
    with pytest.raises(InputError, match="unsupported file extension"):
        load_surface(tmp_path / "x.txt")


def test_bspline_with_weights_is_rational():
    d = {"type": "bspline", "degree": [1, 1], "control_points": [[[0, 0, 0], [0, 1, 0]],
         [[1, 0, 0], [1, 1, 0]]], "weights": [[1, 2], [1, 1]], "knots_u": [0, 0, 1, 1],
         "knots_v": [0, 0, 1, 1]}
    s = surface_from_dict(d)
    assert s.kind == "bspline" and s.is_rational
    e = surface_from_dict({**d, "weights": [[1, 1], [1, 1]]}).evaluate(0.5, 0.5)
    assert not np.allclose(s.evaluate(0.5, 0.5), e)


# --- property test ----------------------------------------------------------------------
@st.composite
def nets(draw):
    p, q = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    nu, nv = draw(st.integers(p + 1, p + 5)), draw(st.integers(q + 1, q + 5))
    finite = st.floats(-100, 100, allow_nan=False)

    def knots(deg, n):
        inner = sorted(draw(st.lists(st.floats(0.01, 0.99), min_size=n - deg - 1,
                                     max_size=n - deg - 1)))
        a, b = draw(st.floats(-10, 10)), draw(st.floats(0.1, 10))
        # cap interior multiplicities at the degree by dropping to the next float
        out = []
        for x in sorted(a + b * x for x in inner):
            while out.count(x) >= deg:
                x = np.nextafter(x, np.inf)
            out.append(float(x))
        return [a] * (deg + 1) + out + [a + b] * (deg + 1)

    cp = [[[draw(finite) for _ in range(3)] for _ in range(nv)] for _ in range(nu)]
    w = [[draw(st.floats(0.01, 100)) for _ in range(nv)] for _ in range(nu)]
    return {"type": "nurbs", "degree": [p, q], "control_points": cp, "weights": w,
            "knots_u": knots(p, nu), "knots_v": knots(q, nv)}


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(nets(), st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1,
                        max_size=20))
def test_random_nets_evaluate_inside_hull_box(data, params):
    try:
        s = surface_from_dict(data)
    except InputError as e:  # a net collapsed to a point or a curve is refused, rightly
        assert "no area" in str(e)
        assume(False)
    (u0, u1), (v0, v1) = s.domain
    t = np.array(params)
    u, v = u0 + t[:, 0] * (u1 - u0), v0 + t[:, 1] * (v1 - v0)
    P = s.evaluate(u, v)
    assert np.all(np.isfinite(P))
    cp = np.asarray(data["control_points"]).reshape(-1, 3)
    slack = 1e-9 * (1 + np.abs(cp).max())
    assert np.all(P >= cp.min(axis=0) - slack) and np.all(P <= cp.max(axis=0) + slack)
    g = s.evaluate_grid(u, v, order=1)
    assert np.all(np.isfinite(g.su)) and np.all(np.isfinite(g.sv))
