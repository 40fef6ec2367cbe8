"""Parameter studies: many runs of a scenario with values varied, on dask.distributed.

A study file (TOML) names a scenario and what varies::

    scenario = "en50318_2002"            # a shipped name, or a file relative to the study file
    description = "..."                  # optional

    [grid]                               # every combination of the listed values
    "operation.speed_km_h" = [250.0, 300.0]

    [[cases]]                            # explicit assignments; a case may name its own scenario
    "environment.temperature_change_K" = 30.0

    [sample]                             # n Latin-hypercube samples of the distributions
    n = 16
    seed = 1
    "line.presag_m" = {uniform = [0.0, 0.055]}
    "pantographs[0].static_uplift_N" = {normal = [120.0, 5.0]}
    "line.dropper.positions_m" = {choice = [[5.0, 10.5, 17.0], [4.9, 11.2, 17.5]]}

The keys are the dotted scenario keys of ``catsim run --set``. The three parts combine: the cases of a
study are every grid point with every sample and every explicit case (an absent part counts as one empty
assignment), and a key may vary in one part only. Every key and value is checked as ``--set`` checks it
(applied alone to the scenario: an unknown key, a wrong type, a value out of its range) before any run starts,
with the same one-line error; what the scenario's checks across fields refuse is judged on each case's whole
set of values, and a case they refuse (an evaluation window past the end of the run, say) becomes a failed
case with its message, and the others run.

Each case is one task on a dask.distributed cluster (a ``LocalCluster`` of worker processes with one thread
each, or a running scheduler): it builds, runs and summarises its scenario and returns the summary (and,
if asked, the time series). The client writes ``DIR/cases/<case_id>/summary.json`` as each case ends.
``case_id`` is a hash of the case's resolved scenario (the scenario file with its base merged in and the
case's values applied, with catsim's version and a digest of its code), so the same case of the same code
always gets the same folder: a study run again skips the cases
whose summary is there (``cached``), so a killed study resumes where it stopped. A case that fails (its
exception, or its worker dying) is retried by dask ``retries`` times and then recorded as failed with its
error line; it never stops the others. At the end ``DIR/sweep.json``, ``DIR/results.csv`` (one row per
case and pantograph) and, where pyarrow is installed, ``DIR/results.parquet`` are written.

dask is imported only when a study runs: the core imports without it (``pip install 'catsim[sweep]'``).
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import itertools
import json
import math
import os
import time
import uuid
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from catsim_core.history import named_channels
from catsim_core.params import InputWarning, ParameterError, apply_overrides, load_toml, shipped_toml, toml_value
from catsim_core.results import write_json, write_timeseries_csv
from catsim_core.scenario import data_files, load_scenario, scenario_path, scenario_table

__all__ = ["Case", "CaseTask", "Study", "StudyProgress", "bundled_study", "case_id", "case_summary", "load_study",
           "run_case", "run_study"]

STUDY_KEYS = ("scenario", "description", "grid", "cases", "sample")
DISTRIBUTIONS = ("uniform", "normal", "choice")

#: ``progress(done, failed, cached, total, elapsed_s)`` after every finished case.
StudyProgress = Callable[[int, int, int, int, float], None]


@dataclass(frozen=True)
class Case:
    """One run of a study.

    Attributes
    ----------
    case_id : str
        Hash of the resolved scenario (16 hex digits): the folder ``cases/<case_id>``.
    values : dict
        The varied values, by dotted key (what the case is, in the study's terms).
    scenario : str
        The scenario file the case starts from.
    overrides : tuple of str
        ``values`` as ``dotted.key=value`` overrides of ``load_scenario``.
    invalid : str
        Why the scenario refuses the combination ("" for a valid case).
    """

    case_id: str
    values: dict[str, Any]
    scenario: str
    overrides: tuple[str, ...]
    invalid: str = ""


@dataclass(frozen=True)
class Study:
    """A loaded study file: its cases and what varies.

    Attributes
    ----------
    source : Path
        The study file.
    scenario : Path
        The scenario the cases start from (a case may name another).
    description : str
    keys : tuple of str
        Every varied key, grid keys first, then explicit-case keys, then sampled keys.
    grid_keys, sampled_keys : tuple of str
        The keys of ``[grid]`` and of ``[sample]``.
    cases : tuple of Case
    """

    source: Path
    scenario: Path
    description: str
    keys: tuple[str, ...]
    grid_keys: tuple[str, ...]
    sampled_keys: tuple[str, ...]
    cases: tuple[Case, ...]


def _resolve_scenario(name: str, study_file: Path, where: str) -> Path:
    """The scenario a study (``where = "scenario"``) or one of its cases names (:func:`scenario_path`)."""
    try:
        return scenario_path(name, study_file, key="scenario").resolve()
    except ParameterError as err:
        if where == "scenario":
            raise
        raise ParameterError(f"{where}: {err}", key="scenario", value=name, source=str(study_file)) from None


def _override(key: str, value: Any) -> str:
    return f"{key}={toml_value(value)}"


def _check_value(scenario: Path, key: str, value: Any, where: str, study_file: Path) -> None:
    """``key = value`` applied alone to ``scenario``, as ``--set`` would be; its error names the study part.

    Only what is wrong whatever the other values (an unknown key, a type, a range) stops the study here: a
    check across fields (a window start beyond the base's end, say) may pass with the case's other values, so
    each case's whole set is judged by :func:`_refusal` (before, a study could never move the evaluation
    window below the base's start)."""
    if isinstance(value, Mapping):  # TOML made a table of it: most often a dotted key written without quotes
        inner = ", ".join(f"{k} = ..." for k in value)
        raise ParameterError(f"{where}: {key} = {{{inner}}} is a table, not a value: a dotted key must be quoted in a "
                             f"study file, e.g. \"{key}.{next(iter(value), 'key')}\" = ... [in {study_file}]", key=key,
                             value=value, source=str(study_file))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(scenario, overrides=[_override(key, value)])
    except ParameterError as err:
        if err.across:
            return
        raise ParameterError(f"{where}: {key} = {toml_value(value)}: {err} [in {study_file}]", key=key,
                             value=value, source=str(study_file)) from None


def _latin_hypercube(sample: Mapping[str, Any], study_file: Path) -> tuple[list[str], list[dict[str, Any]]]:
    """The ``[sample]`` table's keys and its ``n`` Latin-hypercube draws (``seed``: reproducible)."""
    from scipy.stats import qmc

    n, seed = _sample_size(sample, study_file)
    keys = [k for k in sample if k not in ("n", "seed")]
    if not keys:
        raise ParameterError(f"[sample]: no key to sample: add e.g. \"line.presag_m\" = {{uniform = [0.0, 0.055]}} "
                             f"[in {study_file}]", key="sample", source=str(study_file))
    laws = [_sample_law(key, sample[key], study_file) for key in keys]
    u = qmc.LatinHypercube(d=len(keys), seed=seed).random(n)
    rows = [{key: _quantile(kind, args, x) for key, (kind, args), x in zip(keys, laws, draw)} for draw in u]
    return keys, rows


def _sample_size(sample: Mapping[str, Any], study_file: Path) -> tuple[int, int]:
    """The ``[sample]`` table's ``n`` (1 to 100000) and ``seed`` (default 0), checked."""
    n, seed = sample.get("n"), sample.get("seed", 0)
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 100_000:
        raise ParameterError(f"[sample]: n = {n!r} must be a whole number of samples, 1 to 100000 [in {study_file}]",
                             key="sample.n", value=n, source=str(study_file))
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"[sample]: seed = {seed!r} must be a whole number >= 0 [in {study_file}]",
                             key="sample.seed", value=seed, source=str(study_file))
    return n, seed


def _sample_law(key: str, law: Any, study_file: Path) -> tuple[str, list[Any]]:
    """The distribution ``{kind = args}`` that ``[sample]`` gives `key`, checked: ``(kind, args)``."""
    if not isinstance(law, Mapping) or len(law) != 1 or next(iter(law)) not in DISTRIBUTIONS:
        raise ParameterError(f"[sample]: {key} = {law!r} must be one of {{uniform = [low, high]}}, {{normal = "
                             f"[mean, standard deviation]}}, {{choice = [value, ...]}} [in {study_file}]",
                             key=key, value=law, source=str(study_file))
    (kind, args), = law.items()
    if not _law_arguments_ok(kind, args):
        need = {"uniform": "[low, high] with low <= high", "normal": "[mean, standard deviation > 0]",
                "choice": "a list of one or more values"}[kind]
        raise ParameterError(f"[sample]: {key} = {{{kind} = {args!r}}}: {kind} takes {need} [in {study_file}]",
                             key=key, value=args, source=str(study_file))
    return kind, args


def _law_arguments_ok(kind: str, args: Any) -> bool:
    """Whether `args` suit the distribution `kind`: two numbers, low <= high (uniform) or a standard deviation
    > 0 (normal); a list of one or more values (choice)."""
    ok = (isinstance(args, list) and (len(args) >= 1 if kind == "choice" else len(args) == 2)
          and (kind == "choice" or all(isinstance(a, int | float) and not isinstance(a, bool) for a in args)))
    if ok and kind == "uniform":
        ok = args[0] <= args[1]
    if ok and kind == "normal":
        ok = args[1] > 0
    return ok


def _quantile(kind: str, args: list[Any], x: float) -> Any:
    """The value of the distribution ``{kind = args}`` at the probability `x` in [0, 1) of one draw."""
    if kind == "uniform":
        return float(args[0] + (args[1] - args[0]) * x)
    if kind == "normal":
        from scipy.stats import norm

        return float(norm.ppf(x, loc=args[0], scale=args[1]))
    return args[min(int(x * len(args)), len(args) - 1)]


def case_id(scenario: str | Path, overrides: Sequence[str]) -> str:
    """The hash naming a case's folder: its scenario file resolved (base merged in), its overrides applied, and
    the bytes of the data files it names by path (``[line.measured] file``, a 3D pantograph's TOML file,
    :func:`catsim_core.scenario.data_files`): the table holds only their paths,
    so a measurement file changed under the same name would otherwise find the old results cached; and the
    version and code of the catsim that runs it (:func:`source_digest`)."""
    table = apply_overrides(scenario_table(scenario), list(overrides))
    files = data_files(table, Path(scenario).parent)
    if files:
        table["__data_files__"] = {str(p): _file_digest(p) for p in files}
    # and the code that runs it: results cached by another catsim (an upgrade, an edited checkout) are run again
    table["__catsim__"] = _installed_code_digest()
    text = json.dumps(table, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def source_digest(root: Path) -> str:
    """SHA-256 of the code and data a run reads from the package folder ``root``: every ``.py``, ``.toml``,
    ``.csv`` and ``.json`` file under it (compiled caches left out), with its path relative to ``root``."""
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".toml", ".csv", ".json")
                       and "__pycache__" not in p.parts and p.is_file()):
        h.update(path.relative_to(root).as_posix().encode("utf-8") + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _installed_code_digest() -> str:
    """catsim's version, :func:`source_digest` of the catsim_core this process imported and the versions of
    the libraries whose arithmetic a run's figures depend on (read once: a study names many cases)."""
    from importlib import metadata

    import catsim_core

    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "absent"

    libraries = ",".join(f"{n}={version(n)}" for n in ("numpy", "scipy", "numba"))
    return f"{catsim_core.__version__}:{source_digest(Path(catsim_core.__file__).parent)}:{libraries}"


def _file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes ("missing" for none: the loader names that)."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "missing"


def bundled_study(name: str) -> Path:
    """Path of a study shipped with catsim (``en50318_input_uncertainty``, ``speed_sweep``)."""
    return shipped_toml("sweeps", name, "study file and no shipped study")


def load_study(path: str | Path) -> Study:
    """Load and check a study file (see module docstring).

    Raises
    ------
    ParameterError
        An unreadable file, an unknown top-level key, a bad distribution, or a key or value that ``--set``
        would refuse; the message names the part of the study, the key, the value and what is allowed.
    """
    source = Path(path)
    if not source.suffix and not source.exists():
        source = bundled_study(str(path))
    table = load_toml(source, "study")
    unknown = sorted(set(table) - set(STUDY_KEYS))
    if unknown:
        raise ParameterError(f"unknown key {unknown[0]!r} in the study file; allowed: {', '.join(STUDY_KEYS)} "
                             f"[in {source}]", key=unknown[0], source=str(source))
    if "scenario" not in table:
        raise ParameterError(f"missing required key scenario in the study file: the name of a shipped scenario or a "
                             f"scenario file [in {source}]", key="scenario", source=str(source))
    scenario = _resolve_scenario(table["scenario"], source, "scenario")
    grid = table.get("grid", {})
    explicit = table.get("cases", [])
    _check_part_types(grid, explicit, source)
    grid_keys = list(grid)
    for key in grid_keys:
        for value in grid[key]:
            _check_value(scenario, key, value, "[grid]", source)
    case_keys, case_scenarios = _explicit_cases(explicit, scenario, source)
    sampled, samples = _samples(table.get("sample"), scenario, source)
    _check_one_part_per_key(grid_keys, case_keys, sampled, source)
    points = [dict(zip(grid_keys, combo)) for combo in itertools.product(*(grid[k] for k in grid_keys))]
    explicit_rows = [({k: v for k, v in c.items() if k != "scenario"}, s)
                     for c, s in zip(explicit, case_scenarios)] or [({}, scenario)]
    cases = _combined_cases(points, explicit_rows, samples)
    return Study(source, scenario, str(table.get("description", "")), tuple(grid_keys + case_keys + sampled),
                 tuple(grid_keys), tuple(sampled), tuple(cases))


def _check_part_types(grid: Any, explicit: Any, source: Path) -> None:
    """``[grid]`` must be a table of non-empty lists, ``cases`` an array of tables."""
    if isinstance(grid, Mapping):
        for key, values in grid.items():
            if isinstance(values, Mapping):  # a dotted key without quotes
                raise ParameterError(f"[grid]: {key} is a table: a dotted key must be quoted in a study file, e.g. "
                                     f"\"{key}.{next(iter(values), 'key')}\" = [...] [in {source}]", key=key,
                                     source=str(source))
    if not isinstance(grid, Mapping) or not all(isinstance(v, list) and v for v in grid.values()):
        raise ParameterError(f"[grid]: every key takes a non-empty list of values, e.g. \"operation.speed_km_h\" = "
                             f"[250.0, 300.0] [in {source}]", key="grid", source=str(source))
    if not isinstance(explicit, list) or not all(isinstance(c, Mapping) for c in explicit):
        raise ParameterError(f"cases must be an array of tables ([[cases]]) [in {source}]", key="cases",
                             source=str(source))


def _explicit_cases(explicit: list[Mapping[str, Any]], scenario: Path,
                    source: Path) -> tuple[list[str], list[Path]]:
    """The keys the ``[[cases]]`` vary (in order of appearance) and the scenario of each case, every key and
    value checked against the case's scenario."""
    case_keys: list[str] = []
    case_scenarios = []
    for k, case in enumerate(explicit):
        own = _resolve_scenario(case["scenario"], source, f"[[cases]] {k + 1}") if "scenario" in case else scenario
        case_scenarios.append(own)
        for key, value in case.items():
            if key == "scenario":
                continue
            _check_value(own, key, value, f"[[cases]] {k + 1}", source)
            if key not in case_keys:
                case_keys.append(key)
    return case_keys, case_scenarios


def _samples(sample: Any, scenario: Path, source: Path) -> tuple[list[str], list[dict[str, Any]]]:
    """The sampled keys and the draws of a ``[sample]`` table, each value checked; no keys and one empty
    draw without a table."""
    if sample is None:
        return [], [{}]
    if not isinstance(sample, Mapping):
        raise ParameterError(f"sample must be a table ([sample]) [in {source}]", key="sample", source=str(source))
    sampled, samples = _latin_hypercube(sample, source)
    for row in samples:
        for key, value in row.items():
            _check_value(scenario, key, value, "[sample]", source)
    return sampled, samples


def _check_one_part_per_key(grid_keys: list[str], case_keys: list[str], sampled: list[str], source: Path) -> None:
    """A key may vary in one of ``[grid]``, ``[[cases]]`` and ``[sample]`` only."""
    for a, b, name in ((grid_keys, case_keys, "[grid] and [[cases]]"), (grid_keys, sampled, "[grid] and [sample]"),
                       (case_keys, sampled, "[[cases]] and [sample]")):
        both = sorted(set(a) & set(b))
        if both:
            raise ParameterError(f"{both[0]} varies in both {name}: a key may vary in one part only [in {source}]",
                                 key=both[0], source=str(source))


def _combined_cases(points: list[dict[str, Any]], explicit_rows: list[tuple[dict[str, Any], Path]],
                    samples: list[dict[str, Any]]) -> list[Case]:
    """Every grid point with every explicit case (its values and scenario) and every draw, one case per
    resolved scenario (the first of equal ones), each marked with why its scenario refuses it, if it does."""
    cases, seen, repeated = [], set(), 0
    for point, (row, own), drawn in itertools.product(points, explicit_rows, samples):
        values = {**point, **row, **drawn}
        overrides = tuple(_override(k, v) for k, v in values.items())
        cid = case_id(own, overrides)
        if cid in seen:  # the same resolved scenario twice: one case
            repeated += 1
            continue
        seen.add(cid)
        cases.append(Case(cid, values, str(own), overrides, _refusal(own, overrides)))
    if repeated:  # said, since a sample's or a grid's count then differs from the cases run
        warnings.warn(f"{repeated} of the study's {len(cases) + repeated} combinations resolve to the scenario of an "
                      f"earlier one (equal values, a value equal to the scenario's own, or equal draws of a choice) "
                      f"and are run once: {len(cases)} cases, one row each in results.csv", InputWarning, stacklevel=3)
    return cases


def _refusal(scenario: Path, overrides: tuple[str, ...]) -> str:
    """Why `scenario` with `overrides` does not load (its ParameterError's message), or "" if it does."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(scenario, overrides=overrides)
    except ParameterError as err:
        return str(err)
    return ""


# ------------------------------------------------------------------------------------------------ one case
def run_case(case: Case) -> tuple[Any, Any, list[dict[str, str]]]:
    """Load and simulate one case in this process: ``(scenario, result, warnings)``, the warnings as
    ``{"category", "message"}`` of every one the case gave. Raises what the run raises."""
    from catsim_core.simulation import simulate
    from catsim_core.solver.kernel_cache import use_user_cache

    use_user_cache()  # in the worker process, before its first stepper
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenario = load_scenario(case.scenario, overrides=case.overrides)
        result = simulate(scenario)
    shown = [{"category": w.category.__name__, "message": " ".join(str(w.message).split())} for w in caught]
    return scenario, result, shown


def case_summary(case: Case, keep_timeseries: bool = False) -> dict[str, Any]:
    """Build, run and summarise one case (a dask task): ``{"case_id", "summary"[, "timeseries", "sample_every"]}``,
    the time series a :class:`~catsim_core.history.PassageHistory` and the case's ``output.sample_every``.

    Runs in a worker process; raises what the run raises (a ParameterError, a StepError): :func:`_attempt`
    returns a refused case as a :class:`CaseFailure`, and dask retries the rest. Another task given to :func:`run_study` returns the same keys and may add ``"files"``, a
    ``{name: text}`` of files to write into the case's folder.
    """
    from catsim_core.summary import run_summary

    scenario, result, shown = run_case(case)
    out: dict[str, Any] = {"case_id": case.case_id,
                           "summary": run_summary(Path(case.scenario), list(case.overrides), scenario, result, shown)}
    if keep_timeseries:
        out["timeseries"] = result.history
        out["sample_every"] = scenario.output.sample_every
    return out


CaseTask = Callable[[Case, bool], dict[str, Any]]
"""A study's task, ``task(case, keep_timeseries)``: :func:`case_summary` or one that returns what it does."""


# ------------------------------------------------------------------------------------------------ a study
def run_study(study: Study, out_dir: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              retries: int = 1, keep_timeseries: bool = False, serial: bool = False,
              progress: StudyProgress | None = None, task: CaseTask = case_summary) -> dict[str, Any]:
    """Run every case not already in ``out_dir`` and write the study's results (see module docstring).

    Parameters
    ----------
    study : Study
    out_dir : path
        Results folder: ``cases/<case_id>/summary.json``, ``sweep.json``, ``results.csv``.
    workers : int, optional
        Worker processes of the LocalCluster (one thread each); default: the machine's cores.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:port``); then no cluster is started.
    retries : int
        How often a failed case is tried again before it is recorded as failed.
    keep_timeseries : bool
        Also bring each case's time series back and write ``cases/<case_id>/timeseries.csv``.
    serial : bool
        Run the cases one after the other in this process, without dask (a reference for benchmarks).
    progress : callable, optional
        ``progress(done, failed, cached, total, elapsed_s)`` after each case.
    task : callable, optional
        What runs each case (:data:`CaseTask`, a module-level function for dask to send); default
        :func:`case_summary`. The ``"files"`` it returns are written into the case's folder.

    Returns
    -------
    dict
        The content of ``sweep.json``.
    """
    if not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries = {retries!r}: must be a whole number >= 0")
    out = Path(out_dir)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    records, todo = _known_cases(study, out, keep_timeseries)
    counts = {"done": 0, "failed": sum(r["status"] == "failed" for r in records.values()),
              "cached": sum(r["status"] == "cached" for r in records.values())}

    def finished(case: Case, result: dict[str, Any] | None, error: str) -> None:
        """Record a case that ended, with its results (written to its folder) or its error line."""
        if result is not None:
            _write_case(out / "cases" / case.case_id, result)
            records[case.case_id] = _record(case, "done", "", result["summary"])
        else:
            records[case.case_id] = _record(case, "failed", error, None)
        counts["done" if result is not None else "failed"] += 1
        if progress is not None:
            progress(counts["done"], counts["failed"], counts["cached"], len(study.cases), time.perf_counter() - t0)

    if progress is not None:
        progress(0, counts["failed"], counts["cached"], len(study.cases), 0.0)
    if todo and serial:
        _run_serially(todo, finished, keep_timeseries, task)
    elif todo:
        _run_on_dask(todo, finished, workers=workers, scheduler=scheduler, retries=retries,
                     keep_timeseries=keep_timeseries, task=task)
    report = _sweep_report(study, records, t0)
    write_json(out / "sweep.json", report)
    _write_results_table(out, study, report)
    return report


def _known_cases(study: Study, out: Path, keep_timeseries: bool = False
                 ) -> tuple[dict[str, dict[str, Any]], list[Case]]:
    """The records of the cases that need no run (their summary is in `out`: cached; the scenario refuses the
    case: failed), by case id, and the cases to run. With ``keep_timeseries`` a case cached without its time
    series is run again (before, a rerun with --keep-timeseries brought none)."""
    records: dict[str, dict[str, Any]] = {}
    todo = []
    for case in study.cases:
        folder = out / "cases" / case.case_id
        cached = _read_summary(folder / "summary.json")
        if cached is not None and keep_timeseries and not (folder / "timeseries.csv").exists():
            cached = None
        if cached is not None:
            records[case.case_id] = _record(case, "cached", "", cached)
        elif case.invalid:
            records[case.case_id] = _record(case, "failed", case.invalid, None)
        else:
            todo.append(case)
    return records, todo


def _write_case(folder: Path, result: Mapping[str, Any]) -> None:
    """A finished case's ``summary.json`` (last: it marks the case done), its task's files and, if kept,
    ``timeseries.csv``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in result.get("files", {}).items():
        (folder / name).write_text(text, encoding="utf-8")
    if "timeseries" in result:
        write_timeseries_csv(folder / "timeseries.csv", named_channels(result["timeseries"]),
                             every=result["sample_every"])
    write_json(folder / "summary.json", result["summary"])


def _run_serially(todo: list[Case], finished: Callable[[Case, dict[str, Any] | None, str], None],
                  keep_timeseries: bool, task: CaseTask = case_summary) -> None:
    """Run the cases one after the other in this process, each reported to `finished`."""
    for case in todo:
        try:
            finished(case, task(case, keep_timeseries), "")
        except Exception as err:  # noqa: BLE001 - a failed case is recorded, the study goes on
            finished(case, None, _error_line(err))


def _sweep_report(study: Study, records: Mapping[str, dict[str, Any]], t0: float) -> dict[str, Any]:
    """The content of ``sweep.json``: the study, the counts, the wall time since `t0` (``time.perf_counter``),
    the case records in the study's order, and the EN 50318:2002 shares where they apply."""
    report = {
        "sweep": str(study.source), "scenario": str(study.scenario), "description": study.description,
        "keys": list(study.keys), "n_cases": len(study.cases),
        "n_done": sum(r["status"] == "done" for r in records.values()),
        "n_failed": sum(r["status"] == "failed" for r in records.values()),
        "n_cached": sum(r["status"] == "cached" for r in records.values()),
        "wall_time_s": time.perf_counter() - t0,
        "cases": [records[c.case_id] for c in study.cases],
    }
    shares = en50318_shares(report)
    if shares is not None:
        report["en50318_2002_share_in_range"] = shares
    return report


def _run_on_dask(todo: list[Case], finished, *, workers: int | None, scheduler: str | None, retries: int,
                 keep_timeseries: bool, task: CaseTask = case_summary) -> None:
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    # a task whose worker dies is rescheduled; after ``retries`` deaths it fails with KilledWorker
    with dask.config.set({"distributed.scheduler.allowed-failures": retries}), contextlib.ExitStack() as stack:
        if scheduler:
            client = stack.enter_context(_connect(Client, scheduler))
        else:
            n = workers or os.cpu_count() or 1
            # ":0": the scheduler's web server on a free port. With None, distributed (2026.11) still serves
            # it on its default :8787 and warns "Port 8787 is already in use" when another cluster holds it
            with _interrupts_ignored():  # by the processes the cluster starts (see there)
                cluster = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                           dashboard_address=":0"))
            client = stack.enter_context(Client(cluster))
        futures = {client.submit(_attempt, task, case, keep_timeseries, key=f"catsim-case-{case.case_id}",
                                 retries=retries, pure=False): case for case in todo}
        for future in as_completed(futures):
            case = futures[future]
            try:
                result = future.result()
            except Exception as err:  # noqa: BLE001 - the case failed after its retries (or its worker died)
                finished(case, None, _error_line(err))
            else:
                if isinstance(result, CaseFailure):
                    finished(case, None, result.error)
                else:
                    finished(case, result, "")
            future.release()


@contextlib.contextmanager
def _interrupts_ignored() -> Iterator[None]:
    """SIGINT ignored while a LocalCluster starts its processes, which keep that disposition.

    A terminal's Ctrl-C goes to the whole process group: the nannies and workers then stopped on their own,
    each with its warnings or tracebacks, while the client closed the cluster anyway. Ignoring it there leaves
    the interrupt to the client alone ("catsim: interrupted"). Only the main thread may change a handler;
    elsewhere nothing changes."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


CONNECT_TIMEOUT_S = 45.0
"""How long ``--scheduler`` may take to answer (s): distributed's own 30 s timeout covers the connection, not the
handshake after it, which waits for ever on a port that accepts and never answers (an HTTP server, a
scheduler's dashboard)."""


def _connect(client_class: Any, scheduler: str) -> Any:
    """A ``client_class`` (dask's Client) on ``scheduler``, made in a thread so that a port that never answers
    is given up after :data:`CONNECT_TIMEOUT_S`; ValueError naming ``--scheduler`` for every way it fails."""
    import threading

    box: dict[str, Any] = {}

    def attempt() -> None:
        try:
            box["client"] = client_class(scheduler, timeout="30s")
        except BaseException as err:  # noqa: BLE001 - a port that is no dask scheduler fails in many ways
            box["error"] = err

    thread = threading.Thread(target=attempt, name="catsim-connect", daemon=True)
    thread.start()
    thread.join(CONNECT_TIMEOUT_S)
    hint = "give the address a scheduler prints, tcp://HOST:PORT (8786 by default, not its dashboard's 8787)"
    if thread.is_alive():
        raise ValueError(f"--scheduler {scheduler}: nothing answered as a dask scheduler within "
                         f"{CONNECT_TIMEOUT_S:g} s; {hint}")
    if "error" in box:
        err = box["error"]
        raise ValueError(f"--scheduler {scheduler}: no dask scheduler answers there ({type(err).__name__}: "
                         f"{' '.join(str(err).split())[:200]}); {hint}") from None
    return box["client"]


@dataclass(frozen=True)
class CaseFailure:
    """What a worker returns for a case its inputs or its physics refuse (a bad value, a dewirement, a line
    without equilibrium), instead of raising: dask would run it again ``retries`` times for the same answer and
    log each traceback. Retries stay for what may pass another time (a worker that died, an unexpected error)."""

    error: str


def _attempt(task: CaseTask, case: Case, keep_timeseries: bool) -> dict[str, Any] | CaseFailure:
    """``task(case, keep_timeseries)`` on a worker, a refused case as a :class:`CaseFailure`."""
    from catsim_core.solver.errors import REFUSALS

    try:
        return task(case, keep_timeseries)
    except REFUSALS as err:
        return CaseFailure(_error_line(err))


def _error_line(err: BaseException) -> str:
    """One line for a failed case: the message of a user error or a failed step, else the type and message."""
    from catsim_core.solver.errors import REFUSALS

    text = " ".join(str(err).split())
    return text if isinstance(err, REFUSALS) else f"{type(err).__name__}: {text}"


def _record(case: Case, status: str, error: str, summary: Mapping[str, Any] | None) -> dict[str, Any]:
    speed = None if summary is None else summary.get("inputs", {}).get("operation", {}).get("speed_km_h")
    return {"case_id": case.case_id, "values": case.values, "scenario": case.scenario, "status": status,
            "error": error, "speed_km_h": speed,
            "statistics": [] if summary is None else summary.get("statistics", []),
            "run": {} if summary is None else summary.get("run", {})}


def en50318_shares(report: Mapping[str, Any]) -> dict[str, Any] | None:
    """Share of the cases inside each EN 50318:2002 acceptance range, per evaluation speed (250, 300 km/h).

    Over the finished cases of the shipped EN 50318:2002 reconstruction at those speeds (the ranges apply to
    that case only); None where there is none. ``all`` is the share with every quantity in range.
    """
    from catsim_core.validation import EN50318_2002_RANGES

    out: dict[str, Any] = {}
    for speed, ranges in EN50318_2002_RANGES.items():
        recs = [r for r in report["cases"] if r["status"] in ("done", "cached") and r["statistics"]
                and r.get("speed_km_h") == speed and Path(r["scenario"]).name.startswith("en50318_2002")]
        if not recs:
            continue
        inside = {q: [lo <= statistic(r, q) <= hi for r in recs]
                  for q, (lo, hi) in ranges.items()}
        out[f"{speed:g} km/h"] = {"n_cases": len(recs), **{q: sum(v) / len(recs) for q, v in inside.items()},
                                  "all": sum(all(v[k] for v in inside.values()) for k in range(len(recs))) / len(recs)}
    return out or None


def _read_summary(path: Path) -> dict[str, Any] | None:
    """A finished case's summary, or None (missing, or cut short by a kill: not valid JSON)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "statistics" in data else None


def statistic(record: Mapping[str, Any], name: str, pantograph: int = 0) -> float:
    """Statistic ``name`` of a case record's pantograph as a float: NaN where missing, or written as JSON null
    (``summary.json`` writes NaN so, as ``catsim run`` does)."""
    stats = record.get("statistics") or []
    value = stats[pantograph].get(name) if len(stats) > pantograph else None
    return math.nan if value is None else float(value)


def result_rows(study: Study, report: Mapping[str, Any]) -> tuple[list[str], list[dict[str, Any]]]:
    """``results.csv``'s columns and rows: one row per case and pantograph (a failed case: one row, no figures)."""
    stat_keys: list[str] = []
    for rec in report["cases"]:
        for s in rec["statistics"]:
            stat_keys += [k for k in s if k != "pantograph" and k not in stat_keys]
    # where cases name scenarios of their own, which one each row ran (its file name; sweep.json has the path)
    several = len({rec["scenario"] for rec in report["cases"]}) > 1
    columns = ["case_id", "status", *(["scenario"] if several else []), *study.keys, "pantograph", *stat_keys,
               "error"]
    rows = []
    for rec in report["cases"]:
        values = {k: _cell(rec["values"].get(k, "")) for k in study.keys}
        if several:
            values = {"scenario": Path(rec["scenario"]).name, **values}
        for s in rec["statistics"] or [{}]:
            rows.append({"case_id": rec["case_id"], "status": rec["status"], **values,
                         "pantograph": s.get("pantograph", ""), **{k: s.get(k, "") for k in stat_keys},
                         "error": rec["error"]})
    return columns, rows


def _cell(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, list | dict) else value


def _write_results_table(out: Path, study: Study, report: Mapping[str, Any]) -> None:
    columns, rows = result_rows(study, report)
    tmp = out / f".results.csv.{uuid.uuid4().hex[:8]}.tmp"
    with tmp.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, out / "results.csv")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return
    table = pa.Table.from_pylist([{k: (None if v == "" else v) for k, v in r.items()} for r in rows])
    pq.write_table(table, out / "results.parquet")


def sensitivities(study: Study, report: Mapping[str, Any], quantities: Sequence[str]) -> dict[str, dict[str, float]]:
    """Spearman rank correlation of every sampled input with every quantity of the leading pantograph.

    Over the cases that are done or cached; a choice between lists is ranked by its order in the study file
    (the index of the chosen entry). NaN where an input or a quantity does not vary.
    """
    from scipy.stats import spearmanr

    recs = [r for r in report["cases"] if r["status"] in ("done", "cached") and r["statistics"]]
    out: dict[str, dict[str, float]] = {}
    for q in quantities:
        y = np.array([statistic(r, q) for r in recs])
        out[q] = {}
        for key in study.sampled_keys:
            raw = [r["values"][key] for r in recs]
            levels = sorted({json.dumps(v) for v in raw}) if raw and isinstance(raw[0], list) else None
            x = np.array([levels.index(json.dumps(v)) if levels else float(v) for v in raw], float)
            ok = np.isfinite(y)
            if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
                out[q][key] = math.nan
                continue
            out[q][key] = float(spearmanr(x[ok], y[ok]).statistic)
    return out
