"""Wear over traffic: ``catsim wear``, the contact wire worn by many passages, its section updated as it wears.

Every OCL on the track the pantographs run on wears: at an overlap the pantograph carries both contact wires,
and each is cut into the bins of its own mesh (its contact-wire elements, from node to node). A cycle runs one passage of every kind of train of the traffic mix (``[[wear.traffic]]``; without it, the
scenario's own train) on the wire as worn so far: the passages are the cases of a study
(:func:`catsim_core.study.run_study`, on dask or serially), each of which returns the volume it wore per bin
(:func:`catsim_core.wear.passage_wear_volume_m3`, from the contact force on that OCL). The wear per passage of the mix is the share-weighted sum;
it is taken as constant for the ``[wear] update_every_passages`` passages of the cycle, after which the worn
volume sets each bin's flat (:func:`catsim_core.wear.segment_depth_m`), the lines are built again with that
residual height (``[line.worn_wire]``, or ``[lines.worn_wire]`` of each: a lighter, thinner wire whose running
surface is higher) and the next cycle runs. A worn spot that changes the contact force so changes its own wear rate.

The limit (``[wear] limit_percent`` of the new wire's height) is looked for in the scenario's evaluation
window (``[output] statistics_start_m .. statistics_end_m``), which leaves out the run-in and run-out of the
passages. Within a cycle the volume grows linearly with the passages, so the passage at which a bin reaches
the limit is interpolated in the cycle; where no bin reaches it in the run, the passages to the limit are
extrapolated from the last cycle's wear rate, and ``wear.json`` says which. With several OCLs worn,
``wear.json``'s figures are those of the first to reach the limit (``first_limit_line``), and its ``lines``
give each OCL's own.

Every cycle's study is kept in ``DIR/cycles/<k>/`` (its cases' ``summary.json`` and ``passage_wear.csv``): a
run stopped part-way resumes from the cases already there, as a study does.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from catsim_core.params import ParameterError, to_dict, toml_value
from catsim_core.scenario import Scenario, load_scenario
from catsim_core.study import Case, Study, case_id, run_case, run_study
from catsim_core.wear import (
    DEFAULT_COEFFICIENTS,
    WearParams,
    passage_wear_volume_m3,
    segment_area_m2,
    segment_depth_m,
    wear_rate_m2,
)

__all__ = ["PASSAGE_WEAR_FILE", "WearGrid", "WearRun", "passage_wear_task", "run_wear", "wear_grid", "wear_grids",
           "wear_table"]

PASSAGE_WEAR_FILE = "passage_wear.csv"
"""What a cycle's case writes into its folder: the volume its passage wore per bin."""
NOT_WORN_FILE = "touched_not_worn.txt"
"""A case's OCLs (one name a line) its pantographs touched off the run's track, whose wear is not computed."""

#: ``progress(passages_done, passages)``, passages done counted in fractions while a cycle runs.
WearProgress = Callable[[float, int], None]


@dataclass(frozen=True)
class WearGrid:
    """The bins along one OCL's contact wire, and its new section.

    Attributes
    ----------
    edges_m : ndarray (n + 1,)
        Bin edges along the track (m): the contact wire's nodes.
    diameter_m, section_area_m2 : float
        The new wire's height (its catalogue diameter) and nominal section.
    tension_N : float
    line : int
        The OCL's index in the scenario (``Scenario.ocls``).
    name, key : str
        The OCL's name and its key in file and result names (``LineParams.key``).
    """

    edges_m: np.ndarray
    diameter_m: float
    section_area_m2: float
    tension_N: float
    line: int = 0
    name: str = ""
    key: str = "line"

    @property
    def x_m(self) -> np.ndarray:
        """Bin midpoints (m), (n,)."""
        return 0.5 * (self.edges_m[1:] + self.edges_m[:-1])

    @property
    def length_m(self) -> np.ndarray:
        """Bin lengths (m), (n,)."""
        return np.diff(self.edges_m)

    def depth_m(self, volume_m3: np.ndarray) -> np.ndarray:
        """Depth of the flat (m) of the volumes ``volume_m3`` worn off the bins (m^3), (n,)."""
        return segment_depth_m(volume_m3 / self.length_m, self.diameter_m)

    def volume_m3(self, depth_m: np.ndarray) -> np.ndarray:
        """Volume worn off the bins (m^3) by flats of the depths ``depth_m`` (m), (n,)."""
        return segment_area_m2(depth_m, self.diameter_m) * self.length_m


def wear_grid(scenario: Scenario, line: int, station_x_m: np.ndarray) -> WearGrid:
    """The bins of the contact wire of the scenario's OCL ``line``: the stations of its mesh as the built line
    has them (``station_x_m``, with a crossing clamp's extra station)."""
    params = scenario.ocls[line]
    cw = params.contact_wire.resolved()
    return WearGrid(np.asarray(station_x_m, float), cw.diameter_m, cw.nominal_area_m2, params.contact_wire.tension_N,
                    line, params.name, params.key)


def wear_grids(scenario: Scenario) -> list[WearGrid]:
    """The grids of the OCLs on the track the pantographs run on (``Scenario.run_track_lines``, in scenario
    order), on the stations of the built lines (a crossing clamp adds one). A wire the pantograph touches on
    another track (a crossing's) is not worn: its contact runs along that track, not the run's;
    :func:`passage_wear_task` says when a passage touched one."""
    from catsim_core.ocl.network import build_network

    network = build_network(scenario)
    return [wear_grid(scenario, k, network.lines[k].station_x_m) for k in scenario.run_track_lines]


# ------------------------------------------------------------------------------------------------ one passage
def passage_wear_task(case: Case, keep_timeseries: bool = False) -> dict[str, Any]:
    """A cycle's case (a :data:`catsim_core.study.CaseTask`): run the passage and return its summary and the
    volume it wore per bin of every worn contact wire (:func:`wear_grids`), as the file
    :data:`PASSAGE_WEAR_FILE` (columns ``line`` (the OCL's index), ``x_left_m``, ``x_right_m``, ``volume_m3``).

    Every pantograph wears each wire where the contact force of that OCL on it is positive, at the train speed
    and its traffic's current (``[wear] current_A``, which the cycle sets per kind of train). Where it touches
    two wires at once (an overlap) its current is shared between them in proportion to their contact forces
    ([U]: the share of a sliding contact's conductance; a wire alone takes all of it), so the electrical term
    is not counted twice.
    """
    from catsim_core.summary import run_summary

    scenario, result, shown = run_case(case)
    wear = scenario.wear or WearParams()
    history = result.history
    rows = []
    lines = list(scenario.run_track_lines)
    # the current shares over every wire that presses, worn or not (a crossing's wire takes its share too)
    pressing = np.maximum(history.line_contact_force_N, 0.0)  # (n_t, n_p, n_lines)
    total = pressing.sum(axis=2)
    share = np.where(total[:, :, None] > 0.0, pressing / np.where(total > 0.0, total, 1.0)[:, :, None], 0.0)
    touched = [scenario.ocls[k].name for k in range(pressing.shape[2])
               if k not in lines and (pressing[:, :, k] > 0.0).any()]
    for line in lines:
        edges = np.asarray(result.static_profile["lines"][line]["station_x_m"], dtype=float)
        volume = np.zeros(len(edges) - 1)
        for i in range(len(history.pantographs)):
            rate = wear_rate_m2(history.line_contact_force_N[:, i, line], scenario.operation.speed_m_s,
                                wear.current_A * share[:, i, line], wear)
            volume += passage_wear_volume_m3(edges, history.position_m[:, i], rate)
        rows.append(np.column_stack([np.full(len(volume), line), edges[:-1], edges[1:], volume]))
    text = io.StringIO()
    np.savetxt(text, np.concatenate(rows), fmt="%.17g", delimiter=",", header="line,x_left_m,x_right_m,volume_m3",
               comments="")
    files = {PASSAGE_WEAR_FILE: text.getvalue()}
    if touched:
        files[NOT_WORN_FILE] = "\n".join(touched) + "\n"
    out: dict[str, Any] = {"case_id": case.case_id,
                           "summary": run_summary(Path(case.scenario), list(case.overrides), scenario, result, shown),
                           "files": files}
    if keep_timeseries:
        out["timeseries"] = history
        out["sample_every"] = scenario.output.sample_every
    return out


def _read_passage_wear(path: Path, grids: list[WearGrid]) -> list[np.ndarray]:
    """The volumes (m^3) of a case's :data:`PASSAGE_WEAR_FILE` per grid, on bins that must be the grids'."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    out = []
    for grid in grids:
        rows = data[data[:, 0] == grid.line]
        if len(rows) != len(grid.x_m) or not np.allclose(rows[:, 1], grid.edges_m[:-1], atol=1e-9):
            raise ValueError(f"{path}: its bins of OCL {grid.name!r} are not those of the wire's mesh (a case of "
                             "another line?)")
        out.append(rows[:, 3])
    return out


# ------------------------------------------------------------------------------------------------ a cycle
def _traffic(scenario: Scenario, wear: WearParams) -> list[dict[str, Any]]:
    """The kinds of train: ``{"speed_km_h", "pantograph", "share", "current_A"}``; the scenario's own one
    when there is no ``[[wear.traffic]]``."""
    if not wear.traffic:
        return [{"speed_km_h": scenario.operation.speed_km_h, "pantograph": "", "share": 1.0,
                 "current_A": wear.current_A}]
    return [{"speed_km_h": t.speed_km_h, "pantograph": t.pantograph, "share": t.share,
             "current_A": wear.current_A if t.current_A is None else t.current_A} for t in wear.traffic]


def _worn_key(scenario: Scenario, line: int = 0) -> str:
    return "line.worn_wire" if scenario.line is not None else f"lines[{line}].worn_wire"


def _cycle_cases(scenario_file: Path, overrides: list[str], scenario: Scenario, grids: list[WearGrid],
                 depths_m: list[np.ndarray] | None) -> list[Case]:
    """One case per kind of train on the wires worn to ``depths_m`` (one per grid; None: the scenario's wires
    as they are)."""
    worn: list[str] = []
    for grid, depth_m in zip(grids, depths_m or []):
        key = _worn_key(scenario, grid.line)
        residual = [float(v) for v in 1e3 * (grid.diameter_m - depth_m)]
        worn += [f"{key}.x_m={toml_value([float(v) for v in grid.x_m])}",
                 f"{key}.residual_height_mm={toml_value(residual)}"]
    cases = []
    for k, kind in enumerate(_traffic(scenario, scenario.wear or WearParams())):
        own = [f"operation.speed_km_h={toml_value(kind['speed_km_h'])}", f"wear.current_A={toml_value(kind['current_A'])}"]
        if kind["pantograph"]:
            pan = next(p for p in scenario.pantographs if p.name == kind["pantograph"])
            own.append(f"pantographs={toml_value([to_dict(replace(pan, offset_m=0.0))])}")
        ovs = tuple(overrides + own + worn)
        try:
            load_scenario(scenario_file, overrides=ovs)
        except ParameterError as err:
            raise ParameterError(f"wear.traffic[{k}] ({kind['speed_km_h']:g} km/h): {err}", key=f"wear.traffic[{k}]") \
                from None
        values = {"traffic": k, "speed_km_h": kind["speed_km_h"], "traffic_pantograph": kind["pantograph"],
                  "share": kind["share"]}
        cases.append(Case(case_id(scenario_file, ovs), values, str(scenario_file), ovs))
    return cases


@dataclass(frozen=True)
class WearRun:
    """What ``catsim wear`` found: the grids, the worn volumes after the run and the figures of ``wear.json``.

    Attributes
    ----------
    grids : list of WearGrid
        One per worn OCL (:func:`wear_grids`), in scenario order.
    volumes_m3 : list of ndarray (n,)
        Volume worn off each bin after the run (including a scenario's worn wire at the start), per grid.
    rates_m3 : list of ndarray (n,)
        Volume worn per passage of the mix in the last cycle, per grid.
    report : dict
        The content of ``wear.json``.
    """

    grids: list[WearGrid]
    volumes_m3: list[np.ndarray]
    rates_m3: list[np.ndarray]
    report: dict[str, Any]


def _first_limit(need_m3: np.ndarray, rate_m3: np.ndarray, inside: np.ndarray) -> tuple[float, int]:
    """Passages until the first bin of ``inside`` wears the volumes ``need_m3`` more at ``rate_m3`` per
    passage, and that bin: ``(inf, -1)`` where none wears."""
    with np.errstate(divide="ignore", invalid="ignore"):
        passages = np.where(need_m3 <= 0.0, 0.0, np.where(rate_m3 > 0.0, need_m3 / rate_m3, np.inf))
    passages = np.where(inside, passages, np.inf)
    k = int(np.argmin(passages))
    return (float(passages[k]), k) if math.isfinite(passages[k]) else (math.inf, -1)


def run_wear(scenario_file: str | Path, passages: int, out_dir: str | Path, *, overrides: list[str] | None = None,
             workers: int | None = None, serial: bool = False, progress: WearProgress | None = None) -> WearRun:
    """Run ``passages`` passages of the scenario's traffic, updating the worn wires every
    ``[wear] update_every_passages`` (see module docstring); the cycles' studies go to ``out_dir/cycles``.

    Raises
    ------
    ParameterError
        A bad scenario, or a kind of train the scenario refuses (named by its ``wear.traffic`` index).
    ValueError
        A passage that failed (its error line), or a wire worn through.
    """
    from catsim_core.ocl.layout import wear_depth_m

    file, overrides = Path(scenario_file), list(overrides or [])
    scenario = load_scenario(file, overrides=overrides)
    wear, grids = scenario.wear or WearParams(), wear_grids(scenario)
    window = (scenario.output.statistics_start_m, scenario.output.statistics_end_m)
    inside = [(g.x_m >= window[0]) & (g.x_m <= window[1]) for g in grids]
    volume = [g.volume_m3(wear_depth_m(scenario.ocls[g.line], g.x_m)) for g in grids]
    worn_at_start = any(scenario.ocls[g.line].worn_wire is not None for g in grids)
    limit = [g.volume_m3(np.full(len(g.x_m), wear.limit_percent / 100.0 * g.diameter_m)) for g in grids]
    section = [g.section_area_m2 * g.length_m for g in grids]
    done, stopped = 0, None
    touched: set[str] = set()
    reached: list[tuple[int, int] | None] = [None] * len(grids)  # per grid: the passage and bin at the limit
    cycles: list[dict[str, Any]] = []
    rate = [np.zeros(len(g.x_m)) for g in grids]
    while done < passages:
        n = min(wear.update_every_passages, passages - done)
        depth = [g.depth_m(v) for g, v in zip(grids, volume)] if (done or worn_at_start) else None

        def in_cycle(fraction: float, start: int = done, n: int = n) -> None:
            if progress is not None:
                progress(start + fraction * n, passages)

        rate = _cycle_rate(file, overrides, scenario, grids, depth, Path(out_dir) / "cycles" / f"{len(cycles):03d}",
                           workers=workers, serial=serial, progress=in_cycle, touched_not_worn=touched)
        for g in range(len(grids)):
            if reached[g] is None:
                p, k = _first_limit(limit[g] - volume[g], rate[g], inside[g])
                reached[g] = (done + math.ceil(p), k) if p <= n else None
        volume = [v + n * r for v, r in zip(volume, rate)]
        # a flat that reaches the nominal section leaves the wire nothing to carry its tension (and the next
        # cycle's model no mass and no EA there): the run stops with the cycles it has, and says where and when
        for g, grid in enumerate(grids):
            through = np.flatnonzero(volume[g] >= section[g])
            if through.size and stopped is None:
                of = f" of OCL {grid.name!r}" if len(grids) > 1 else ""
                stopped = (f"the contact wire{of} is worn through its nominal section "
                           f"({1e6 * grid.section_area_m2:g} mm^2) at {grid.x_m[through[0]]:.2f} m within passages "
                           f"{done + 1} to {done + n}: the run stops after them (asked for {passages}); a shorter "
                           "wear.update_every_passages finds the passage more closely")
            volume[g] = np.minimum(volume[g], section[g])
        cycles.append({"first_passage": done + 1, "passages": n, "folder": f"cycles/{len(cycles):03d}",
                       "max_wear_mm": max(1e3 * float(grid.depth_m(v)[w].max(initial=0.0))
                                          for grid, v, w in zip(grids, volume, inside))})
        done += n
        if progress is not None:
            progress(done, passages)
        if stopped is not None:
            break
    lines = [_report(scenario, wear, grids[g], volume[g], rate[g], done, reached[g], inside[g], limit[g], window)
             for g in range(len(grids))]
    report = _overall(lines, wear, done, cycles, window, stopped, scenario)
    report["touched_not_worn"] = sorted(touched)
    return WearRun(grids, volume, rate, report)


def _overall(lines: list[dict[str, Any]], wear: WearParams, passages: int, cycles: list[dict[str, Any]],
             window: tuple[float, float], stopped: str | None, scenario: Scenario) -> dict[str, Any]:
    """The content of ``wear.json``: the figures of the line that reaches the limit first (else of the most
    worn; all of one line, so that its wear, height and stress go together), ``first_limit_line`` naming it,
    and every worn line's own in ``lines``."""
    reaching = [k for k, ln in enumerate(lines) if ln["passages_to_limit"] is not None]
    first = (min(reaching, key=lambda k: lines[k]["passages_to_limit"]) if reaching
             else max(range(len(lines)), key=lambda k: lines[k]["max_wear_mm"]))
    head = lines[first]
    return {
        "passages": passages,
        "law": wear.law,
        "limit_percent": wear.limit_percent,
        "max_wear_mm": head["max_wear_mm"],
        "first_limit_x_m": head["first_limit_x_m"],
        "first_limit_line": head["line"] if reaching else None,
        "passages_to_limit": head["passages_to_limit"],
        "passages_to_limit_basis": head["passages_to_limit_basis"],
        "evaluation_window_m": list(window),
        "update_every_passages": wear.update_every_passages,
        "traffic": _traffic(scenario, wear),
        "new_wire": head["new_wire"],
        "max_stress_at_tension_MPa": head["max_stress_at_tension_MPa"],
        "lines": lines,
        "coefficient_provenance": DEFAULT_COEFFICIENTS,
        "cycles": cycles,
        "stopped": stopped,
    }


def remove_stale_cycles(out_dir: str | Path, n_cycles: int) -> int:
    """Remove ``out_dir/cycles/<k>`` for ``k >= n_cycles``: an earlier run into the folder with more update
    cycles left them, and beside this run's ``wear.json`` they would read as its own. Called once this run's
    results are written, so a failed run leaves the earlier one whole. Returns how many were removed."""
    import shutil

    folder = Path(out_dir) / "cycles"
    stale = [p for p in folder.iterdir() if p.is_dir() and re.fullmatch(r"\d{3,}", p.name)
             and int(p.name) >= n_cycles] if folder.is_dir() else []
    for p in stale:
        shutil.rmtree(p)
    return len(stale)


def _cycle_rate(file: Path, overrides: list[str], scenario: Scenario, grids: list[WearGrid],
                depths_m: list[np.ndarray] | None, folder: Path, *, workers: int | None, serial: bool,
                progress: Callable[[float], None] | None, touched_not_worn: set[str]) -> list[np.ndarray]:
    """The volume per passage of the traffic mix (m^3 per bin) of every grid, from one cycle's study in
    ``folder``; the OCLs a passage touched off the run's track are added to ``touched_not_worn``."""
    cases = _cycle_cases(file, overrides, scenario, grids, depths_m)
    # results.csv has a pantograph column of its own: the traffic's is traffic_pantograph
    study = Study(file, file, f"wear cycle of {file.name}", ("traffic", "speed_km_h", "traffic_pantograph", "share"),
                  (), (), tuple(cases))

    def on_case(done: int, failed: int, cached: int, total: int, elapsed_s: float) -> None:
        if progress is not None:
            progress((done + failed + cached) / max(total, 1))

    report = run_study(study, folder, workers=workers, serial=serial, progress=on_case, task=passage_wear_task)
    failed = [r for r in report["cases"] if r["status"] == "failed"]
    if failed:
        raise ValueError(f"a passage of {failed[0]['values']} failed: {failed[0]['error']} (see {folder})")
    rate = [np.zeros(len(g.x_m)) for g in grids]
    for c in cases:
        for g, v in enumerate(_read_passage_wear(folder / "cases" / c.case_id / PASSAGE_WEAR_FILE, grids)):
            rate[g] += c.values["share"] * v
        other = folder / "cases" / c.case_id / NOT_WORN_FILE
        if other.is_file():
            touched_not_worn.update(other.read_text().split("\n")[:-1])
    return rate


def _report(scenario: Scenario, wear: WearParams, grid: WearGrid, volume: np.ndarray, rate: np.ndarray, passages: int,
            reached: tuple[int, int] | None, inside: np.ndarray, limit: np.ndarray,
            window: tuple[float, float]) -> dict[str, Any]:
    """One worn OCL's figures in ``wear.json`` (its ``lines`` entry)."""
    depth = grid.depth_m(volume)
    to_limit: int | None
    basis: str | None
    if reached is not None:
        to_limit, k, basis = reached[0], reached[1], "reached in the run (interpolated within its update cycle)"
    else:
        p, k = _first_limit(limit - volume, rate, inside)
        to_limit = passages + math.ceil(p) if k >= 0 else None
        basis = "extrapolated from the last update cycle's wear rate" if k >= 0 else None
    area_left = grid.section_area_m2 - volume / grid.length_m
    return {
        "line": grid.name,
        "key": grid.key,
        "max_wear_mm": 1e3 * float(depth[inside].max(initial=0.0)),
        "first_limit_x_m": float(grid.x_m[k]) if k >= 0 else None,
        "passages_to_limit": to_limit,
        "passages_to_limit_basis": basis,
        "new_wire": {"type": scenario.ocls[grid.line].contact_wire.type, "height_mm": 1e3 * grid.diameter_m,
                     "section_mm2": 1e6 * grid.section_area_m2,
                     "stress_at_tension_MPa": 1e-6 * grid.tension_N / grid.section_area_m2},
        # None where the wire is worn through (no section left to carry the tension)
        "max_stress_at_tension_MPa": (1e-6 * grid.tension_N / smallest
                                      if (smallest := float(area_left[inside].min(initial=grid.section_area_m2))) > 0.0
                                      else None),
    }


def wear_table(run: WearRun, line: int = 0) -> dict[str, np.ndarray]:
    """The columns of ``wear.csv`` (of the main OCL; ``line``: of ``run.grids[line]``): ``x_m``,
    ``wear_per_passage_mm`` (the height the last passage wore), ``wear_mm``, ``residual_height_mm``,
    ``residual_percent``."""
    g, volume, rate = run.grids[line], run.volumes_m3[line], run.rates_m3[line]
    depth = g.depth_m(volume)
    before = g.depth_m(np.maximum(volume - rate, 0.0))
    return {"x_m": g.x_m, "wear_per_passage_mm": 1e3 * (depth - before), "wear_mm": 1e3 * depth,
            "residual_height_mm": 1e3 * (g.diameter_m - depth),
            "residual_percent": 100.0 * (g.diameter_m - depth) / g.diameter_m}
