"""Atomic file output: a run either replaces its outputs completely or not at all.

- :func:`atomic_write_text` / :func:`atomic_write_bytes` write one file through a
  temporary sibling that is fsynced and then renamed over the target with
  :func:`os.replace` (atomic on POSIX and Windows for paths on one file system).
- :func:`atomic_output_dir` gives a run a temporary sibling directory
  ``.{final}.tmp-XXXX`` to write all its outputs into. On success each file is fsynced
  and moved into the final directory with :func:`os.replace`, one by one: every file is
  replaced atomically, files of an earlier run that this run does not produce stay.
  On any exception (including :class:`KeyboardInterrupt`) the temporary directory is
  deleted and the final directory is left untouched.
- :func:`safe_output_path` refuses output names that would escape the output directory.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path, PurePosixPath, PureWindowsPath

from camkit import interrupt
from camkit.errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_output_dir",
           "safe_output_path", "TMP_DIR_MARK"]

#: Infix of temporary output directories: ``.{final_name}.tmp-XXXX``.
TMP_DIR_MARK = ".tmp-"
#: Permission bits of a new file before the umask (what ``open(path, "w")`` uses).
_DEFAULT_FILE_MODE = 0o666


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def _fsync_dir(path: Path) -> None:
    """Flush a directory entry to disk (best effort; not supported on Windows)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically.

    The bytes go to a temporary file in the same directory, which is fsynced and then
    renamed over ``path``; readers see either the old or the new file, never a part.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its directory must exist.
    data : bytes

    Returns
    -------
    Path
        The target path.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _DEFAULT_FILE_MODE & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(parent)
    return path


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (no newline translation).

    Parameters
    ----------
    path : str or os.PathLike
    text : str
    encoding : str, optional

    Returns
    -------
    Path
    """
    return atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def atomic_output_dir(final_dir):
    """Stage a run's outputs in a temporary sibling directory, publish them on success.

    Parameters
    ----------
    final_dir : str or os.PathLike
        The output directory. Its parent is created if needed; it is created itself
        only when the run succeeds.

    Yields
    ------
    Path
        The temporary directory ``{parent}/.{name}.tmp-XXXX``; write every output there
        (subdirectories are allowed).

    Raises
    ------
    InputError
        If ``final_dir`` exists and is not a directory.
    """
    final_dir = Path(final_dir)
    if final_dir.exists() and not final_dir.is_dir():
        raise InputError("output path exists and is not a directory", source=str(final_dir))
    parent = final_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final_dir.name}{TMP_DIR_MARK}", dir=parent))
    try:
        yield tmp
        interrupt.raise_if_requested()
        with interrupt.shielded():  # all files or none: no stop in the middle
            _publish(tmp, final_dir)
            interrupt.disarm()      # published: the run is complete
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _publish(tmp: Path, final_dir: Path) -> None:
    """Move every file under ``tmp`` to the same relative place under ``final_dir``."""
    files = sorted(p for p in tmp.rglob("*") if p.is_file() or p.is_symlink())
    for src in files:
        if not src.is_symlink():
            _fsync_file(src)
    pairs = [(src, final_dir / src.relative_to(tmp)) for src in files]
    for _, dst in pairs:  # check everything before the first move
        if dst.is_dir() and not dst.is_symlink():
            raise InputError("cannot replace a directory with an output file",
                             source=str(dst))
    final_dir.mkdir(parents=True, exist_ok=True)
    touched = {final_dir}
    for src, dst in pairs:
        if dst.parent not in touched:
            dst.parent.mkdir(parents=True, exist_ok=True)
            touched.add(dst.parent)
        os.replace(src, dst)
    for d in touched:
        _fsync_dir(d)
    _fsync_dir(final_dir.parent)


def safe_output_path(out_dir, name) -> Path:
    """``out_dir / name``, refusing names that escape ``out_dir``.

    Parameters
    ----------
    out_dir : str or os.PathLike
    name : str or os.PathLike
        A relative file name, optionally with subdirectories (``"plots/pass_0.svg"``).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        For an empty or absolute name, a drive, or a ``..`` component.
    """
    text = os.fspath(name)
    if not text or text.strip() != text or "\x00" in text:
        raise InputError(f"invalid output file name {text!r}", key="output")
    posix, win = PurePosixPath(text), PureWindowsPath(text)
    if posix.is_absolute() or win.is_absolute() or win.drive or win.root:
        raise InputError(f"output file name {text!r} must be relative to the output "
                         "directory", key="output")
    if ".." in posix.parts or ".." in win.parts:
        raise InputError(f"output file name {text!r} may not contain '..'", key="output")
    base = Path(out_dir)
    out = base / text
    try:
        out.resolve().relative_to(base.resolve())
    except ValueError:
        raise InputError(f"output file name {text!r} escapes the output directory "
                         f"{str(base)!r}", key="output") from None
    return out
