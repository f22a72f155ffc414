"""APT CLDATA: write/read round trip within the printed precision; parsing edge cases."""
import numpy as np
import pytest

from camkit.errors import InputError
from camkit.post.apt import AXIS_DECIMALS, COORD_DECIMALS, format_goto, read_apt, write_apt

COORD_TOL = 0.5 * 10.0 ** -COORD_DECIMALS * (1 + 1e-9)
AXIS_TOL = 0.5 * 10.0 ** -AXIS_DECIMALS * 4


def random_passes(rng, sizes):
    out = []
    for m in sizes:
        tips = rng.normal(scale=50.0, size=(m, 3))
        axes = rng.normal(size=(m, 3)) * rng.uniform(0.5, 3.0)  # not unit on purpose
        out.append((tips, axes))
    return out


def test_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    passes = random_passes(rng, [5, 1, 12])
    p = tmp_path / "toolpath.apt"
    write_apt(p, "paper_example", "mm", 0.6, passes, feedrate=1000, rapid_clearance=5.0)
    prog = read_apt(p)
    assert prog.partno == "paper_example" and prog.units == "mm"
    assert prog.cutter_diameter == 0.6
    assert len(prog.passes) == 3
    for (tips, axes), (rt, ra) in zip(passes, prog.pass_arrays(), strict=False):
        unit = axes / np.linalg.norm(axes, axis=1)[:, None]
        assert rt.shape == tips.shape
        assert np.max(np.abs(rt - tips)) <= COORD_TOL
        assert np.max(np.abs(ra - unit)) <= AXIS_TOL
    rapids = [m for m in prog.moves if m.rapid]
    assert len(rapids) == 6 and len(prog.moves) == 6 + 18
    approach, retract = prog.moves[0], prog.moves[6]
    unit0 = passes[0][1][0] / np.linalg.norm(passes[0][1][0])
    assert approach.rapid and np.allclose(approach.tip, passes[0][0][0] + 5.0 * unit0,
                                          atol=2 * COORD_TOL)
    assert retract.rapid and prog.moves[1].feedrate == 1000.0


def test_layout(tmp_path):
    p = tmp_path / "t.apt"
    write_apt(p, "part  with\nnewline $x", "inch", 0.25, [(np.zeros((2, 3)),
              np.tile([0.0, 0.0, 2.0], (2, 1)))], feedrate=40.5, rapid_clearance=0.2)
    lines = p.read_text().splitlines()
    assert lines == [
        "PARTNO/part with newline _x", "UNITS/INCHES", "MULTAX/ON", "CUTTER/0.25",
        "RAPID", "GOTO/0.000000,0.000000,0.200000,0.000000000,0.000000000,1.000000000",
        "FEDRAT/40.5",
        "GOTO/0.000000,0.000000,0.000000,0.000000000,0.000000000,1.000000000",
        "GOTO/0.000000,0.000000,0.000000,0.000000000,0.000000000,1.000000000",
        "RAPID", "GOTO/0.000000,0.000000,0.200000,0.000000000,0.000000000,1.000000000",
        "FINI"]
    assert read_apt(p).units == "inch"


def test_no_negative_zero():
    assert format_goto([-1e-9, 0.0, -0.0], [-1e-12, 0, 1]) == \
        "GOTO/0.000000,0.000000,0.000000,0.000000000,0.000000000,1.000000000"


def test_write_refuses_bad_input(tmp_path):
    p = tmp_path / "t.apt"
    good = (np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))
    with pytest.raises(ValueError, match="zero tool axis"):
        write_apt(p, "x", "mm", 1.0, [(np.zeros((1, 3)), np.zeros((1, 3)))], 100, 1)
    with pytest.raises(ValueError, match="shape"):
        write_apt(p, "x", "mm", 1.0, [(np.zeros((2, 3)), np.ones((1, 3)))], 100, 1)
    with pytest.raises(ValueError, match="finite"):
        write_apt(p, "x", "mm", 1.0, [(np.full((1, 3), np.nan), good[1])], 100, 1)
    with pytest.raises(ValueError, match="feedrate"):
        write_apt(p, "x", "mm", 1.0, [good], 0, 1)
    with pytest.raises(ValueError, match="units"):
        write_apt(p, "x", "cm", 1.0, [good], 100, 1)
    assert not p.exists()


def test_tolerant_parsing(tmp_path):
    p = tmp_path / "t.apt"
    p.write_text("\ufeff$$ header comment\n"
                 "partno / My Part\n"
                 "  units/mm  \n"
                 "cutter/6.0, 0.0\n"
                 "Rapid\n"
                 "goto / 1, 2, 3 $$ three-axis rapid\n"
                 "FEDRAT/500,MMPM\n"
                 "GOTO/1.0,2.0,$\n"
                 "  0.0, 0, 0, $ $$ comment on a continued line\n"
                 "2\n"
                 "\n"
                 "COOLNT/ON\n"
                 "SPINDL/1200,CLW\n"
                 "GOTO/1.5,2,0,0,3,4\n"
                 "RAPID\n"
                 "GOTO/1.5,2,10\n"
                 "FINI\n"
                 "GOTO/garbage after FINI is ignored\n")
    prog = read_apt(p)
    assert prog.partno == "My Part" and prog.units == "mm" and prog.cutter_diameter == 6.0
    assert [m.rapid for m in prog.moves] == [True, False, False, True]
    assert [m.line for m in prog.moves] == [6, 8, 14, 16]
    assert np.allclose(prog.moves[0].axis, [0, 0, 1])
    assert np.allclose(prog.moves[1].tip, [1, 2, 0]) and np.allclose(prog.moves[1].axis,
                                                                   [0, 0, 1])
    assert np.allclose(prog.moves[2].axis, [0, 0.6, 0.8])
    assert prog.moves[2].feedrate == 500.0
    assert len(prog.passes) == 1 and len(prog.passes[0]) == 2


def test_empty_program(tmp_path):
    p = tmp_path / "t.apt"
    write_apt(p, "empty", "mm", 1.0, [], 100, 1)
    prog = read_apt(p)
    assert prog.moves == () and prog.passes == () and prog.pass_arrays() == []


@pytest.mark.parametrize("record, expect", [
    ("GOTO/1,2", "GOTO needs 3 (x,y,z) or 6 (x,y,z,i,j,k) numbers, got 2"),
    ("GOTO/1,2,3,4", "got 4"),
    ("GOTO/1,2,3,0,0,1,7", "got 7"),
    ("GOTO/1,2,x", "GOTO: 'x' is not a number"),
    ("GOTO/1,,3", "GOTO: '' is not a number"),
    ("GOTO/1,2,nan", "not a finite number"),
    ("GOTO/1,2,3,0,0,0", "tool axis (i,j,k) is the zero vector"),
    ("GOTO", "GOTO without coordinates"),
    ("GOTO/", "GOTO without coordinates"),
])
def test_bad_goto(tmp_path, record, expect):
    p = tmp_path / "bad.apt"
    p.write_text(f"PARTNO/x\nUNITS/MM\n{record}\nFINI\n")
    with pytest.raises(InputError) as info:
        read_apt(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}:3: ") and "\n" not in msg
    assert expect in msg


def test_bad_goto_on_continued_record_names_first_line(tmp_path):
    p = tmp_path / "bad.apt"
    p.write_text("UNITS/MM\nGOTO/1,2,$\n3,0,$\n0,0\n")
    with pytest.raises(InputError, match=r"bad.apt:2: .*zero vector"):
        read_apt(p)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match="APT file not found"):
        read_apt(tmp_path / "none.apt")
    p = tmp_path / "b.apt"
    p.write_bytes(b"PARTNO/x\n\xff\xfe\n")
    with pytest.raises(InputError, match=r"b.apt:2: not a UTF-8"):
        read_apt(p)
