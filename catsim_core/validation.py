"""Validation: the EN 50318 reference case against its acceptance ranges, and a run against measurements.

:func:`validate_en50318` runs the EN 50318 reference case once per speed and compares the statistics of the
leading pantograph with the acceptance ranges: by default the shipped reconstruction (``en50318_2002``, most
inputs [S]/[U]: the standard's Annex A tables are not public here) with :data:`EN50318_2002_RANGES`; with a
reference file, the scenario and ranges it gives (an engineer who holds the standard, 2002 or 2018, puts its
tables there). :func:`validate_measured` compares a run with measured statistics per evaluated section, as
EN 50318:2018 asks for line tests. Both return plain data (JSON-ready) and print nothing; the
``catsim validate`` command formats it.

A reference file (TOML)::

    standard = "EN 50318:2018"           # a label for the report
    [scenario]                           # a scenario, as in a scenario file: a base plus values
    base = "en50318_2002"
    line.presag_m = 0.05
    [[ranges]]                           # en50318: per speed, [min, max] of any quantity
    speed_km_h = 250.0
    mean_N = [110.0, 120.0]
    std_N = [26.0, 31.0]
    [[sections]]                         # measured: per evaluated section, the measured figures
    name = "km 12.3 to 12.4"
    speed_km_h = 280.0
    statistics_start_m = 240.0
    statistics_end_m = 360.0
    mean_N = {value = 118.0, tolerance = 6.0}        # or {value, tolerance_percent}, or [min, max]
    max_uplift_at_support_mm = [45.0, 60.0]

A quantity passes when ``min <= value <= max`` exactly, without rounding; a value that is not finite fails.
The physical inputs of the scenario are never adjusted here: only the speed and the solver mode change
between cases (the inputs are a reconstruction: see the provenance comment on each value of the scenario).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from catsim_core.params import ParameterError, load_toml
from catsim_core.scenario import bundled_scenario, load_scenario_table, resolved_table, scenario_path
from catsim_core.simulation import passage_statistics, simulate

__all__ = ["EN50318_2002_RANGES", "QUANTITIES", "SHIPPED_REFERENCE", "STANDARD", "ValidationProgress",
           "input_provenance", "validate_en50318", "validate_measured"]

SHIPPED_REFERENCE = "shipped reconstruction"
"""The ``reference`` of a report made with the shipped EN 50318:2002 reconstruction and its ranges."""

STANDARD = "EN 50318:2002"

#: Acceptance ranges ``(min, max)`` per speed in km/h and quantity, in the unit of the quantity's name.
#: Source: the acceptance ranges of the EN 50318:2002 reference model, tagged [C] (confirmed in a primary
#: or near-primary source).
#: Read-only: a gate must not be loosened at run time.
EN50318_2002_RANGES: Mapping[float, Mapping[str, tuple[float, float]]] = MappingProxyType({
    250.0: MappingProxyType({
        "mean_N": (110.0, 120.0),
        "std_N": (26.0, 31.0),
        "stat_max_N": (190.0, 210.0),
        "stat_min_N": (20.0, 40.0),
        "max_N": (175.0, 210.0),
        "min_N": (50.0, 75.0),
        "max_uplift_at_support_mm": (48.0, 55.0),
        "contact_loss_percent": (0.0, 0.0),
    }),
    300.0: MappingProxyType({
        "mean_N": (110.0, 120.0),
        "std_N": (32.0, 40.0),
        "stat_max_N": (210.0, 230.0),
        "stat_min_N": (-5.0, 20.0),
        "max_N": (190.0, 225.0),
        "min_N": (30.0, 55.0),
        "max_uplift_at_support_mm": (55.0, 65.0),
        "contact_loss_percent": (0.0, 0.0),
    }),
})

QUANTITIES = ("mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N", "max_uplift_at_support_mm",
              "contact_loss_percent")
"""The quantities a reference may give a range or a measured value of (those of EN 50318)."""

#: Progress of a validation run: ``progress(case_label, step, n_steps)``, e.g. ``("250 km/h", 400, 6480)``.
ValidationProgress = Callable[[str, int, int], None]


def _in_range(value: float, low: float, high: float) -> bool:
    return math.isfinite(value) and low <= value <= high


def validate_en50318(
    mode: Literal["linearized", "nonlinear"] | None = None,
    progress: ValidationProgress | None = None,
    reference: str | Path | None = None,
) -> dict[str, Any]:
    """Run the EN 50318 reference case at each speed of its ranges and check it.

    Parameters
    ----------
    mode : {"linearized", "nonlinear"}, optional
        ``solver.mode`` of the runs; default: the scenario's own (the shipped case's is linearized).
    progress : callable(case_label, step, n_steps), optional
        Called during each run (about 200 times per case).
    reference : path, optional
        A reference file (see module docstring) with the scenario and the ranges per speed; default: the
        shipped reconstruction ``en50318_2002`` with :data:`EN50318_2002_RANGES`.

    Returns
    -------
    dict
        ``{"standard", "reference", "pass", "cases": [...]}``; ``reference`` is the file, or
        :data:`SHIPPED_REFERENCE`. Each case holds ``speed_km_h``, ``static_uplift_N``, ``mode``, ``n_dof``,
        ``element_length_m``, ``dt_s``, ``pass``, ``inputs_provenance`` (count of the scenario's values by
        provenance tag, :func:`input_provenance`) and ``quantities``, a dict from quantity name (``mean_N``,
        ..., ``contact_loss_percent``) to ``{"value", "min", "max", "pass"}``. The statistics are those of the
        leading pantograph over the scenario's evaluation window.

    Raises
    ------
    ParameterError
        If ``mode`` is not a solver mode, or the reference file is not one (named key and value).
    ContactSearchError
        If the pantograph leaves the contact wire.
    """
    if reference is None:
        path = bundled_scenario("en50318_2002")
        standard, label, table, source = STANDARD, SHIPPED_REFERENCE, load_toml(path), path
        speeds = {float(v): dict(r) for v, r in EN50318_2002_RANGES.items()}
    else:
        ref = _load_reference(reference, "ranges")
        standard, label, table, source = ref["standard"], str(Path(reference).resolve()), ref["scenario"], Path(reference)
        speeds = {}
        for k, entry in enumerate(ref["entries"]):
            speed = _number(entry, "speed_km_h", f"[[ranges]] {k + 1}", source)
            if speed in speeds:  # the later would replace the earlier, and its ranges go unchecked
                raise ParameterError(f"[[ranges]] {k + 1}: speed_km_h = {entry['speed_km_h']!r} repeats an earlier "
                                     f"entry's speed; give each speed's ranges in one [[ranges]] [in {source}]",
                                     key="speed_km_h", value=speed, source=str(source))
            speeds[speed] = {q: _bounds(entry[q], f"[[ranges]] {k + 1}: {q}", source)
                             for q in entry if q != "speed_km_h"}
    provenance = input_provenance(table, source, reference=reference is not None)
    # every case's scenario first: a bad speed in the last case is refused before the first case runs
    scenarios = {v: _case_scenario(table, source, v, mode, "ranges", k, reference=reference is not None)
                 for k, v in enumerate(speeds)}
    cases = []
    for speed_km_h, ranges in speeds.items():
        scenario = scenarios[speed_km_h]
        result = simulate(scenario, progress=_reporter(progress, f"{speed_km_h:g} km/h"))
        stats = result.statistics[0]
        values = {**stats.contact_force.as_dict(), "max_uplift_at_support_mm": stats.max_uplift_at_support_mm}
        quantities = _check(values, ranges)
        cases.append({
            "speed_km_h": speed_km_h,
            "static_uplift_N": scenario.pantographs[0].static_uplift_N,
            "mode": scenario.solver.mode,
            "n_dof": result.n_dof,
            "element_length_m": scenario.solver.element_length_m,
            "dt_s": scenario.solver.time_step_s,
            "pass": all(q["pass"] for q in quantities.values()),
            "inputs_provenance": provenance,
            "quantities": quantities,
        })
    return {"standard": standard, "reference": label, "pass": all(c["pass"] for c in cases), "cases": cases}


_SECTION_KEYS = ("name", "speed_km_h", "statistics_start_m", "statistics_end_m")
"""The keys of a ``[[sections]]`` entry that are not measured quantities."""


def validate_measured(reference: str | Path, mode: Literal["linearized", "nonlinear"] | None = None,
                      progress: ValidationProgress | None = None) -> dict[str, Any]:
    """Compare a run of the reference file's scenario with the measured statistics of each of its sections.

    One run per speed of the sections; each section's statistics are those of the leading pantograph over its
    own window (``statistics_start_m`` .. ``statistics_end_m``, inside the run). A measured value with a
    tolerance passes within ``value +- tolerance`` (or ``tolerance_percent`` of the value); a range passes
    within it.

    Returns
    -------
    dict
        ``{"standard", "reference", "pass", "cases": [...]}`` as :func:`validate_en50318`, each case also with
        ``section`` and ``window_m``, each quantity also with ``measured`` (the measured value, or None for a
        range).
    """
    from catsim_core.model import build_model

    source = Path(reference)
    ref = _load_reference(reference, "sections")
    provenance = input_provenance(ref["scenario"], source, reference=True)
    by_speed: dict[float, list[tuple[int, Mapping[str, Any]]]] = {}
    for k, entry in enumerate(ref["entries"]):
        by_speed.setdefault(_number(entry, "speed_km_h", f"[[sections]] {k + 1}", source), []).append((k, entry))
    # every case's scenario and windows first: a bad entry is refused before the first case runs
    planned = {v: _measured_case(ref["scenario"], source, v, mode, entries) for v, entries in by_speed.items()}
    for entries in by_speed.values():  # and every measured figure, before the first run
        for k, entry in entries:
            _section_figures(entry, k, source)
    cases: list[dict[str, Any]] = []
    for speed_km_h, entries in by_speed.items():
        scenario, windows = planned[speed_km_h]
        model = build_model(scenario)
        result = simulate(scenario, model=model, progress=_reporter(progress, f"{speed_km_h:g} km/h"))
        for (k, entry), window in zip(entries, windows):
            stats = passage_statistics(model, result.history, scenario.output, window=window)[0]
            values = {**stats.contact_force.as_dict(), "max_uplift_at_support_mm": stats.max_uplift_at_support_mm}
            measured, ranges = _section_figures(entry, k, source)
            quantities = _check(values, ranges)
            for q in quantities:
                quantities[q]["measured"] = measured[q]
            cases.append({"section": str(entry.get("name", f"section {k + 1}")), "speed_km_h": speed_km_h,
                          "window_m": list(window), "static_uplift_N": scenario.pantographs[0].static_uplift_N,
                          "mode": scenario.solver.mode, "n_dof": result.n_dof,
                          "element_length_m": scenario.solver.element_length_m,
                          "dt_s": scenario.solver.time_step_s,
                          "pass": all(q["pass"] for q in quantities.values()),
                          "inputs_provenance": provenance, "quantities": quantities})
    return {"standard": ref["standard"], "reference": str(source.resolve()), "pass": all(c["pass"] for c in cases),
            "cases": cases}


def _section_figures(entry: Mapping[str, Any], k: int, source: Path
                     ) -> tuple[dict[str, float | None], dict[str, tuple[float, float]]]:
    """A ``[[sections]]`` entry's measured value (or None for a range) and acceptance range per quantity."""
    measured, ranges = {}, {}
    for q in entry:
        if q not in _SECTION_KEYS:
            measured[q], ranges[q] = _measured(entry[q], f"[[sections]] {k + 1}: {q}", source)
    return measured, ranges


def _measured_case(table: Mapping[str, Any], source: Path, speed_km_h: float, mode: str | None,
                   entries: list[tuple[int, Mapping[str, Any]]]) -> tuple[Any, list[tuple[float, float]]]:
    """The scenario of the ``[[sections]]`` ``entries`` (index, entry) at one speed, and their windows.

    The run's evaluation window is the sections' (the base scenario's own is not used, so it is not asked to
    lie inside the run): each section is checked against the run first, by name."""
    ends = [(_number(e, "statistics_start_m", f"[[sections]] {k + 1}", source),
             _number(e, "statistics_end_m", f"[[sections]] {k + 1}", source)) for k, e in entries]
    op = resolved_table(table, source).get("operation")
    run = [v for v in ((op.get("start_m"), op.get("end_m")) if isinstance(op, Mapping) else ())
           if isinstance(v, int | float) and not isinstance(v, bool)]
    if len(run) == 2:
        start, end = float(run[0]), float(run[1])
        for (k, _), (a, b) in zip(entries, ends):  # the loader checks the run's own values after this
            if not start <= a < b <= end:
                raise ParameterError(f"[[sections]] {k + 1}: the window {a:g} .. {b:g} m must lie inside the run "
                                     f"{start:g} .. {end:g} m [in {source}]", key="statistics_start_m",
                                     value=[a, b], source=str(source))
    window = [f"output.statistics_start_m={min(a for a, _ in ends)!r}",
              f"output.statistics_end_m={max(b for _, b in ends)!r}"]
    try:
        scenario = _case_scenario(table, source, speed_km_h, mode, "sections", entries[0][0], window, reference=True)
    except ParameterError as err:
        if not err.key.startswith("output.statistics"):
            raise
        names = ", ".join(str(k + 1) for k, _ in entries)
        raise ParameterError(f"[[sections]] {names} at {speed_km_h:g} km/h, their windows {window[0].split('=')[1]} "
                             f".. {window[1].split('=')[1]} m together: {err}", key="statistics_start_m",
                             value=err.value, source=str(source)) from None
    return scenario, [_section_window(scenario, entry, k, source) for k, entry in entries]


def _case_scenario(table: Mapping[str, Any], source: Path, speed_km_h: float, mode: str | None, entries: str,
                   k: int, extra: Sequence[str] = (), *, reference: bool) -> Any:
    """The scenario of entry ``k`` of ``[[entries]]`` at ``speed_km_h`` (and ``mode`` unless None); a refused
    speed is named with its entry, and a reference's scenario table without ``base`` is told it may need one."""
    if not speed_km_h > 0.0:  # a standing train has no passage to compare
        raise ParameterError(f"[[{entries}]] {k + 1}: speed_km_h = {speed_km_h!r} is not allowed: > 0 km/h (a "
                             f"passage) [in {source}]", key="speed_km_h", value=speed_km_h, source=str(source))
    overrides = [f"operation.speed_km_h={speed_km_h!r}", *([f"solver.mode={mode}"] if mode else []), *extra]
    try:
        return load_scenario_table(table, source, overrides)
    except ParameterError as err:
        if err.key == "operation.speed_km_h":
            text = re.sub(r" \[in [^\]]*\]$", "", str(err))
            raise ParameterError(f"[[{entries}]] {k + 1}: speed_km_h = {speed_km_h!r} gives {text} [in {source}]",
                                 key="speed_km_h", value=speed_km_h, source=str(source)) from None
        if reference and "base" not in table and not err.key.startswith("output.statistics"):
            raise ParameterError(f"{err} (the reference's [scenario] has no base: it is then a whole scenario; "
                                 f"base = \"en50318_2002\" or a scenario file takes the rest from it)",
                                 key=err.key, value=err.value, source=err.source) from None
        raise


def _reporter(progress: ValidationProgress | None, label: str) -> Callable[[int, int], None]:
    def report(step: int, n_steps: int) -> None:
        if progress is not None:
            progress(label, step, n_steps)
    return report


def _check(values: Mapping[str, Any], ranges: Mapping[str, tuple[float, float]]) -> dict[str, dict[str, Any]]:
    out = {}
    for name, (low, high) in ranges.items():
        value = float(values[name])
        out[name] = {"value": value, "min": low, "max": high, "pass": _in_range(value, low, high)}
    return out


def _load_reference(path: str | Path, entries: str) -> dict[str, Any]:
    """The reference file's ``standard``, ``scenario`` table and its list ``entries`` (ranges or sections)."""
    source = Path(path)
    table = load_toml(source, "reference")
    allowed = ("standard", "scenario", entries)
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ParameterError(f"unknown key {unknown[0]!r} in the reference file; allowed: {', '.join(allowed)} "
                             f"[in {source}]", key=unknown[0], source=str(source))
    scenario = table.get("scenario")
    if not isinstance(scenario, Mapping) or not scenario:
        raise ParameterError(f"the reference file needs a [scenario] table (base = \"en50318_2002\" or a file, "
                             f"plus values) [in {source}]", key="scenario", source=str(source))
    operation = scenario.get("operation")
    if isinstance(operation, Mapping) and "speed_km_h" in operation:  # each case runs at its entry's speed
        raise ParameterError(f"scenario.operation.speed_km_h = {operation['speed_km_h']!r} is not allowed in a "
                             f"reference file: each [[{entries}]] entry gives its speed_km_h [in {source}]",
                             key="scenario.operation.speed_km_h", value=operation["speed_km_h"], source=str(source))
    rows = table.get(entries)
    if not isinstance(rows, list) or not rows or not all(isinstance(r, Mapping) for r in rows):
        raise ParameterError(f"the reference file needs one or more [[{entries}]] tables [in {source}]",
                             key=entries, source=str(source))
    keys = {"ranges": ("speed_km_h",), "sections": _SECTION_KEYS}[entries]
    for k, row in enumerate(rows):
        for q in row:
            if q not in keys and q not in QUANTITIES:
                raise ParameterError(f"[[{entries}]] {k + 1}: unknown quantity {q!r}; allowed: "
                                     f"{', '.join(keys + QUANTITIES)} [in {source}]", key=q, source=str(source))
        if not any(q in QUANTITIES for q in row):  # an entry that checks nothing would pass
            raise ParameterError(f"[[{entries}]] {k + 1} gives no quantity to check; give one or more of "
                                 f"{', '.join(QUANTITIES)} [in {source}]", key=entries, source=str(source))
    return {"standard": str(table.get("standard", "reference")), "scenario": dict(scenario), "entries": rows}


def _section_window(scenario: Any, entry: Mapping[str, Any], k: int, source: Path) -> tuple[float, float]:
    """A ``[[sections]]`` entry's window (m): inside the run, and at least one step's travel long so that it
    holds a sample."""
    where = f"[[sections]] {k + 1}"
    a, b = (_number(entry, key, where, source) for key in ("statistics_start_m", "statistics_end_m"))
    op = scenario.operation
    if not op.start_m <= a < b <= op.end_m:
        raise ParameterError(f"{where}: the window {a:g} .. {b:g} m must lie inside the run {op.start_m:g} .. "
                             f"{op.end_m:g} m [in {source}]", key="statistics_start_m", value=[a, b],
                             source=str(source))
    travel = scenario.step_travel_m
    if b - a < travel:
        raise ParameterError(f"{where}: the window {a:g} .. {b:g} m must be at least one step's travel long, "
                             f"{travel:.4g} m, so that it holds a sample [in {source}]", key="statistics_end_m",
                             value=[a, b], source=str(source))
    return a, b


def _number(entry: Mapping[str, Any], key: str, where: str, source: Path) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParameterError(f"{where}: {key} = {value!r} must be a number [in {source}]", key=key, value=value,
                             source=str(source))
    return float(value)


def _bounds(value: Any, where: str, source: Path) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or value[0] > value[1]:
        raise ParameterError(f"{where} = {value!r} must be a range [min, max] with min <= max [in {source}]",
                             value=value, source=str(source))
    return float(value[0]), float(value[1])


def _measured(value: Any, where: str, source: Path) -> tuple[float | None, tuple[float, float]]:
    """(measured value or None, acceptance range) of a section's quantity."""
    if isinstance(value, list):
        return None, _bounds(value, where, source)
    if isinstance(value, Mapping) and "value" in value and len(value) == 2 and \
            ("tolerance" in value or "tolerance_percent" in value):
        v = _number(value, "value", where, source)
        key = "tolerance" if "tolerance" in value else "tolerance_percent"
        given = _number(value, key, where, source)
        if given < 0:  # checked as given: a percentage of a value of 0 would hide its sign
            raise ParameterError(f"{where}: {key} = {value[key]!r} is not allowed: >= 0 [in {source}]", key=key,
                                 value=value[key], source=str(source))
        tol = given if key == "tolerance" else abs(v) * given / 100.0
        return v, (v - tol, v + tol)
    raise ParameterError(f"{where} = {value!r} must be {{value = x, tolerance = t}}, {{value = x, "
                         f"tolerance_percent = p}} or a range [min, max] [in {source}]", value=value,
                         source=str(source))


_TAG = re.compile(r"\[(C|S|U|D)(?=[\],/ ])")  # the first tag of a value's comment: [S], [S, Bruni 2015], [S]/[U]
_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_VALUE = re.compile(r"^\s*([A-Za-z0-9_.\"-]+)\s*=")


def input_provenance(table: Mapping[str, Any], source: Path, reference: bool = False) -> dict[str, int]:
    """How many of a scenario's values carry each provenance tag (``[C]``, ``[S]``, ``[U]``, ``[D]``).

    Counts the value lines of the scenario's files (``source`` and the ``base`` chain its ``table`` names),
    each key once, the file that sets it last winning; a value without a tag in its comment counts as
    ``untagged``. With ``reference``, ``source`` is a reference file: only the values of its ``scenario``
    table count from it, however the TOML writes them (``[scenario]``, ``[scenario.line]``,
    ``scenario.line.presag_m = ...``).
    """
    files: list[Path] = []
    here, current = source, dict(table)
    for _ in range(20):  # the loader refuses cycles; the walk stops at a file without base
        base = current.get("base")
        if not isinstance(base, str) or not base:
            break
        path = scenario_path(base, here)
        files.append(path)
        here, current = path, load_toml(path)
    tags: dict[str, str] = {}
    for path in reversed(files):
        tags.update(_tags_of(path.read_text(encoding="utf-8"), ""))
    own = source.read_text(encoding="utf-8")
    tags.update(_tags_of(own, "scenario" if reference else ""))
    counts = {"C": 0, "S": 0, "U": 0, "D": 0, "untagged": 0}
    for tag in tags.values():
        counts[tag] += 1
    return counts


def _tags_of(text: str, inside: str) -> dict[str, str]:
    """Tag of every value line of a TOML text, by its dotted key (within table ``inside`` only, if given)."""
    out: dict[str, str] = {}
    table = ""
    for line in text.splitlines():
        header = _HEADER.match(line)
        if header:
            table = header.group(1).strip()
            continue
        value = _VALUE.match(line)
        if not value:
            continue
        # the full dotted key, whether the table header or the key itself carries the path
        key = ".".join(part.strip('"') for part in value.group(1).split("."))
        full = f"{table}.{key}" if table else key
        if inside:
            if not full.startswith(inside + "."):
                continue
            full = full[len(inside) + 1:]
        if full.rsplit(".", 1)[-1] in ("base", "description", "name", "provenance"):  # labels, not inputs
            continue
        comment = line.split("#", 1)[1] if "#" in line else ""
        tag = _TAG.search(comment)
        out[full] = tag.group(1) if tag else "untagged"
    return out
