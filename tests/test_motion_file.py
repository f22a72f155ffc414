"""motion.json: bitwise round trip of random motions; one-line errors for bad files."""
import copy
import json
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camkit.errors import InputError
from camkit.io.motion_file import FORMAT, CutterLocation, PassRecord, read_motion, write_motion
from camkit.io.pipeline_config import CutterSpec
from camkit.motion.rational_motion import RationalMotion

CUTTER = CutterSpec(radius=0.3, length=3.0)


def random_pass(rng, n_seg=3, degree=3, direction="v", at=0.3):
    knots = np.cumsum(rng.uniform(0.01, 1.0, size=n_seg + 1)) - 0.5
    motion = RationalMotion(knots, rng.normal(size=(n_seg, degree + 1, 8)) * 10.0 ** rng.
                            integers(-8, 8, size=(n_seg, degree + 1, 8)))
    cl = tuple(CutterLocation(tip=rng.normal(size=3), axis=rng.normal(size=3),
                              cc=rng.normal(size=3), cc_uv=rng.uniform(size=2),
                              lead_deg=float(rng.uniform(0, 60)),
                              tilt_deg=float(rng.uniform(-30, 30)))
               for _ in range(n_seg + 1))
    return PassRecord(direction=direction, at=at, motion=motion, cl=cl)


def bits(a):
    return np.asarray(a, dtype=float).tobytes()


def assert_same(a: PassRecord, b: PassRecord):
    assert (a.direction, struct.pack("d", a.at)) == (b.direction, struct.pack("d", b.at))
    assert bits(a.motion.knots) == bits(b.motion.knots)
    assert bits(a.motion.control) == bits(b.motion.control)
    assert len(a.cl) == len(b.cl)
    for x, y in zip(a.cl, b.cl, strict=False):
        for name in ("tip", "axis", "cc", "cc_uv", "lead_deg", "tilt_deg"):
            assert bits(getattr(x, name)) == bits(getattr(y, name)), name


def test_round_trip_is_bitwise(tmp_path):
    rng = np.random.default_rng(5)
    passes = [random_pass(rng, 4, 3, "v", 0.3), random_pass(rng, 1, 2, "u", -0.0),
              random_pass(rng, 7, 5, "v", 1 / 3)]
    p = tmp_path / "motion.json"
    write_motion(p, passes, CUTTER, "mm")
    f = read_motion(p)
    assert f.units == "mm" and f.cutter == CUTTER and len(f.passes) == 3
    for a, b in zip(passes, f.passes, strict=False):
        assert_same(a, b)
    text = p.read_text()
    write_motion(p, f.passes, f.cutter, f.units)
    assert p.read_text() == text  # deterministic
    doc = json.loads(text)
    assert list(doc) == ["format", "units", "cutter", "passes"] and doc["format"] == FORMAT
    assert list(doc["passes"][0]) == ["direction", "at", "knots", "segments", "cl"]


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=30, deadline=None)
@given(st.lists(finite, min_size=16, max_size=16), finite, st.sampled_from(["mm", "inch"]))
def test_round_trip_any_float(tmp_path_factory, values, at, units):
    control = np.array(values).reshape(1, 2, 8)
    motion = RationalMotion(np.array([0.0, 1.0]), control)
    cl = [CutterLocation(values[:3], [0, 0, 1], values[3:6], values[6:8], values[8],
                         values[9])] * 2
    p = tmp_path_factory.mktemp("m") / "motion.json"
    rec = PassRecord("u", at, motion, cl)
    write_motion(p, [rec], CUTTER, units)
    back = read_motion(p)
    assert back.units == units
    assert_same(rec, back.passes[0])


def test_records_are_immutable():
    rec = random_pass(np.random.default_rng(1))
    with pytest.raises(ValueError):
        rec.cl[0].tip[0] = 1.0
    with pytest.raises(AttributeError):
        rec.at = 1.0


def test_write_refuses_bad_data(tmp_path):
    rec = random_pass(np.random.default_rng(2))
    with pytest.raises(ValueError, match="cutter locations"):
        write_motion(tmp_path / "m.json", [PassRecord("v", 0.1, rec.motion, rec.cl[:-1])],
                     CUTTER, "mm")
    with pytest.raises(ValueError, match="finite"):
        write_motion(tmp_path / "m.json", [PassRecord("v", float("nan"), rec.motion, rec.cl)],
                     CUTTER, "mm")
    with pytest.raises(ValueError, match="units"):
        write_motion(tmp_path / "m.json", [rec], CUTTER, "cm")
    assert not (tmp_path / "m.json").exists()


@pytest.fixture(scope="module")
def good_doc(tmp_path_factory):
    p = tmp_path_factory.mktemp("good") / "motion.json"
    write_motion(p, [random_pass(np.random.default_rng(3), n_seg=4)], CUTTER, "mm")
    return json.loads(p.read_text())


def _set(doc, path, value):
    *head, last = path
    for k in head:
        doc = doc[k]
    if value is KeyError:
        del doc[last]
    else:
        doc[last] = value


HUGE = "__1e400__"  # json.loads turns the literal 1e400 into inf
SEG3 = ("passes", 0, "segments", 3, "control_dual_quaternions")
BAD = {
    "format": (("format",), "camkit.motion/2", "key 'format': unsupported format"),
    "no_format": (("format",), KeyError, "key 'format': required key is missing"),
    "units": (("units",), "cm", "key 'units': units 'cm' not allowed"),
    "radius": (("cutter", "radius"), -1, "key 'cutter.radius': must be > 0"),
    "cutter_type": (("cutter", "type"), "ball", "key 'cutter.type'"),
    "passes_type": (("passes",), {}, "key 'passes': expected a list"),
    "direction": (("passes", 0, "direction"), "w", "key 'passes[0].direction'"),
    "at_string": (("passes", 0, "at"), "0.3", "key 'passes[0].at': expected a number"),
    "knots_order": (("passes", 0, "knots", 2), -5.0,
                    "key 'passes[0].knots[2]': knots must be strictly increasing"),
    "segments_count": (("passes", 0, "segments", 3), KeyError,
                       "key 'passes[0].segments': expected a list of 4 segments"),
    "dq_size": (SEG3 + (1,), [1.0] * 7,
                "key 'passes[0].segments[3].control_dual_quaternions[1]': expected a list "
                "of 8 numbers, got 7 items"),
    "dq_not_number": (SEG3 + (1, 4), "x",
                      "key 'passes[0].segments[3].control_dual_quaternions[1][4]': expected "
                      "a number, got a string"),
    "dq_bool": (SEG3 + (0, 0), True, "control_dual_quaternions[0][0]': expected a number"),
    "dq_huge": (SEG3 + (0, 0), HUGE, "control_dual_quaternions[0][0]': must be a finite"),
    "degree": (SEG3, [[0.0] * 8] * 3, "key 'passes[0].segments[3].control_dual_quaternions': "
                                      "segment degree 2 differs"),
    "cl_count": (("passes", 0, "cl", 4), KeyError,
                 "key 'passes[0].cl': expected a list of 5 cutter locations"),
    "cl_tip": (("passes", 0, "cl", 1, "tip"), [0.0, 1.0],
               "key 'passes[0].cl[1].tip': expected a list of 3 numbers, got 2 items"),
    "cl_axis_zero": (("passes", 0, "cl", 2, "axis"), [0.0, 0.0, 0.0],
                     "key 'passes[0].cl[2].axis': tool axis is the zero vector"),
    "cl_lead": (("passes", 0, "cl", 0, "lead_deg"), None,
                "key 'passes[0].cl[0].lead_deg': expected a number, got null"),
    "cl_missing": (("passes", 0, "cl", 0, "cc_uv"), KeyError,
                   "key 'passes[0].cl[0].cc_uv': required key is missing"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_motion_files(tmp_path, good_doc, case):
    path, value, expect = BAD[case]
    doc = copy.deepcopy(good_doc)
    _set(doc, path, value)
    p = tmp_path / "bad_motion.json"
    p.write_text(json.dumps(doc).replace(f'"{HUGE}"', "1e400"))
    with pytest.raises(InputError) as info:
        read_motion(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and "\n" not in msg
    assert expect in msg


@pytest.mark.parametrize("text, expect", [
    ('{"format": "camkit.motion/1",\n "units": mm}', ":2: not valid JSON"),
    ('{"format": NaN}', "not valid JSON: non-finite number NaN"),
    ("[1, 2]", "expected an object, got a list"),
])
def test_unparsable_motion_files(tmp_path, text, expect):
    p = tmp_path / "m.json"
    p.write_text(text)
    with pytest.raises(InputError, match=expect):
        read_motion(p)


def test_missing_motion_file(tmp_path):
    with pytest.raises(InputError, match="motion file not found"):
        read_motion(tmp_path / "nope.json")
