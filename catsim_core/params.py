"""Frozen parameter dataclasses loaded from TOML, with validation at the boundary.

A parameter class is a frozen dataclass whose fields are declared with :func:`param`, which records the
unit, the allowed range and a one-line description in the field metadata::

    @dataclass(frozen=True)
    class Wire:
        tension_N: float = param(unit="N", min=0, min_exclusive=True, doc="wire tension")

:func:`load_dataclass` turns a table parsed by :func:`load_toml` into an instance, checking keys, types
(from the type hints) and ranges once; a class may add cross-field checks in a ``check(self)`` method that
raises :func:`parameter_error`, with keys relative to the class. Every failure is a
:class:`ParameterError` whose message names the dotted key, the value, the unit and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import json
import math
import os
import re
import tomllib
import types
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

__all__ = [
    "MISSING",
    "InputWarning",
    "ParameterError",
    "apply_overrides",
    "describe",
    "dump_toml",
    "load_dataclass",
    "load_toml",
    "merge_tables",
    "param",
    "parameter_error",
    "to_dict",
    "toml_value",
]

T = TypeVar("T")
MISSING: Any = dataclasses.MISSING
_SEGMENT = re.compile(r"^([A-Za-z0-9_-]+)((?:\[\d+\])*)$")


class InputWarning(UserWarning):
    """Base of the warnings about a user's input (speed, mesh, working width): one line each on the command
    line, a log line of status fmi2Warning in the FMU."""


class ParameterError(ValueError):
    """Bad user input; ``str(err)`` is a complete message for the user.

    Attributes
    ----------
    key : str
        Dotted path of the offending entry, e.g. ``"line.spans[2].tension_N"``; empty for file errors.
    value : Any
        The value given (None when the entry is missing).
    source : str or None
        The file the value came from, if known.
    across : bool
        A check across fields refused it (:func:`parameter_error`): the value may be fine with other values,
        where a type or range error is wrong whatever the rest.
    """

    def __init__(self, message: str, *, key: str = "", value: Any = None, source: str | None = None,
                 across: bool = False) -> None:
        super().__init__(message)
        self.key = key
        self.value = value
        self.source = source
        self.across = across


def param(default: Any = MISSING, *, unit: str = "", min: float | None = None, max: float | None = None,
          min_exclusive: bool = False, max_exclusive: bool = False, choices: tuple[Any, ...] | None = None,
          doc: str = "", default_factory: Any = MISSING) -> Any:
    """Declare a parameter field with its unit, allowed range and description.

    Parameters
    ----------
    default, default_factory
        As for :func:`dataclasses.field`; without either the parameter is required.
    unit : str
        Unit symbol shown in messages, e.g. ``"N"``, ``"km/h"``; ``"-"`` for dimensionless.
    min, max : float, optional
        Bounds, inclusive unless `min_exclusive` / `max_exclusive`; for arrays, bounds on each element.
    choices : tuple, optional
        Allowed values (for arrays, of each element).
    doc : str
        One-line description used in messages and by :func:`describe`.

    Returns
    -------
    dataclasses.Field
        Typed as ``Any`` so that ``x: float = param(...)`` type-checks.
    """
    metadata = {"unit": unit, "min": min, "max": max, "min_exclusive": min_exclusive,
                "max_exclusive": max_exclusive, "choices": choices, "doc": doc}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


def _show(value: Any) -> str:
    """Render a value in TOML spelling for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, int) and abs(value) > 10**30:  # a whole number past any float's reach: its size
        return f"{'-' if value < 0 else ''}{str(abs(value))[0]}e{len(str(abs(value))) - 1} (a whole number)"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "a table"
    return repr(value)


def _with_unit(text: str, unit: str) -> str:
    return f"{text} {unit}" if unit and unit != "-" else text


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _message(key: str, value: Any, unit: str, problem: str, allowed: str, doc: str, source: str | None,
             ) -> ParameterError:
    numeric = _is_number(value) or (isinstance(value, (list, tuple)) and all(map(_is_number, value)))
    shown = _with_unit(_show(value), unit) if numeric else _show(value)
    text = f"{key} = {shown} {problem}: {allowed}"
    text += f" ({doc})" if doc else ""
    text += f" [in {source}]" if source else ""
    return ParameterError(text, key=key, value=value, source=source)


def parameter_error(key: str, value: Any, unit: str, allowed: str, *, doc: str = "",
                    source: str | None = None) -> ParameterError:
    """Build the error for a failed cross-field check, in the loader's message format.

    Parameters
    ----------
    key, value, unit : str, Any, str
        The offending entry; inside ``check()`` the key is relative to the class and the loader prefixes
        the table path (and fills in `source` when None).
    allowed : str
        What is allowed, e.g. ``"must be < span_length_m = 60 m"``.
    doc, source : str, optional
        Description of the parameter, and the file it came from.

    Returns
    -------
    ParameterError
        To be raised by the caller.
    """
    err = _message(key, value, unit, "is not allowed", allowed, doc, source)
    err.across = True
    return err


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _range_text(meta: Mapping[str, Any]) -> str:
    """Allowed range from field metadata, e.g. ``"> 0 N and <= 300 N"``; empty if unbounded."""
    parts = []
    if meta.get("min") is not None:
        parts.append(_with_unit(f"{'>' if meta['min_exclusive'] else '>='} {meta['min']:g}", meta["unit"]))
    if meta.get("max") is not None:
        parts.append(_with_unit(f"{'<' if meta['max_exclusive'] else '<='} {meta['max']:g}", meta["unit"]))
    if meta.get("choices") is not None:
        parts.append("one of " + ", ".join(map(_show, meta["choices"])))
    return " and ".join(parts)


def _check_range(value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> None:
    unit, doc = meta.get("unit", ""), meta.get("doc", "")
    if isinstance(value, float) and not math.isfinite(value):
        raise _message(key, value, unit, "is not finite", "must be a finite number", doc, source)
    lo, hi, choices = meta.get("min"), meta.get("max"), meta.get("choices")
    low_bad = lo is not None and (value <= lo if meta["min_exclusive"] else value < lo)
    high_bad = hi is not None and (value >= hi if meta["max_exclusive"] else value > hi)
    if low_bad or high_bad:
        raise _message(key, value, unit, "is out of range", "must be " + _range_text(meta), doc, source)
    if choices is not None and value not in choices:
        raise _message(key, value, unit, "is not allowed", "must be " + _range_text(meta), doc, source)


def _optional_inner(hint: Any) -> Any:
    """``X`` for ``X | None``, else None."""
    if get_origin(hint) in (Union, types.UnionType):
        args = [a for a in get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(get_args(hint)) == 2:
            return args[0]
        raise TypeError(f"unsupported union parameter type {hint!r}")
    return None


def _coerce(hint: Any, value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> Any:
    """Check `value` against the type hint and the metadata; return it converted (ints to float, ...)."""
    inner = _optional_inner(hint)
    if inner is not None:
        return _coerce(inner, value, key, meta, source)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _coerce_table(hint, value, key, meta, source)
    if get_origin(hint) is tuple:
        return _coerce_array(hint, value, key, meta, source)
    if get_origin(hint) is Literal:
        return _coerce_literal(hint, value, key, meta, source)
    if hint in (bool, str):
        return _coerce_bool_or_str(hint, value, key, meta, source)
    if hint is int:
        return _coerce_int(value, key, meta, source)
    if hint is float:
        return _coerce_float(value, key, meta, source)
    raise TypeError(f"unsupported parameter type {hint!r} for {key}")


def _in_unit(meta: Mapping[str, Any]) -> str:
    """``" in N"`` for a field with a unit; empty for none or the dimensionless ``"-"``."""
    unit = meta.get("unit", "")
    return f" in {unit}" if unit and unit != "-" else ""


def _wrong_type(key: str, value: Any, meta: Mapping[str, Any], source: str | None, expected: str) -> ParameterError:
    """The "has the wrong type" error of `key`, saying what it must be (`expected`, e.g. ``"a number"``)."""
    return _message(key, value, meta.get("unit", ""), "has the wrong type", "must be " + expected,
                    meta.get("doc", ""), source)


def _coerce_table(hint: type, value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> Any:
    """A nested parameter dataclass `hint` loaded from the table `value`, its keys named under `key`."""
    if not isinstance(value, Mapping):
        raise _wrong_type(key, value, meta, source, f"a table of {hint.__name__} parameters")
    return load_dataclass(hint, value, path=key, source=source)


def _coerce_array(hint: Any, value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> tuple[Any, ...]:
    """A ``tuple[X, ...]`` or fixed-length ``tuple[X, Y]`` field from an array, element i coerced as ``key[i]``."""
    args = get_args(hint)
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(key, value, meta, source, "an array of " + _type_text(args[0], plural=True) + _in_unit(meta))
    if len(args) == 2 and args[1] is Ellipsis:
        args = (args[0],) * len(value)
    elif len(args) != len(value):
        raise _wrong_type(key, value, meta, source, f"an array of {len(args)} elements")
    return tuple(_coerce(a, v, f"{key}[{i}]", meta, source) for i, (a, v) in enumerate(zip(args, value)))


def _coerce_literal(hint: Any, value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> Any:
    """A ``Literal[...]`` field: `value` must equal one of the choices and have its type (``1`` is not ``1.0``)."""
    allowed = get_args(hint)
    if not any(type(value) is type(a) and value == a for a in allowed):
        raise _message(key, value, meta.get("unit", ""), "is not allowed",
                       "must be one of " + ", ".join(map(_show, allowed)), meta.get("doc", ""), source)
    return value


def _coerce_bool_or_str(hint: type, value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> Any:
    """A bool or str field: `value` as it is, if it has that type and is allowed."""
    if not isinstance(value, hint):
        raise _wrong_type(key, value, meta, source, "true or false" if hint is bool else "a string")
    _check_range(value, key, meta, source)
    return value


def _coerce_int(value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> int:
    """An int field: an int (not a bool), or a float with a whole value (``3.0`` becomes ``3``), in range."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool):
        raise _wrong_type(key, value, meta, source, "an integer" + _in_unit(meta))
    _check_range(value, key, meta, source)
    return value


def _coerce_float(value: Any, key: str, meta: Mapping[str, Any], source: str | None) -> float:
    """A float field: any number in range (checked as given, an int as an int), returned as a float."""
    if not _is_number(value):
        raise _wrong_type(key, value, meta, source, "a number" + _in_unit(meta))
    _check_range(value, key, meta, source)
    try:
        return float(value)
    except OverflowError:  # a whole number beyond 1.8e308, in a field without a maximum
        raise _message(key, value, meta.get("unit", ""), "is too large", "must be a finite number",
                       meta.get("doc", ""), source) from None


def _unknown_key_text(cls: type, path: str, name: str, names: list[str], source: str | None) -> str:
    """The message for a key ``name`` that ``cls`` does not have: what replaced it (``cls.REPLACED_KEYS``, a
    mapping of old keys to an explanation), or the nearest key, and the allowed keys."""
    replaced: Mapping[str, str] = getattr(cls, "REPLACED_KEYS", {})
    if name in replaced:
        text = f"{_join(path, name)} is no longer a key: {replaced[name]}"
    else:
        close = difflib.get_close_matches(name, names, n=1)
        text = f"unknown key {_join(path, name)}" + (f" (did you mean {close[0]}?)" if close else "")
    text += f"; allowed keys in {path or 'the top level'}: {', '.join(names)}"
    return text + (f" [in {source}]" if source else "")


def load_dataclass(cls: type[T], table: Mapping[str, Any], *, path: str = "", source: str | None = None) -> T:
    """Build a parameter dataclass from a TOML table, validating keys, types and ranges.

    Parameters
    ----------
    cls : type
        Frozen dataclass whose fields are declared with :func:`param`.
    table : Mapping
        Table parsed from TOML (nested dicts, lists, scalars).
    path : str
        Dotted path of `table` in the file, used to name keys in messages (``"line.messenger"``).
    source : str, optional
        File the table came from, named in messages.

    Returns
    -------
    cls
        The instance, after its ``check()`` method (if any) has run.

    Raises
    ------
    ParameterError
        On unknown or missing keys, wrong types, out-of-range values, or a failed ``check()``.
    """
    if not isinstance(table, Mapping):
        raise _message(path or "(top level)", table, "", "has the wrong type", "must be a table", "", source)
    hints = get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]  # type: ignore[arg-type]
    names = [f.name for f in fields]
    for name in table:
        if name not in names:
            raise ParameterError(_unknown_key_text(cls, path, name, names, source), key=_join(path, name),
                                 value=table[name], source=source)
    kwargs = {}
    for f in fields:
        key = _join(path, f.name)
        if f.name in table:
            kwargs[f.name] = _coerce(hints[f.name], table[f.name], key, f.metadata, source)
        elif f.default is MISSING and f.default_factory is MISSING:
            if _optional_inner(hints[f.name]) is not None:
                kwargs[f.name] = None
                continue
            unit, doc = f.metadata.get("unit", ""), f.metadata.get("doc", "")
            text = f"missing required key {key}: {_type_text(hints[f.name])}"
            text += f" in {unit}" if unit and unit != "-" else ""
            text += f" ({doc})" if doc else ""
            text += f" [in {source}]" if source else ""
            raise ParameterError(text, key=key, source=source)
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if callable(check):
        try:
            check()
        except ParameterError as err:  # keys in check() are relative to cls: locate them in the file
            key = _join(path, err.key) if err.key else path
            text = str(err)
            text = key + text[len(err.key):] if err.key and text.startswith(err.key) else text
            text += f" [in {source}]" if source and not err.source else ""
            raise ParameterError(text, key=key, value=err.value, source=err.source or source, across=True) from None
    return obj


def shipped_toml(folder: str, name: str, what: str) -> Path:
    """Path of ``catsim_core/<folder>/<name>.toml`` shipped with catsim; a ParameterError lists the known names.

    ``what`` names the kind in the message (``"bundled scenario"``, ``"shipped study"``).
    """
    from importlib import resources

    base = resources.files("catsim_core") / folder
    candidate = Path(str(base / f"{name}.toml"))
    if not candidate.is_file():
        known = sorted(p.name[:-5] for p in base.iterdir() if p.name.endswith(".toml"))
        raise ParameterError(f"no {what} {name!r}; known: {', '.join(known)}")
    return candidate


def load_toml(path: str | os.PathLike[str], what: str = "scenario") -> dict[str, Any]:
    """Read the TOML file `path` into dicts; a missing, unreadable or malformed file is a
    :class:`ParameterError` naming the file (and for syntax errors the line and column). ``what`` names
    the kind of file in the message (``"scenario"``, ``"study"``, ``"reference"``)."""
    file = Path(path)
    if not file.exists():
        raise ParameterError(f"{what} file not found: {file}", source=str(file))
    if file.is_dir():
        raise ParameterError(f"{what} path is a directory, not a TOML file: {file}", source=str(file))
    try:
        with file.open("rb") as stream:
            return tomllib.load(stream)
    except tomllib.TOMLDecodeError as err:  # tomllib's message ends "(at line L, column C)"
        raise ParameterError(f"invalid TOML in {file}: {err}", source=str(file)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"cannot read {what} file {file}: {err}", source=str(file)) from None


def dump_toml(table: Mapping[str, Any]) -> str:
    """TOML text of ``table`` (what :func:`load_toml` reads back as the same data).

    Tables become ``[a.b]`` sections, lists of tables ``[[a]]`` sections, other values ``key = value`` lines;
    strings are written as TOML basic strings, floats with ``repr`` (``inf`` and ``nan`` as TOML spells them).
    """
    lines: list[str] = []
    _dump_table(table, (), lines, header=False)
    return "\n".join(lines).strip() + "\n"


def _dump_table(table: Mapping[str, Any], path: tuple[str, ...], lines: list[str], header: bool) -> None:
    def is_table_list(v: Any) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)

    plain = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not is_table_list(v)]
    if header:
        lines += ["", f"[{_dotted(path)}]"]
    lines += [f"{_toml_key(k)} = {toml_value(v)}" for k, v in plain]
    for k, v in table.items():
        if isinstance(v, Mapping):
            _dump_table(v, (*path, k), lines, header=True)
        elif is_table_list(v):
            for item in v:
                lines += ["", f"[[{_dotted((*path, k))}]]"]
                _dump_table(item, (*path, k), lines, header=False)


def _dotted(path: tuple[str, ...]) -> str:
    return ".".join(_toml_key(k) for k in path)


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(v: Any) -> str:
    """A value in TOML syntax (``--set`` and study files take it back)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        if any(isinstance(x, Mapping) for x in v):
            return "[" + ", ".join("{" + ", ".join(f"{_toml_key(k)} = {toml_value(y)}" for k, y in x.items())
                                   + "}" for x in v) + "]"
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__} {v!r}")


def _parse_value(text: str) -> Any:
    """A TOML value; a bare word that is not TOML (``nonlinear``) is taken as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and text[0] in "[{\"'":
            raise
        return text


def apply_overrides(table: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a deep copy of `table` with ``key.path[i].name=value`` overrides applied in order.

    Parameters
    ----------
    table : Mapping
        Parsed TOML tables; not modified.
    overrides : sequence of str
        E.g. ``["operation.speed_km_h=250", "pantographs[0].static_uplift_N=100"]``; values are TOML values,
        bare words are strings. Missing intermediate tables are created; array indices must exist.

    Returns
    -------
    dict
        The updated copy.
    """
    result = copy.deepcopy(dict(table))
    for override in overrides:
        key, eq, text = (part.strip() for part in override.partition("="))
        bad = functools.partial(_override_error, override, key)
        if not eq or not key or not text:
            raise bad("no '='" if not eq else "empty key" if not key else "empty value")
        try:
            value = _parse_value(text)
        except tomllib.TOMLDecodeError as err:
            raise bad(f"invalid TOML value: {err}") from None
        _set_path(result, _key_steps(key, bad), value, bad)
    return result


def apply_values(table: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`apply_overrides` with values that are already Python values: ``{"operation.speed_km_h": 250.0}``.

    For callers that hold typed values (an FMU's parameters): nothing is formatted as text and parsed back.
    The keys are checked as an override's are; the values as every scenario value is, when the tables are
    loaded.
    """
    result = copy.deepcopy(dict(table))
    for key, value in values.items():
        bad = functools.partial(_override_error, f"{key}={value!r}", key)
        _set_path(result, _key_steps(key, bad), value, bad)
    return result


def _override_error(override: str, key: str, why: str) -> ParameterError:
    """The error for the ``--set`` override `override` (of `key`): what is wrong with it, and the expected form."""
    return ParameterError(f'bad override "{override}": {why} (expected KEY=VALUE, '
                          f'e.g. operation.speed_km_h=250)', key=key)


def _key_steps(key: str, bad: Callable[[str], ParameterError]) -> list[str | int]:
    """The table names and array indices of a dotted key: ``"a.b[2].c"`` is ``["a", "b", 2, "c"]``."""
    steps: list[str | int] = []
    for segment in key.split("."):
        match = _SEGMENT.match(segment)
        if match is None:
            raise bad(f"malformed key segment {segment!r}")
        steps += [match[1], *(int(i) for i in re.findall(r"\d+", match[2]))]
    return steps


def _set_path(result: dict[str, Any], steps: list[str | int], value: Any,
              bad: Callable[[str], ParameterError]) -> None:
    """Set the entry at `steps` in `result` to `value`, creating missing tables (never arrays) on the way."""
    node: Any = result
    done = ""  # the key of `node`, as the user would write it
    for n, step in enumerate(steps):
        _check_step(node, steps, n, done, bad)
        if n + 1 == len(steps):
            node[step] = value
        else:
            node = node.get(step) if isinstance(node, dict) else node[step]
        done = f"{done}[{step}]" if isinstance(step, int) else _join(done, step)


def _check_step(node: Any, steps: list[str | int], n: int, done: str, bad: Callable[[str], ParameterError]) -> None:
    """Raise `bad` unless ``steps[n]`` can be taken in `node` (the entry at key `done`); a table name that
    another name follows gets its table created if it is missing."""
    step = steps[n]
    if isinstance(step, str):
        if isinstance(node, list):
            raise bad(_array_not_indexed(node, steps, n, done))
        if not isinstance(node, dict):
            raise bad(f"{done} is not a table")
        if n + 1 < len(steps) and isinstance(steps[n + 1], str):
            if n == 0 and step == "line" and "line" not in node and "lines" in node:
                # a [line] made here would sit beside the scenario's [[lines]] and miss every required key; the
                # override's form is right, so not bad()'s "expected KEY=VALUE"
                rest = ".".join(str(x) for x in steps[1:])
                raise ParameterError(f"override of line.{rest}: this scenario has [[lines]], not [line]: give the "
                                     f"OCL's index, lines[0].{rest}", key=f"line.{rest}")
            node.setdefault(step, {})  # create missing tables, but never arrays
    elif not isinstance(node, list):
        raise bad(f"{done} is not an array")
    elif step >= len(node):
        raise bad(f"index {done}[{step}] is out of range ({done} has {_elements(len(node))})")


def _array_not_indexed(node: list[Any], steps: list[str | int], n: int, done: str) -> str:
    """Why a name ``steps[n]`` cannot follow the array `node` (at key `done`), with the key corrected."""
    # the likely slip: a dotted index (pantographs.0.x) or none at all (pantographs.x)
    step = str(steps[n])
    index = int(step) if step.isdigit() else 0
    if index >= len(node):
        return f"{done} is an array ({_elements(len(node))}): index {index} is out of range"
    fix = f"{done}[{index}]"
    for x in steps[n + 1:] if step.isdigit() else steps[n:]:
        fix = f"{fix}[{x}]" if isinstance(x, int) else f"{fix}.{x}"
    return f"{done} is an array ({_elements(len(node))}): index it, as in {fix}"


def _elements(n: int) -> str:
    return f"{n} element" + ("" if n == 1 else "s")


def merge_tables(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """Return a deep copy of `base` with `changes` laid over it, table by table.

    A table in `changes` is merged into the base's table of the same name, key by key and recursively;
    any other value, arrays (arrays of tables too, e.g. ``[[pantographs]]``) included, replaces the
    base's value as a whole.

    Parameters
    ----------
    base, changes : Mapping
        Parsed TOML tables; not modified.

    Returns
    -------
    dict
        The merged copy.
    """
    result = copy.deepcopy(dict(base))
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(result.get(key), Mapping):
            result[key] = merge_tables(result[key], value)
        else:
            result[key] = copy.deepcopy(value)
    return result


def _type_text(hint: Any, plural: bool = False) -> str:
    """Short type name for messages and :func:`describe`: ``float``, ``table``, ``array of tables``."""
    inner = _optional_inner(hint)
    if inner is not None:
        return _type_text(inner) + " (optional)"
    if dataclasses.is_dataclass(hint):
        return "tables" if plural else "table"
    if get_origin(hint) is tuple:
        return "array of " + _type_text(get_args(hint)[0], plural=True)
    if get_origin(hint) is Literal:
        return "one of " + ", ".join(map(_show, get_args(hint)))
    return getattr(hint, "__name__", str(hint))


def describe(cls: type) -> list[dict[str, Any]]:
    """List the parameters of a dataclass for documentation and ``--help``, nested ones flattened.

    Parameters
    ----------
    cls : type
        Parameter dataclass.

    Returns
    -------
    list of dict
        One dict per field, with keys ``name`` (dotted; ``pans[].mass_kg`` inside arrays of tables),
        ``type``, ``unit``, ``default`` (None when required), ``required``, ``range`` and ``doc``; a
        table or array of tables is followed by the rows of its fields.
    """
    return _describe(cls, "")


def _describe(cls: type, prefix: str) -> list[dict[str, Any]]:
    hints = get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        hint, name = hints[f.name], _join(prefix, f.name)
        required = f.default is MISSING and f.default_factory is MISSING and _optional_inner(hint) is None
        default = f.default_factory() if callable(f.default_factory) else f.default
        rows.append({"name": name, "type": _type_text(hint), "unit": f.metadata.get("unit", ""),
                     "default": None if default is MISSING else to_dict(default), "required": required,
                     "range": _range_text(f.metadata), "doc": f.metadata.get("doc", "")})
        inner = _optional_inner(hint) or hint
        if dataclasses.is_dataclass(inner):
            rows += _describe(inner, name)  # type: ignore[arg-type]
        elif get_origin(inner) is tuple and dataclasses.is_dataclass(get_args(inner)[0]):
            rows += _describe(get_args(inner)[0], name + "[]")
    return rows


def to_dict(obj: Any) -> Any:
    """Turn a (nested) parameter dataclass into plain TOML/JSON-compatible data.

    Tuples become lists and None fields are omitted (TOML has no null), so that
    ``load_dataclass(type(obj), to_dict(obj)) == obj``.

    Parameters
    ----------
    obj : Any
        Parameter dataclass instance, or a value inside one.

    Returns
    -------
    Any
        Dicts, lists and scalars.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.init and getattr(obj, f.name) is not None}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj
