"""Checked reading of YAML configuration: line numbers for every key, and the one-line
errors ``"file:line, key 'k': what is wrong (what is allowed)"`` of every section reader
(:mod:`camkit.io.pipeline_config`, :mod:`camkit.io.machine_config`)."""
from __future__ import annotations

import difflib
import math
import re

import yaml

from camkit.errors import InputError

__all__ = ["Ctx", "compose", "describe", "is_number", "choices"]


# ----------------------------------------------------------------------------------------
# YAML with line numbers
# ----------------------------------------------------------------------------------------
class Loader(yaml.SafeLoader):
    """Safe loader that also reads ``1e-3`` / ``2E5`` (no dot) as floats."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def compose(text: str, src: str):
    """Parse ``text``; return ``(data, lines)`` with ``lines[key_path] = line``."""
    loader = None
    try:
        loader = Loader(text)
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict[str, int] = {}
        collect_lines(node, "", lines, src, set())
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else None
        what = " ".join(str(x) for x in (e.context, e.problem) if x)
        raise InputError(f"not valid YAML: {what}", source=src, line=line) from None
    except yaml.YAMLError as e:
        raise InputError(f"not valid YAML: {str(e).splitlines()[0]}", source=src) from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, lines


def collect_lines(node, path: str, lines: dict, src: str, visited: set) -> None:
    """Record the line of every key path; aliased nodes are walked once (no blow-up)."""
    lines.setdefault(path, node.start_mark.line + 1)
    if id(node) in visited:
        return
    visited.add(id(node))
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for knode, vnode in node.value:
            if knode.tag == "tag:yaml.org,2002:merge":
                collect_lines(vnode, path, lines, src, visited)
                continue
            key = str(knode.value)
            sub = f"{path}.{key}" if path else key
            if key in seen:
                raise InputError("duplicate key", source=src, key=sub,
                                 line=knode.start_mark.line + 1)
            seen.add(key)
            lines[sub] = knode.start_mark.line + 1
            collect_lines(vnode, sub, lines, src, visited)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            sub = f"{path}[{i}]"
            lines[sub] = item.start_mark.line + 1
            collect_lines(item, sub, lines, src, visited)


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------
def describe(x) -> str:
    if x is None:
        return "nothing (null)"
    if isinstance(x, bool):
        return f"boolean {x!r}"
    if isinstance(x, str):
        s = x if len(x) <= 40 else x[:37] + "..."
        return f"string {s!r}"
    if isinstance(x, dict):
        return "a mapping"
    if isinstance(x, list):
        return "a list"
    return f"{type(x).__name__} {x!r}"


def is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def choices(allowed) -> str:
    return ", ".join(f"'{a}'" for a in allowed)


class Ctx:
    """Error factory bound to one source file and its line table."""

    def __init__(self, source: str, lines: dict):
        self.source = source
        self.lines = lines

    def line(self, key: str):
        k = key
        while k:  # fall back to the nearest enclosing key that has a line
            if k in self.lines:
                return self.lines[k]
            cut = max(k.rfind("."), k.rfind("["))
            k = k[:cut] if cut > 0 else ""
        return self.lines.get("")

    def error(self, key: str, message: str) -> InputError:
        return InputError(message, source=self.source, key=key or None,
                          line=self.line(key) if key else self.lines.get(""))

    # -- structure -------------------------------------------------------------------
    def mapping(self, data, key: str, allowed) -> dict:
        if data is None:
            return {}
        if not isinstance(data, dict):
            what = "the file" if not key else "section"
            raise self.error(key, f"{what} must be a mapping with keys {', '.join(allowed)}, "
                                  f"got {describe(data)}")
        for k in data:
            if not isinstance(k, str) or k not in allowed:
                sub = f"{key}.{k}" if key else str(k)
                m = difflib.get_close_matches(str(k), list(allowed), n=1, cutoff=0.6)
                hint = f"did you mean '{m[0]}'? " if m else ""
                raise self.error(sub, f"unknown key; {hint}allowed: {', '.join(allowed)}")
        return data

    @staticmethod
    def join(section: str, key: str) -> str:
        return f"{section}.{key}" if section else key

    def required(self, data: dict, section: str, key: str):
        if key not in data or data[key] is None:
            path = self.join(section, key)
            raise self.error(path, "a value is required" if key in data
                             else "required key is missing")
        return data[key]

    # -- scalars ---------------------------------------------------------------------
    def number(self, data: dict, section: str, key: str, default=None, *, required=False,
               low=None, low_open=False, high=None, high_open=False) -> float:
        path = self.join(section, key)
        if required:
            value = self.required(data, section, key)
        else:
            value = data.get(key, default)
            if value is None:
                raise self.error(path, "a number is required, got nothing (null)")
        if not is_number(value):
            raise self.error(path, f"expected a number, got {describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(path, f"must be a finite number, got {value!r}")
        lo_ok = low is None or (value > low if low_open else value >= low)
        hi_ok = high is None or (value < high if high_open else value <= high)
        if not (lo_ok and hi_ok):
            raise self.error(path, f"{fmt_num(value)} is out of range; allowed: "
                                   f"{interval(low, low_open, high, high_open)}")
        return value

    def integer(self, data: dict, section: str, key: str, default: int, *, low: int,
                high: int) -> int:
        path = self.join(section, key)
        value = data.get(key, default)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.error(path, f"expected an integer, got {describe(value)}")
        if not low <= value <= high:
            raise self.error(path, f"{value} is out of range; allowed: integers "
                                   f"{low} to {high}")
        return value

    def boolean(self, data: dict, section: str, key: str, default: bool) -> bool:
        value = data.get(key, default)
        if not isinstance(value, bool):
            raise self.error(self.join(section, key),
                             f"expected true or false, got {describe(value)}")
        return value

    def choice(self, data: dict, section: str, key: str, default: str, allowed,
               aliases=None) -> str:
        path = self.join(section, key)
        value = data.get(key, default)
        if not isinstance(value, str):
            raise self.error(path, f"expected one of {choices(allowed)}, "
                                   f"got {describe(value)}")
        value = (aliases or {}).get(value, value)
        if value not in allowed:
            m = difflib.get_close_matches(value, list(allowed), n=1, cutoff=0.6)
            hint = f" (did you mean '{m[0]}'?)" if m else ""
            raise self.error(path, f"'{value}' is not allowed{hint}; allowed: "
                                   f"{choices(allowed)}")
        return value

    def string(self, data: dict, section: str, key: str, default=None, *,
               required=False) -> str:
        path = self.join(section, key)
        value = self.required(data, section, key) if required else data.get(key, default)
        if not isinstance(value, str):
            raise self.error(path, f"expected a string, got {describe(value)}")
        if not value.strip() or "\n" in value or "\r" in value:
            raise self.error(path, "must be a non-empty, single-line string")
        return value


def fmt_num(x: float) -> str:
    return f"{x:g}"


def interval(low, low_open, high, high_open) -> str:
    if high is None:
        return f"{'>' if low_open else '>='} {fmt_num(low)}"
    if low is None:
        return f"{'<' if high_open else '<='} {fmt_num(high)}"
    return f"{'(' if low_open else '['}{fmt_num(low)}, {fmt_num(high)}{')' if high_open else ']'}"
