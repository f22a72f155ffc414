"""Surface files (FORMATS.md section 3): loading and validation.

A surface file is JSON (``.json``) or YAML (``.yaml``/``.yml``, read with
``yaml.safe_load`` only) holding either one surface::

    {"name", "type", "degree", "control_points", "weights", "knots_u", "knots_v", "units"}

or a model ``{"name", "description", "units", "patches": [surface, ...]}``. A patch is
selected by name or index (``load_surface("teapot.json#spout_0")``,
``load_surface(path, patch=3)``).

Every problem raises :class:`camkit.errors.InputError` whose one-line message names the
file, the key and what is wrong / what is allowed.

Notes
-----
- ``weights`` are honoured for every type: a ``bspline`` with non-unit weights is
  evaluated as the NURBS it describes (``Surface.kind`` stays ``'bspline'`` as loaded,
  ``Surface.is_rational`` is True). A ``nurbs`` without weights has all weights 1.
- ``bezier`` takes no knots (its knots are ``p+1`` zeros and ``p+1`` ones).
- ``units`` is one of mm, inch, m; ``in`` is accepted as an alias of ``inch``.
- A patch without ``units`` inherits the model's ``units`` (default ``mm``).
"""
from __future__ import annotations

import difflib
import json
import math
from pathlib import Path

import numpy as np
import yaml

from camkit.errors import InputError
from camkit.geometry.surface import Surface
from camkit.io.files import read_user_text
from camkit.options import SURFACE_TYPES, SURFACE_UNITS, UNIT_ALIASES

__all__ = ["load_surface", "load_model", "surface_from_dict", "MAX_FILE_BYTES",
           "SURFACE_KEYS", "MODEL_KEYS", "SURFACE_TYPES", "UNITS"]

#: Files larger than this are refused before parsing (bytes).
MAX_FILE_BYTES = 50 * 1024 * 1024
SURFACE_KEYS = ("name", "description", "units", "type", "degree", "control_points",
                "weights", "knots_u", "knots_v")
MODEL_KEYS = ("name", "description", "units", "patches")
#: Units a surface file may declare; spellings normalised by UNIT_ALIASES (the teapot
#: data says "in").
UNITS = SURFACE_UNITS
_SUFFIXES = (".json", ".yaml", ".yml")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _fmt(x, limit=60) -> str:
    s = repr(x)
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _did_you_mean(word, choices) -> str:
    m = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{m[0]}'?)" if m else ""


# ----------------------------------------------------------------------------------------
# parsing
# ----------------------------------------------------------------------------------------
def _read(path: Path):
    src = str(path)
    if path.suffix.lower() not in _SUFFIXES:
        raise InputError(f"unsupported file extension '{path.suffix}'; allowed: "
                         + ", ".join(_SUFFIXES), source=src)
    text = read_user_text(path, "surface", MAX_FILE_BYTES)
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"not valid JSON: {e.msg} at line {e.lineno}, column "
                             f"{e.colno}", source=src, line=e.lineno) from None
        except RecursionError:
            raise InputError("not valid JSON: nested too deeply", source=src) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        where = f" at line {line}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"not valid YAML: {problem}{where}", source=src,
                         line=line) from None


def _split_source(source):
    """(path, patch-from-fragment) for a path that may end in '#patch'."""
    s = str(source)
    if "#" in s and not Path(s).exists():
        base, _, frag = s.rpartition("#")
        return Path(base), (frag or None)
    return Path(s), None


def _load_data(source):
    """-> (data, source name, default name, patch from '#fragment')."""
    if isinstance(source, dict):
        return source, "<dict>", "surface", None
    if isinstance(source, (str, Path)):
        path, frag = _split_source(source)
        return _read(path), str(path), path.stem, frag
    raise InputError(f"expected a file path or a dict, got {type(source).__name__}",
                     source="argument")


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------
def _check_keys(data, allowed, src, prefix):
    unknown = [k for k in data if k not in allowed]
    if unknown:
        k = unknown[0]
        raise InputError(f"unknown key{_did_you_mean(k, allowed)}; allowed keys: "
                         + ", ".join(allowed), source=src, key=prefix + str(k))


def _check_units(value, src, key):
    if isinstance(value, str) and value in UNIT_ALIASES:
        return UNIT_ALIASES[value]
    if not isinstance(value, str) or value not in UNITS:
        raise InputError(f"unknown units {_fmt(value)}{_did_you_mean(value, UNITS)}; "
                         "allowed: " + ", ".join(UNITS), source=src, key=key)
    return value


def _real_array(value, depth, src, key, what):
    """Nested list of numbers of the given depth -> ndarray (rectangular, finite)."""
    def walk(x, d, path):
        if d == 0:
            if not _is_number(x):
                raise InputError(f"{what}: expected a number at {key}{path}, got "
                                 f"{_fmt(x)}", source=src, key=key)
            if not math.isfinite(x):
                raise InputError(f"{what}: non-finite value {x} at {key}{path}; all "
                                 "values must be finite numbers", source=src, key=key)
            return
        if not isinstance(x, (list, tuple)):
            raise InputError(f"{what}: expected a list at {key}{path}, got {_fmt(x)}",
                             source=src, key=key)
        for i, y in enumerate(x):
            walk(y, d - 1, f"{path}[{i}]")
    walk(value, depth, "")
    try:
        return np.array(value, dtype=np.float64)
    except ValueError:
        return None   # ragged: caller reports the row


def _check_degree(value, src, key):
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(d, int) and not isinstance(d, bool) for d in value)
            or not all(d >= 1 for d in value)):
        raise InputError(f"degree must be two positive integers [p, q], got {_fmt(value)}",
                         source=src, key=key)
    return int(value[0]), int(value[1])


def _check_net(value, src, key):
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise InputError("control_points must be a non-empty (nu, nv, 3) nested list, got "
                         f"{_fmt(value)}", source=src, key=key)
    for i, row in enumerate(value):
        if not isinstance(row, (list, tuple)) or len(row) == 0:
            raise InputError(f"control_points[{i}] must be a non-empty list of [x, y, z] "
                             f"points, got {_fmt(row)}", source=src, key=key)
        if len(row) != len(value[0]):
            raise InputError(f"ragged control net: row {i} has {len(row)} points, row 0 "
                             f"has {len(value[0])}; shape must be (nu, nv, 3)",
                             source=src, key=key)
        for j, pt in enumerate(row):
            if not isinstance(pt, (list, tuple)) or len(pt) != 3:
                raise InputError(f"control_points[{i}][{j}] must be [x, y, z] (3 "
                                 f"numbers), got {_fmt(pt)}", source=src, key=key)
    return _real_array(value, 3, src, key, "control_points")


def _check_weights(value, shape, src, key):
    if not isinstance(value, (list, tuple)):
        raise InputError(f"weights must be a {shape[0]} x {shape[1]} nested list of "
                         f"positive numbers, got {_fmt(value)}", source=src, key=key)
    ok = len(value) == shape[0] and all(isinstance(r, (list, tuple)) and len(r) == shape[1]
                                         for r in value)
    if not ok:
        got = [len(r) if isinstance(r, (list, tuple)) else "?" for r in value]
        raise InputError(f"weights must have shape {shape[0]} x {shape[1]} (like "
                         f"control_points), got {len(value)} rows of lengths "
                         f"{_fmt(got, 40)}", source=src, key=key)
    w = _real_array(value, 2, src, key, "weights")
    if np.any(w <= 0):
        i, j = np.argwhere(w <= 0)[0]
        raise InputError(f"weights must be > 0, got weights[{i}][{j}] = {w[i, j]:g}",
                         source=src, key=key)
    return w


def _check_knots(value, p, n, src, key):
    need = n + p + 1
    if not isinstance(value, (list, tuple)):
        raise InputError(f"must be a list of {need} numbers (n + degree + 1 = {n} + {p} "
                         f"+ 1), got {_fmt(value)}", source=src, key=key)
    if len(value) != need:
        raise InputError(f"knot vector has length {len(value)}, expected {need} (number "
                         f"of control points {n} + degree {p} + 1)", source=src, key=key)
    k = _real_array(value, 1, src, key, "knots")
    dec = np.nonzero(np.diff(k) < 0)[0]
    if dec.size:
        i = int(dec[0])
        raise InputError(f"knots must be non-decreasing, but {key}[{i + 1}] = "
                         f"{k[i + 1]:g} < {key}[{i}] = {k[i]:g}", source=src, key=key)
    if np.any(k[:p + 1] != k[0]) or np.any(k[-p - 1:] != k[-1]):
        raise InputError(f"knot vector must be clamped: the first {p + 1} and the last "
                         f"{p + 1} knots (degree + 1) must be equal, got {_fmt(value)}",
                         source=src, key=key)
    if k[p] == k[-p - 1]:
        raise InputError(f"zero-length parameter domain [{k[p]:g}, {k[-p - 1]:g}]; the "
                         "domain knots[p] .. knots[-p-1] must have positive length",
                         source=src, key=key)
    for where, val in (("first", k[0]), ("last", k[-1])):
        mult = int(np.sum(k == val))
        if mult > p + 1 and k[p] != k[-p - 1]:
            raise InputError(f"end knot {val:g} ({where}) has multiplicity {mult}, more "
                             f"than degree + 1 = {p + 1}", source=src, key=key)
    interior = k[p + 1:len(k) - p - 1]
    interior = interior[(interior != k[0]) & (interior != k[-1])]
    if interior.size:
        vals, counts = np.unique(interior, return_counts=True)
        bad = counts > p
        if np.any(bad):
            raise InputError(f"interior knot {vals[bad][0]:g} has multiplicity "
                             f"{counts[bad][0]}, more than the degree {p}", source=src,
                             key=key)
    return k


def surface_from_dict(data, source: str = "<dict>", *, key_prefix: str = "",
                      default_name: str = "surface",
                      default_units: str = "mm") -> Surface:
    """Validate one surface mapping (FORMATS.md section 3) and build the :class:`Surface`.

    Parameters
    ----------
    data : dict
        The surface keys.
    source : str
        File name used in error messages.
    key_prefix : str, optional
        Prefix of key paths in messages (e.g. ``"patches[3]."``).
    default_name, default_units : str, optional
        Used when the mapping has no ``name`` / ``units``.

    Raises
    ------
    InputError
        One line naming ``source``, the key and what is wrong / allowed.
    """
    src, kp = source, key_prefix
    if not isinstance(data, dict):
        raise InputError(f"a surface must be a mapping of keys, got {type(data).__name__}",
                         source=src, key=kp.rstrip(".") or None)
    _check_keys(data, SURFACE_KEYS, src, kp)
    missing = [k for k in ("type", "degree", "control_points") if k not in data]
    if missing:
        raise InputError("missing required key(s): " + ", ".join(missing), source=src,
                         key=kp + missing[0])
    typ = data["type"]
    if not isinstance(typ, str) or typ not in SURFACE_TYPES:
        raise InputError(f"unknown surface type {_fmt(typ)}{_did_you_mean(typ, SURFACE_TYPES)}"
                         "; allowed: " + ", ".join(SURFACE_TYPES), source=src,
                         key=kp + "type")
    if typ != "bezier":
        missing = [k for k in ("knots_u", "knots_v") if k not in data]
        if missing:
            raise InputError(f"missing required key(s) for type '{typ}': "
                             + ", ".join(missing), source=src, key=kp + missing[0])
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise InputError(f"name must be a non-empty string, got {_fmt(name)}", source=src,
                         key=kp + "name")
    if "description" in data and not isinstance(data["description"], str):
        raise InputError("description must be a string", source=src, key=kp + "description")
    units = _check_units(data.get("units", default_units), src, kp + "units")
    p, q = _check_degree(data["degree"], src, kp + "degree")
    cp = _check_net(data["control_points"], src, kp + "control_points")
    nu, nv = cp.shape[:2]
    if typ == "bezier":
        if (nu, nv) != (p + 1, q + 1):
            raise InputError(f"a bezier surface of degree [{p}, {q}] needs a {p + 1} x "
                             f"{q + 1} control net (degree + 1), got {nu} x {nv}",
                             source=src, key=kp + "control_points")
        for k in ("knots_u", "knots_v"):
            if k in data:
                raise InputError("a bezier surface takes no knots (they are p+1 zeros and "
                                 "p+1 ones); use type 'bspline' or 'nurbs' for knots",
                                 source=src, key=kp + k)
    else:
        if nu < p + 1 or nv < q + 1:
            raise InputError(f"degree [{p}, {q}] needs at least {p + 1} x {q + 1} control "
                             f"points (degree + 1), got {nu} x {nv}", source=src,
                             key=kp + "control_points")
    if "weights" in data:
        w = _check_weights(data["weights"], (nu, nv), src, kp + "weights")
    else:
        w = np.ones((nu, nv))
    if typ == "bezier":
        ku = np.r_[np.zeros(p + 1), np.ones(p + 1)]
        kv = np.r_[np.zeros(q + 1), np.ones(q + 1)]
    else:
        ku = _check_knots(data["knots_u"], p, nu, src, kp + "knots_u")
        kv = _check_knots(data["knots_v"], q, nv, src, kp + "knots_v")
    surface = Surface(name=name, degree=(p, q), control_points=cp, weights=w, knots_u=ku,
                      knots_v=kv, kind=typ, units=units)
    _check_not_collapsed(surface, src, kp + "control_points")
    return surface


#: Grid on which a surface must have some non-zero area element.
AREA_GRID = 9
#: |Su x Sv| below this fraction of (net size)^2 counts as zero.
ZERO_AREA = 1e-12


def _check_not_collapsed(surface, src, key):
    """Refuse a patch whose area element vanishes everywhere (a point or a curve).

    Poles and collapsed edges (as on the teapot's lid) are fine; a patch with no area at
    all has no normal anywhere and cannot be machined.
    """
    (u0, u1), (v0, v1) = surface.domain
    u, v = np.meshgrid(np.linspace(u0, u1, AREA_GRID), np.linspace(v0, v1, AREA_GRID), indexing="ij")
    d = surface.derivatives(u, v)
    area = np.linalg.norm(np.cross(d.su, d.sv), axis=-1)
    size = float(np.ptp(surface.control_points.reshape(-1, 3), axis=0).max())
    if not np.any(area > ZERO_AREA * max(size, np.finfo(float).tiny) ** 2):
        raise InputError("the patch has no area (its control points collapse to a point or a "
                         "curve), so it has no normal anywhere; allowed: a surface with area",
                         source=src, key=key)


def _model_from_dict(data, src, default_name):
    """-> (model name, [Surface])."""
    if not isinstance(data, dict):
        raise InputError("top level must be a mapping (a surface or {name, patches}), got "
                         f"{type(data).__name__}", source=src)
    if "patches" not in data:
        return None, [surface_from_dict(data, src, default_name=default_name)]
    _check_keys(data, MODEL_KEYS, src, "")
    units = _check_units(data.get("units", "mm"), src, "units")
    mname = data.get("name", default_name)
    patches = data["patches"]
    if not isinstance(patches, list) or not patches:
        raise InputError("patches must be a non-empty list of surfaces", source=src,
                         key="patches")
    out, seen = [], set()
    for i, pd in enumerate(patches):
        s = surface_from_dict(pd, src, key_prefix=f"patches[{i}].",
                              default_name=f"{mname}_{i}", default_units=units)
        if s.name in seen:
            raise InputError(f"duplicate patch name '{s.name}'", source=src,
                             key=f"patches[{i}].name")
        seen.add(s.name)
        out.append(s)
    return mname, out


def load_model(source) -> list[Surface]:
    """All patches of a surface file or mapping (a single surface -> a list of one).

    Parameters
    ----------
    source : str, Path or dict
        ``.json`` / ``.yaml`` / ``.yml`` path (a ``#patch`` fragment is ignored here)
        or a mapping with the FORMATS.md keys.
    """
    data, src, default_name, _frag = _load_data(source)
    return _model_from_dict(data, src, default_name)[1]


def load_surface(source, patch=None) -> Surface:
    """Load one surface.

    Parameters
    ----------
    source : str, Path or dict
        Path (``.json``, ``.yaml``, ``.yml``; ``"file.json#patchname"`` selects a patch)
        or a mapping with the FORMATS.md keys.
    patch : str or int, optional
        Patch name or 0-based index in a multi-patch model. Required when the model has
        more than one patch (the error lists the names).

    Returns
    -------
    Surface
    """
    data, src, default_name, frag = _load_data(source)
    if patch is None:
        patch = frag
    mname, surfaces = _model_from_dict(data, src, default_name)
    names = [s.name for s in surfaces]
    if patch is None:
        if len(surfaces) == 1:
            return surfaces[0]
        raise InputError(f"the model has {len(surfaces)} patches; choose one with "
                         f"'file#name' or patch=: " + ", ".join(names), source=src,
                         key="patches")
    if isinstance(patch, bool) or not isinstance(patch, (int, str)):
        raise InputError(f"patch must be a name or an index, got {_fmt(patch)}",
                         source="argument", key="patch")
    if isinstance(patch, int):
        if -len(surfaces) <= patch < len(surfaces):
            return surfaces[patch]
        raise InputError(f"patch index {patch} out of range 0..{len(surfaces) - 1}",
                         source=src, key="patches")
    if patch in names:
        return surfaces[names.index(patch)]
    if patch.isdigit() and int(patch) < len(surfaces):
        return surfaces[int(patch)]
    raise InputError(f"no patch named '{patch}'{_did_you_mean(patch, names)}; patches: "
                     + ", ".join(names), source=src, key="patches")
