"""Atomic writes and the all-or-nothing output directory."""
import os
from pathlib import Path

import pytest

from camkit.errors import InputError
from camkit.io.atomic import (
    TMP_DIR_MARK,
    atomic_output_dir,
    atomic_write_bytes,
    atomic_write_text,
    safe_output_path,
)


def leftovers(directory: Path):
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


def test_write_text_and_bytes(tmp_path):
    p = tmp_path / "a.txt"
    assert atomic_write_text(p, "one\nzwei ü\n") == p
    assert p.read_bytes() == "one\nzwei ü\n".encode()
    atomic_write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    assert leftovers(tmp_path) == []
    mask = os.umask(0)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask


def test_write_failure_keeps_old_file(tmp_path, monkeypatch):
    p = tmp_path / "a.txt"
    p.write_text("old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(p, "new")
    assert p.read_text() == "old" and leftovers(tmp_path) == []


def test_output_dir_success_replaces_file_by_file(tmp_path):
    final = tmp_path / "out" / "run"
    final.mkdir(parents=True)
    (final / "keep.txt").write_text("from an earlier run")
    (final / "motion.json").write_text("old")
    with atomic_output_dir(final) as tmp:
        assert tmp.parent == final.parent and tmp.name.startswith(f".run{TMP_DIR_MARK}")
        (tmp / "motion.json").write_text("new")
        (tmp / "plots").mkdir()
        (tmp / "plots" / "p0.txt").write_text("plot")
        assert (final / "motion.json").read_text() == "old"  # nothing published yet
    assert (final / "motion.json").read_text() == "new"
    assert (final / "plots" / "p0.txt").read_text() == "plot"
    assert (final / "keep.txt").read_text() == "from an earlier run"
    assert not tmp.exists() and leftovers(final.parent) == []


def test_output_dir_created_on_success_only(tmp_path):
    final = tmp_path / "new" / "run"
    with pytest.raises(RuntimeError):
        with atomic_output_dir(final) as tmp:
            (tmp / "a").write_text("x")
            raise RuntimeError("pipeline failed")
    assert not final.exists() and leftovers(final.parent) == []
    with atomic_output_dir(final) as tmp:
        (tmp / "a").write_text("x")
    assert (final / "a").read_text() == "x"


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_output_dir_failure_leaves_final_untouched(tmp_path, exc):
    final = tmp_path / "run"
    final.mkdir()
    (final / "toolpath.apt").write_text("old")
    with pytest.raises(exc):
        with atomic_output_dir(final) as tmp:
            (tmp / "toolpath.apt").write_text("half")
            raise exc()
    assert (final / "toolpath.apt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_output_dir_that_is_a_file(tmp_path):
    (tmp_path / "run").write_text("")
    with pytest.raises(InputError, match="not a directory"):
        with atomic_output_dir(tmp_path / "run"):
            pass


def test_output_file_over_existing_directory_publishes_nothing(tmp_path):
    final = tmp_path / "run"
    (final / "b").mkdir(parents=True)
    with pytest.raises(InputError, match="cannot replace a directory"):
        with atomic_output_dir(final) as tmp:
            (tmp / "a").write_text("x")
            (tmp / "b").write_text("x")
    assert not (final / "a").exists() and leftovers(tmp_path) == []


def test_safe_output_path(tmp_path):
    assert safe_output_path(tmp_path, "motion.json") == tmp_path / "motion.json"
    assert safe_output_path(tmp_path, "plots/p.svg") == tmp_path / "plots" / "p.svg"
    for bad in ["/etc/passwd", "../x", "a/../../x", "..", "", "C:\\x", "\\\\server\\x",
                "a\\..\\..\\x"]:
        with pytest.raises(InputError):
            safe_output_path(tmp_path, bad)


def test_safe_output_path_symlink_escape(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "link").symlink_to(tmp_path)
    with pytest.raises(InputError, match="escapes"):
        safe_output_path(tmp_path / "out", "link/x")
