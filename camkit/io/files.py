"""Reading the files people give camkit: one place for the checks every input shares."""
from __future__ import annotations

from pathlib import Path

from camkit.errors import InputError

__all__ = ["read_user_text"]


def read_user_text(path, kind, max_bytes):
    """The text of a user-supplied file, or a one-line :class:`InputError`.

    Parameters
    ----------
    path : str or os.PathLike
    kind : str
        What the file should be, for messages (``"pipeline"``, ``"surface"`` ...).
    max_bytes : int
        Larger files are refused before they are read.

    Returns
    -------
    str
        The decoded text (UTF-8, a byte-order mark dropped).

    Raises
    ------
    InputError
        The file is missing, a directory, too large, unreadable or not UTF-8 text.
    """
    path = Path(path)
    src = str(path)
    try:
        if path.is_dir():
            raise InputError(f"is a directory, expected a {kind} file", source=src)
        size = path.stat().st_size
        if size > max_bytes:
            raise InputError(f"file is {size} bytes; {kind} files are limited to {max_bytes} "
                             f"bytes", source=src)
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{kind} file not found", source=src) from None
    except OSError as e:
        raise InputError(f"cannot read {kind} file: {e.strerror}", source=src) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError("not a UTF-8 text file (binary?)", source=src,
                         line=raw[:e.start].count(b"\n") + 1) from None
