"""Reading definition files (arms here, tasks in mbc_profiles): strict YAML sections, diffs.

One reader for both file kinds, so every message has the same form: the field's full path,
its value, the unit and the allowed range (``plies[2].thickness_m = -0.001 m must be > 0``),
a missing field by its path and unit, and unknown keys refused with the allowed ones listed.
YAML is read with ``yaml.safe_load``; a text that is not YAML, or not a mapping, is refused
with the parser's line and column; :func:`definition_yaml` writes one (a calibrated arm).
:func:`differences` lists the field paths two plain
definitions (nested dicts and lists) differ at, for resume's refusal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import yaml


class DefinitionError(ValueError):
    """A definition file is not YAML, lacks a field, or holds a value out of its range; the
    message names the file and the field path."""


def load_yaml_mapping(text: str, *, source: str) -> dict[str, Any]:
    """The top-level mapping of a YAML text (DefinitionError naming source otherwise)."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise DefinitionError(f"{source}: not a YAML file{where}: {problem}") from None
    if not isinstance(data, dict):
        raise DefinitionError(f"{source}: not a YAML mapping of fields (got "
                              f"{type(data).__name__}); see docs/ARM_AND_TASK_FILES.md")
    return data


def definition_yaml(mapping: Mapping[str, Any], *, header: Sequence[str] = ()) -> str:
    """A definition's text: ``header`` as comment lines, then the mapping as YAML (keys in
    their order, floats as repr with an exponent's sign, so :func:`load_yaml_mapping` reads
    back the very values; the strict readers then take it as any hand-written file)."""
    body = yaml.safe_dump(dict(mapping), sort_keys=False, default_flow_style=None,
                          allow_unicode=True, width=96)
    comments = "".join(f"# {line}\n" if line else "#\n" for line in header)
    return comments + body


def _fmt(x: float) -> str:
    return f"{x:g}"


class Section:
    """One mapping of a definition, read field by field; :meth:`done` refuses the rest."""

    def __init__(self, data: Any, *, path: str, source: str) -> None:
        if not isinstance(data, Mapping):
            raise DefinitionError(f"{source}: {path or 'the file'} must be a mapping of "
                                  f"fields, not {data!r}")
        self._data = dict(data)
        self._read: list[str] = []
        self.path = path
        self.source = source

    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, text: str) -> DefinitionError:
        return DefinitionError(f"{self.source}: {self._key(key)} {text}")

    def has(self, key: str) -> bool:
        return key in self._data

    def raw(self, key: str, *, what: str) -> Any:
        self._read.append(key)
        if key not in self._data:
            raise self.fail(key, f"is missing ({what})")
        return self._data[key]

    def number(self, key: str, *, unit: str, gt: float | None = None, ge: float | None = None,
               lt: float | None = None, le: float | None = None,
               default: float | None = None, optional: bool = False) -> float:
        """A finite number within the bounds given (unit in every message)."""
        if key not in self._data and (default is not None or optional):
            self._read.append(key)
            return math.nan if default is None else default
        value = self.raw(key, what=f"a number, {unit}")
        return check_number(value, path=self._key(key), unit=unit, gt=gt, ge=ge, lt=lt, le=le,
                            source=self.source)

    def optional_number(self, key: str, *, unit: str, gt: float | None = None,
                        ge: float | None = None, lt: float | None = None,
                        le: float | None = None) -> float | None:
        if key not in self._data or self._data[key] is None:
            self._read.append(key)
            return None
        return self.number(key, unit=unit, gt=gt, ge=ge, lt=lt, le=le)

    def integer(self, key: str, *, low: int, high: int, default: int | None = None) -> int:
        if key not in self._data and default is not None:
            self._read.append(key)
            return default
        value = self.raw(key, what=f"an integer in [{low}, {high}]")
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(key, f"= {value!r} must be an integer in [{low}, {high}]")
        return value

    def text(self, key: str, *, what: str, check: Callable[[str], str] | None = None,
             default: str | None = None) -> str:
        if key not in self._data and default is not None:
            self._read.append(key)
            return default
        value = self.raw(key, what=what)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"= {value!r} must be {what}")
        problem = check(value) if check is not None else ""
        if problem:
            raise self.fail(key, f"= {value!r} {problem}")
        return value

    def section(self, key: str, *, what: str) -> Section:
        return Section(self.raw(key, what=what), path=self._key(key), source=self.source)

    def optional_section(self, key: str) -> Section | None:
        if key not in self._data or self._data[key] is None:
            self._read.append(key)
            return None
        return Section(self.raw(key, what="a mapping"), path=self._key(key), source=self.source)

    def sections(self, key: str, *, what: str) -> list[Section]:
        """A non-empty list of mappings (``plies[0]``, ``plies[1]``, …)."""
        value = self.raw(key, what=what)
        if not isinstance(value, list) or not value:
            raise self.fail(key, f"must be a non-empty list ({what})")
        return [Section(item, path=f"{self._key(key)}[{i}]", source=self.source)
                for i, item in enumerate(value)]

    def numbers(self, key: str, *, unit: str, length: int | None = None,
                gt: float | None = None, ge: float | None = None, optional: bool = False
                ) -> tuple[float, ...] | None:
        """A list of numbers (exactly ``length`` when given)."""
        if optional and (key not in self._data or self._data[key] is None):
            self._read.append(key)
            return None
        value = self.raw(key, what=f"a list of numbers, {unit}")
        if not isinstance(value, list) or not value or (length is not None
                                                         and len(value) != length):
            count = f"{length} numbers" if length is not None else "a non-empty list"
            raise self.fail(key, f"= {value!r} must be {count} ({unit})")
        return tuple(check_number(v, path=f"{self._key(key)}[{i}]", unit=unit, gt=gt, ge=ge,
                                  source=self.source) for i, v in enumerate(value))

    def field_names(self) -> list[str]:
        return list(self._data)

    def done(self) -> None:
        """Refuse the keys no reader asked for."""
        unknown = [k for k in self._data if k not in self._read]
        if unknown:
            where = self.path or "the file"
            raise DefinitionError(
                f"{self.source}: {where}: unknown key(s) {', '.join(map(str, unknown))}; "
                f"allowed: {', '.join(dict.fromkeys(self._read))}")


def check_number(value: Any, *, path: str, unit: str, source: str, gt: float | None = None,
                 ge: float | None = None, lt: float | None = None,
                 le: float | None = None) -> float:
    """value as a float, or DefinitionError naming the path, the unit and the bound."""
    unit_text = f" {unit}" if unit and unit != "1" else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DefinitionError(f"{source}: {path} = {value!r} is not a number ({unit})")
    v = float(value)
    bounds = [(gt, ">", lambda b: v > b), (ge, "≥", lambda b: v >= b),
              (lt, "<", lambda b: v < b), (le, "≤", lambda b: v <= b)]
    if not math.isfinite(v):
        raise DefinitionError(f"{source}: {path} = {value!r} must be a finite number ({unit})")
    for bound, _, ok in bounds:
        if bound is not None and not ok(bound):
            allowed = " and ".join(f"{s} {_fmt(b)}" for b, s, _ in bounds if b is not None)
            raise DefinitionError(f"{source}: {path} = {value!r}{unit_text} must be {allowed}"
                                  f"{unit_text}")
    return v


def differences(old: Any, new: Any, *, path: str = "") -> list[str]:
    """The field paths where two plain definitions differ, with both values."""
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        out: list[str] = []
        for key in list(dict.fromkeys([*old, *new])):
            sub = f"{path}.{key}" if path else str(key)
            if key not in old:
                out.append(f"{sub}: absent there, {new[key]!r} now")
            elif key not in new:
                out.append(f"{sub}: {old[key]!r} there, absent now")
            else:
                out.extend(differences(old[key], new[key], path=sub))
        return out
    if (isinstance(old, Sequence) and isinstance(new, Sequence)
            and not isinstance(old, str) and not isinstance(new, str) and len(old) == len(new)):
        return [d for i, (a, b) in enumerate(zip(old, new, strict=True))
                for d in differences(a, b, path=f"{path}[{i}]")]
    return [] if old == new else [f"{path}: {old!r} there, {new!r} now"]
