"""One error family for everything a user must fix.

Every error camkit raises on purpose is a :class:`CamkitError`; its ``str`` is one line
that names the file, the key and what is wrong, so the command line can print it as is.
The ``exit_code`` is the process exit status the CLI uses (documented in the README).
"""
from __future__ import annotations

__all__ = ["CamkitError", "InputError", "InfeasibleError", "DegenerateError", "MotionError"]


class CamkitError(Exception):
    """Base class of camkit's deliberate errors."""

    exit_code = 1


class InputError(CamkitError, ValueError):
    """A file, key or argument given by the user is wrong.

    Parameters
    ----------
    message : str
        What is wrong and what is allowed.
    source : str, optional
        The file (or ``"argument"``) the bad value came from.
    key : str, optional
        The key path inside the file, e.g. ``operation.radius``.
    line : int, optional
        1-based line number (YAML inputs).
    """

    exit_code = 2

    def __init__(self, message: str, source: str | None = None, key: str | None = None,
                 line: int | None = None):
        self.message = message
        self.source = source
        self.key = key
        self.line = line
        where = []
        if source:
            where.append(str(source) + (f":{line}" if line else ""))
        if key:
            where.append(f"key '{key}'")
        super().__init__(": ".join([", ".join(where), message]) if where else message)


class InfeasibleError(CamkitError):
    """The geometry cannot be machined safely (no gouge-free, collision-free posture).

    ``at_s``: where a pass is blocked, as the surface parameter along it (None when the
    error is not at one CC point); ``blocked``: the surface parameters of all its CC
    points without a posture, or of its poses that still fail when the verify-and-modify
    loop gives up (None: only ``at_s`` is known); ``escape``: the tool cannot get to or
    from an end of the pass (``blocked`` holds that end). With ``on_infeasible: skip``
    the pass is cut where it can be (:func:`camkit.pipeline._plan_one`).
    """

    exit_code = 3

    def __init__(self, message: str, at_s: float | None = None, blocked=None,
                 escape: bool = False):
        super().__init__(message)
        self.at_s = at_s
        self.blocked = blocked
        self.escape = escape


class DegenerateError(InfeasibleError):
    """A pass on which the cutting direction is undefined (it runs along a pole or a
    collapsed edge, or through a cusp). A whole-surface finish skips such a pass with a
    note (its strip is measured with the passes beside it), whatever ``on_infeasible``."""


class MotionError(CamkitError):
    """A rational motion is degenerate (e.g. its weight |q(t)|^2 comes near zero)."""

    exit_code = 3
