"""The ``catsim`` command: run a scenario, validate against EN 50318, benchmark.

Usage::

    catsim run SCENARIO.toml --out DIR [--set dotted.key=value ...] [--no-plots]
    catsim wear SCENARIO.toml --passages N --out DIR [--set ...] [--workers N | --serial] [--no-plots]
    catsim validate en50318|measured [--reference FILE.toml] [--json FILE] [--mode linearized|nonlinear]
    catsim sweep SWEEP.toml --out DIR [--workers N] [--scheduler ADDRESS] [--serial] [--no-plots]
    catsim bench [--json FILE] [--mode linearized|nonlinear] [--scenario FILE] [--repeat N] [--threads N]
    catsim --version

This is the only module that talks to a terminal. User errors (a bad scenario or ``--set``, a missing
file, an unwritable folder, a pantograph leaving the wire) are reported as one line
``catsim: error: <message>`` on stderr with exit code 2, never as a traceback; a
:class:`~catsim_core.params.InputWarning` (a speed near the wave speed, a coarse mesh, a wire outside the
working width) is printed as ``catsim: warning: <message>``, and ``catsim run`` lists every warning of the
run in ``summary.json``.

``catsim run`` writes its result files only once the passage has been simulated, so a run that fails
(bad input, Ctrl-C) leaves an existing output folder as it was; files in the folder that a run does not
write are never touched. The progress bar is drawn on stderr when it is a terminal; set
``CATSIM_PROGRESS=1`` to force it (logs, CI) or ``CATSIM_PROGRESS=0`` to suppress it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import time
import uuid
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Self, TextIO

import numpy as np

from catsim_core import __version__, plotting
from catsim_core.history import named_channels
from catsim_core.params import InputWarning
from catsim_core.results import ensure_output_dir, write_json, write_timeseries_csv
from catsim_core.scenario import load_scenario
from catsim_core.solver.errors import REFUSALS
from catsim_core.solver.kernel_cache import use_user_cache

if TYPE_CHECKING:
    from catsim_core.scenario import Scenario
    from catsim_core.simulation import SimulationResult

# The solver, the statistics (scipy.signal) and the model (scipy.sparse) are imported by the commands that
# use them: the loader's verdict on a bad scenario, and --help, come first, in well under a second.

__all__ = ["main"]

_PROG = "catsim"
_MODES = ("linearized", "nonlinear")

#: Label and unit of each statistic, in the order of the EN 50318 tables.
_QUANTITIES: Mapping[str, tuple[str, str]] = {
    "mean_N": ("mean contact force F_m", "N"),
    "std_N": ("standard deviation sigma", "N"),
    "stat_max_N": ("statistical maximum F_m + 3 sigma", "N"),
    "stat_min_N": ("statistical minimum F_m - 3 sigma", "N"),
    "max_N": ("actual maximum", "N"),
    "min_N": ("actual minimum", "N"),
    "max_uplift_at_support_mm": ("maximum uplift at a support", "mm"),
    "contact_loss_percent": ("contact loss", "%"),
}


# -- terminal output --------------------------------------------------------------------------------------


def _error(message: str) -> None:
    print(f"{_PROG}: error: {_one_line(message)}", file=sys.stderr)


def _warn(message: str) -> None:
    print(f"{_PROG}: warning: {_one_line(message)}", file=sys.stderr)


def _one_line(message: str) -> str:
    return " ".join(message.split())


def _progress_wanted(stream: IO[str]) -> bool:
    setting = os.environ.get("CATSIM_PROGRESS", "")
    if setting in ("0", "1"):
        return setting == "1"
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class _ProgressBar:
    """A one-line text bar on stderr, redrawn in place with a carriage return.

    Call it as ``bar(step, n_steps)`` (a :data:`catsim_core.simulation.ProgressCallback`) or through
    :meth:`update` with a label per phase; a new label starts a new line.
    """

    _WIDTH = 30

    def __init__(self, label: str) -> None:
        self.stream = sys.stderr
        self.enabled = _progress_wanted(self.stream)
        self.label = label
        self.drawn = False
        self.t0 = time.perf_counter()

    def __call__(self, step: int, n_steps: int) -> None:
        self.update(self.label, step, n_steps)

    def update(self, label: str, step: int, n_steps: int) -> None:
        if not self.enabled:
            return
        if label != self.label:
            self.close()
            self.label, self.t0 = label, time.perf_counter()
        fraction = min(step / max(n_steps, 1), 1.0)
        filled = round(self._WIDTH * fraction)
        elapsed = time.perf_counter() - self.t0
        left = f", {elapsed * (1.0 - fraction) / fraction:.0f} s left" if 0.0 < fraction < 1.0 else ""
        bar = "#" * filled + "." * (self._WIDTH - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:3.0f} %  {elapsed:.0f} s{left}   ")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _format_value(value: Any, unit: str = "") -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.2f}" if unit == "%" else f"{value:.1f}" if unit in ("N", "mm") else f"{value:.4g}"
    if isinstance(value, list):
        return " ".join(_format_value(v, unit) for v in value)
    return str(value)


def _table(rows: Sequence[Sequence[str]], right: Sequence[bool]) -> str:
    """Rows of cells as aligned columns; ``right[j]`` right-aligns column j."""
    widths = [max(len(row[j]) for row in rows) for j in range(len(rows[0]))]
    lines = []
    for row in rows:
        cells = [c.rjust(w) if r else c.ljust(w) for c, w, r in zip(row, widths, right)]
        lines.append("  " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def _check_json_target(path: str | None) -> None:
    """Fail before a long run, not after it, when the ``--json`` file cannot be written: a folder that does not
    exist, a target that is a folder, or a folder that takes no new file (tried with an empty one)."""
    if path is None:
        return
    target = Path(path)
    if not target.resolve().parent.is_dir():
        raise ValueError(f"folder of the --json file does not exist: {target.parent}")
    if target.is_dir():
        raise ValueError(f"--json {path} is a folder: give a file name, e.g. {target / 'report.json'}")
    try:
        if target.exists():  # an existing file: opened to append, which changes nothing
            with open(target, "a"):
                pass
        else:  # a new file: its folder must take one
            probe = target.with_name(f".{target.name}.{os.getpid()}.probe")
            probe.touch()
            probe.unlink()
    except OSError as err:
        raise ValueError(f"--json {path} cannot be written: {err.strerror or err}") from None


# -- catsim run -------------------------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    overrides = list(args.set or [])
    with _recorded_warnings() as caught:
        scenario = load_scenario(args.scenario, overrides=overrides)
        out = ensure_output_dir(args.out)
        from catsim_core import simulation  # after the loader's verdict: it brings scipy and the model

        use_user_cache()
        with _ProgressBar("simulating") as bar:
            result = simulation.simulate(scenario, progress=bar)
    written = _write_run(out, Path(args.scenario), overrides, scenario, result, plots=not args.no_plots,
                         warnings_shown=caught)
    _print_run(scenario, result)
    print(f"wrote {', '.join(p.name for p in written)} to {out}")
    return 0


def _write_columns_csv(path: Path, columns: Mapping[str, np.ndarray]) -> Path:
    """A plain CSV of equal-length columns (header row of names), replacing ``path`` atomically."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        np.savetxt(tmp, np.column_stack(list(columns.values())), fmt="%.9g", delimiter=",",
                   header=",".join(columns), comments="")
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return path


def _write_run(out: Path, scenario_file: Path, overrides: list[str], scenario: Scenario,
               result: SimulationResult, *, plots: bool,
               warnings_shown: Sequence[Mapping[str, str]] = ()) -> list[Path]:
    """Write the result files; summary.json comes after the data it describes."""
    written = list(write_timeseries_csv(out / "timeseries.csv", named_channels(result.history),
                                        every=scenario.output.sample_every))
    written += _write_profiles(out, scenario, result)
    from catsim_core.summary import run_summary

    written.append(write_json(out / "summary.json", run_summary(scenario_file, overrides, scenario, result,
                                                                 warnings_shown)))
    try:
        if plots and plotting.plots_available():
            written += _write_plots(out, scenario, result)
    finally:
        # an earlier run's plots would sit beside this run's data as if they showed it, also when drawing failed
        trailing = [p for p in out.glob("contact_force_pan*.png") if re.fullmatch(r"contact_force_pan\d+\.png", p.name)]
        for path in [out / name for name in PLOT_FILES] + sorted(trailing):
            if path not in written:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
    return written


PLOT_FILES = ("contact_force.png", "heights.png", "static_profile.png", "elasticity.png", "wire_histories.png",
              "geometry.png", "measured_fit.png")
"""Every plot ``catsim run`` may write, with ``contact_force_pan<k>.png`` of each trailing pantograph (the ones a
run does not write are removed from its folder)."""


def _write_profiles(out: Path, scenario: Scenario, result: SimulationResult) -> list[Path]:
    """static_profile.csv and elasticity.csv: the rows of every OCL, the main one first; the last column,
    ``line_index``, is the OCL's index in the scenario (``summary.json`` ``static.lines`` names them)."""
    lines = result.static_profile["lines"]
    lateral = {}
    if result.static_state is not None:  # each line's contact wire, on its stations
        lateral = {w.line: w.lateral_displacement_m for w in result.static_state.wires if w.wire == "contact_wire"}
    keys = [ln.key for ln in scenario.ocls]
    rows: dict[str, list[np.ndarray]] = {}
    for k, ln in enumerate(lines):
        n = len(ln["station_x_m"])
        part = {name: np.asarray(ln[name]) for name in
                ("station_x_m", "contact_wire_height_m", "design_contact_wire_height_m")}
        if lateral:
            part["contact_wire_lateral_displacement_m"] = np.asarray(lateral.get(keys[k], np.full(n, np.nan)))
        if len(lines) > 1:
            part["line_index"] = np.full(n, float(k))
        for name, column in part.items():
            rows.setdefault(name, []).append(column)
    written = [_write_columns_csv(out / "static_profile.csv", {k: np.concatenate(v) for k, v in rows.items()})]
    elasticity = {"x_m": np.concatenate([ln["elasticity_x_m"] for ln in lines]),
                  "elasticity_mm_N": np.concatenate([ln["elasticity_mm_N"] for ln in lines])}
    if len(lines) > 1:
        elasticity["line_index"] = np.concatenate([np.full(len(ln["elasticity_x_m"]), float(k))
                                                   for k, ln in enumerate(lines)])
    written.append(_write_columns_csv(out / "elasticity.csv", elasticity))
    return written


def _write_plots(out: Path, scenario: Scenario, result: SimulationResult) -> list[Path]:
    from catsim_core.statistics import lowpass_zero_phase
    from catsim_core.summary import design_deviation_m

    history = result.history
    profile = result.static_profile
    window = scenario.output
    x = history.position_m[:, 0]
    name = scenario.pantographs[0].name
    n_pan = len(scenario.pantographs)
    # the figures but the contact force are the leading pantograph's; each trailing one has a force plot of its own
    of = f" (pantograph 1 of {n_pan})" if n_pan > 1 else ""
    title = f"{scenario.main_line.name}: {name}{of}, {scenario.operation.speed_km_h:g} km/h"
    force = history.contact_force_N[:, 0]
    filtered = lowpass_zero_phase(force, scenario.solver.time_step_s, window.filter_cutoff_Hz)
    mask = (x >= window.statistics_start_m) & (x <= window.statistics_end_m)
    ocls = profile["lines"]
    deviation = max(design_deviation_m(ln) for ln in ocls)
    curves, x_by = {}, {}
    for ln in ocls:
        prefix = f"{ln['name']}: " if len(ocls) > 1 else ""
        curves[prefix + "static (gravity, tensions, temperature, wind)"] = ln["contact_wire_height_m"]
        x_by[prefix + "static (gravity, tensions, temperature, wind)"] = ln["station_x_m"]
        if design_deviation_m(ln) > 1e-3:
            curves[prefix + "design"] = ln["design_contact_wire_height_m"]
            x_by[prefix + "design"] = ln["station_x_m"]
    extra = []
    if history.parts_resolved(0):
        line_force = history.line_contact_force_N[:, 0]
        extra.append(plotting.plot_wire_histories(
            out / "wire_histories.png", history.t_s, history.lines,
            contact_height_m=history.line_contact_height_m[:, 0], gap_m=history.line_gap_m[:, 0],
            contact_force_N=line_force, horn_force_N=history.part_force_N[:, 0, :, 1], title=title))
        geo = result.geometry
        points = []
        for li, line in enumerate(history.lines):
            # the contact point's x and y belong to the pair with the largest force: use them where this
            # wire has it
            f_line = line_force[:, li]
            on = (f_line > 0.0) & (f_line >= force - f_line)
            pts = np.stack([history.contact_point_m[:, 0, 0], history.contact_point_m[:, 0, 1],
                            history.line_contact_height_m[:, 0, li]], axis=1)[on]
            points.append((f"contact points on {line}", pts[::20]))
        extra.append(plotting.plot_geometry(out / "geometry.png", geo["wires"], droppers=geo["droppers"],
                                            contact_points=points, title=title))
    if result.static_state is not None and result.static_state.measured:
        fit = result.static_state.measured[0]
        extra.append(plotting.plot_measured_fit(
            out / "measured_fit.png", fit.x_m, fit.measured_height_m, fit.static_height_m, support_x_m=fit.support_x_m,
            title=f"line {fit.line!r}: measured contact wire ({Path(fit.file).name}) and the static wire form-found "
                  f"to it (rms {1e3 * np.sqrt(np.mean((fit.static_height_m - fit.measured_height_m) ** 2)):.1f} mm)"))
    for k in range(1, n_pan):
        x_k, force_k = history.position_m[:, k], history.contact_force_N[:, k]
        extra.append(plotting.plot_contact_force(
            out / f"contact_force_pan{k + 1}.png", history.t_s, force_k,
            lowpass_zero_phase(force_k, scenario.solver.time_step_s, window.filter_cutoff_Hz),
            stats=result.statistics[k].contact_force,
            window_mask=(x_k >= window.statistics_start_m) & (x_k <= window.statistics_end_m),
            title=f"{scenario.main_line.name}: {scenario.pantographs[k].name} (pantograph {k + 1} of {n_pan}, "
                  f"{scenario.pantographs[k].offset_m:g} m behind), {scenario.operation.speed_km_h:g} km/h"))
    return extra + [
        plotting.plot_contact_force(out / "contact_force.png", history.t_s, force, filtered,
                                    stats=result.statistics[0].contact_force, window_mask=mask, title=title),
        plotting.plot_heights(out / "heights.png", x, {
            "contact point": history.contact_point_m[:, 0, 2],
            "collector strip": history.panhead_height_m[:, 0],
        }, title=title),
        # Form-finding puts the static wire on its design heights (a straight contact wire within 0.3 mm), so
        # the design is drawn only when a temperature change or wind moves the wire off them; the title gives
        # their largest difference.
        plotting.plot_profile(out / "static_profile.png", profile["station_x_m"], curves, ylabel="contact wire "
                              "height, global Z (m)", title=f"{scenario.main_line.name}: static contact wire "
                              f"(largest deviation from the design height {1e3 * deviation:.1f} mm)"
                              if len(ocls) == 1 else f"static contact wires of {len(ocls)} OCLs (largest "
                              f"deviation from the design heights {1e3 * deviation:.1f} mm)", x_by_curve=x_by),
        plotting.plot_profile(out / "elasticity.png", ocls[0]["elasticity_x_m"], {
            (f"{ln['name']}: " if len(ocls) > 1 else "") + "static uplift per unit force": ln["elasticity_mm_N"]
            for ln in ocls}, ylabel="elasticity (mm/N)", x_by_curve={
            (f"{ln['name']}: " if len(ocls) > 1 else "") + "static uplift per unit force": ln["elasticity_x_m"]
            for ln in ocls}, title=f"{scenario.main_line.name}: elasticity along the central span"
            if len(ocls) == 1 else "elasticity along each OCL's central span"),
    ]


def _print_run(scenario: Scenario, result: SimulationResult) -> None:
    op = scenario.operation
    dt_s = scenario.solver.time_step_s
    print(f"{op.speed_km_h:g} km/h ({100 * scenario.speed_ratio:.0f} % of the contact wire wave speed "
          f"{scenario.wave_speed_m_s * 3.6:.0f} km/h), {scenario.solver.mode}, {result.n_dof} DOF, "
          f"{result.steps} steps of {dt_s * 1e3:g} ms: {result.wall_time_s:.1f} s "
          f"(+ {result.setup_time_s:.1f} s set-up)")
    for i, stats in enumerate(result.statistics):
        values = stats.as_dict()
        print(f"\npan{i + 1} ({stats.pantograph}), window {stats.window_start_m:g} to {stats.window_end_m:g} m:")
        rows = [("quantity", "value", "unit")]
        rows += [(label, _format_value(values[key], unit), unit) for key, (label, unit) in _QUANTITIES.items()]
        print(_table(rows, right=(False, True, False)))
        if math.isnan(stats.max_uplift_at_support_mm):
            print("  no support (steady arm) lies in the window, so there is no uplift at a support")
        zones = stats.support_zones
        if zones is not None:
            print(f"  raw force in the {zones.before_m:g} m before the supports: std {zones.raw_std_N:.1f} N (inside "
                  f"the spans {zones.inside_raw_std_N:.1f} N), max {zones.raw_max_N:.1f} N, contact loss "
                  f"{zones.contact_loss_percent:.2f} %")


# -- catsim wear -----------------------------------------------------------------------------------------


def _cmd_wear(args: argparse.Namespace) -> int:
    from catsim_core import wear_traffic

    overrides = list(args.set or [])
    if args.serial and args.workers is not None:
        raise ValueError("--serial runs the passages in this process; --workers would start local workers: give one")
    if not args.serial:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ValueError("catsim wear runs its passages on dask.distributed: pip install 'catsim[sweep]' (or "
                             "use --serial)") from None
    load_scenario(args.scenario, overrides=overrides)  # the loader's verdict before the output folder
    out = ensure_output_dir(args.out)
    use_user_cache()
    with _ProgressBar("passages") as bar:
        run = wear_traffic.run_wear(args.scenario, args.passages, out, overrides=overrides, workers=args.workers,
                                    serial=args.serial, progress=lambda done, n: bar(round(done), n))
    earlier = _earlier_wear_files(out)
    written: list[Path] = []
    plots = not args.no_plots and plotting.plots_available()
    for k, g in enumerate(run.grids):
        # the first worn OCL's wear.csv and wear.png; every further worn OCL's wear_<key>.csv and wear_<key>.png
        stem = "wear" if k == 0 else f"wear_{g.key}"
        table = wear_traffic.wear_table(run, k)
        written.append(_write_columns_csv(out / f"{stem}.csv", table))
        if plots:
            r = run.report
            of = f" of OCL {g.name!r}" if len(run.grids) > 1 or g.line > 0 else ""
            written.append(plotting.plot_wear(
                out / f"{stem}.png", table["x_m"], table["residual_height_mm"], 1e3 * g.diameter_m,
                1e3 * g.diameter_m * (1 - r["limit_percent"] / 100), title=f"{Path(args.scenario).name}: contact "
                f"wire{of} after {r['passages']} passages", window_m=tuple(r["evaluation_window_m"])))
    run.report["files"] = [p.name for p in written]  # what a later run into this folder may replace
    written.insert(0, write_json(out / "wear.json", run.report))
    stale = wear_traffic.remove_stale_cycles(out, len(run.report["cycles"]))
    _remove_stale_wear_files(out, earlier, written)
    for name in run.report["touched_not_worn"]:
        _warn(f"the pantographs touched OCL {name!r}, which is not on their track (a crossing's wire): its wear is "
              "not computed, and its contact took its share of the current")
    _print_wear(run.report)
    print(f"wrote {', '.join(p.name for p in written)} and cycles/ to {out}"
          + (f" (removed {stale} cycle folder(s) of an earlier run beyond this run's)" if stale else ""))
    if run.report["stopped"]:  # the report of the passages run is written; the run did not do what was asked
        _error(run.report["stopped"])
        return 2
    return 0


def _earlier_wear_files(out: Path) -> list[str]:
    """The files an earlier ``catsim wear`` into ``out`` wrote, by its wear.json's ``files`` (none if it has no
    such list, or there is none)."""
    try:
        files = json.loads((out / "wear.json").read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [f for f in files if isinstance(f, str) and "/" not in f and f.startswith("wear")]


def _remove_stale_wear_files(out: Path, earlier: list[str], written: list[Path]) -> None:
    """An earlier run's wear_<key>.csv and .png of lines this run has not (or its plots, where this run draws
    none) would read as this run's beside its wear.json: those its wear.json listed go (no other file)."""
    for name in set(earlier) - {p.name for p in written}:
        (out / name).unlink(missing_ok=True)


def _print_wear(report: Mapping[str, Any]) -> None:
    window = report["evaluation_window_m"]
    n, cycles = report["passages"], len(report["cycles"])
    print(f"{n} passage{'s' if n != 1 else ''} in {cycles} update cycle{'s' if cycles != 1 else ''}; in {window[0]:g} .. "
          f"{window[1]:g} m: largest wear {report['max_wear_mm']:.3f} mm "
          f"({100 * report['max_wear_mm'] / report['new_wire']['height_mm']:.2f} % of "
          f"{report['new_wire']['height_mm']:g} mm), stress at the tension up to "
          + ("no section left (worn through)" if report["max_stress_at_tension_MPa"] is None
             else f"{report['max_stress_at_tension_MPa']:.1f} MPa")
          + f" (new {report['new_wire']['stress_at_tension_MPa']:.1f} MPa)")
    if report["passages_to_limit"] is None:
        print(f"wear limit {report['limit_percent']:g} %: not reached, and no wear to extrapolate")
    else:
        of = f" of OCL {report['first_limit_line']!r}" if len(report["lines"]) > 1 else ""
        print(f"wear limit {report['limit_percent']:g} % first at {report['first_limit_x_m']:.2f} m{of} after "
              f"{report['passages_to_limit']} passages ({report['passages_to_limit_basis']})")
    if len(report["lines"]) > 1:
        for ln in report["lines"]:
            limit = ("no wear to extrapolate" if ln["passages_to_limit"] is None else
                     f"limit at {ln['first_limit_x_m']:.2f} m after {ln['passages_to_limit']} passages")
            print(f"  OCL {ln['line']!r}: largest wear {ln['max_wear_mm']:.3f} mm, {limit}")


# -- catsim validate --------------------------------------------------------------------------------------


def _cmd_validate(args: argparse.Namespace) -> int:
    from catsim_core import validation

    use_user_cache()
    _check_json_target(args.json)
    if args.json is not None and args.reference is not None and Path(args.json).resolve() == Path(args.reference).resolve():
        raise ValueError(f"--json {args.json} is the reference file {args.reference}: the report would replace it; "
                         "give another file")
    if args.standard == "measured" and args.reference is None:
        raise ValueError("catsim validate measured needs --reference FILE.toml (the measured statistics per section)")
    with _ProgressBar("") as bar:
        if args.standard == "measured":
            report = validation.validate_measured(args.reference, mode=args.mode, progress=bar.update)
        else:
            report = validation.validate_en50318(mode=args.mode, progress=bar.update, reference=args.reference)
    _print_validation(report, validation.SHIPPED_REFERENCE)
    if args.json is not None:  # after the report: a file that cannot be written after all loses nothing shown
        write_json(args.json, report)
        print(f"wrote {args.json}")
    return 0 if report["pass"] else 1


def _print_validation(report: Mapping[str, Any], shipped: str) -> None:
    """The validation report as the command prints it: the reference, every case's table, the verdict."""
    if report["reference"] == shipped:
        counts = report["cases"][0]["inputs_provenance"] if report["cases"] else {}
        print(f"reference: the shipped reconstruction of the EN 50318:2002 case and its acceptance ranges "
              f"(inputs by provenance: {', '.join(f'{n} [{k}]' for k, n in counts.items() if k != 'untagged')}, "
              f"{counts.get('untagged', 0)} untagged; not the standard's tables, which are not public here)")
    else:
        print(f"reference: {report['reference']}")
    n_failed = n_total = 0
    for case in report["cases"]:
        section = f" {case['section']} ({case['window_m'][0]:g} .. {case['window_m'][1]:g} m)," if "section" in case \
            else ""
        print(f"{report['standard']},{section} {case['speed_km_h']:g} km/h ({case['mode']}, {case['n_dof']} DOF, "
              f"elements {case['element_length_m']:g} m, dt {case['dt_s']:g} s, "
              f"static uplift {case['static_uplift_N']:g} N):")
        rows = [("quantity", "value", "range", "unit", "result")]
        for key, q in case["quantities"].items():
            label, unit = _QUANTITIES.get(key, (key, ""))
            if q["pass"]:
                rows.append((label, _format_value(q["value"], unit), f"{q['min']:g} .. {q['max']:g}", unit, "pass"))
            else:  # digits enough to show where it falls outside (38.3 against 38.3021 .. 38.3021 would not)
                rows.append((label, f"{q['value']:.10g}", f"{q['min']:.10g} .. {q['max']:.10g}", unit, "FAIL"))
            n_total += 1
            n_failed += not q["pass"]
        print(_table(rows, right=(False, True, True, False, False)))
        print()
    if report["pass"]:
        print(f"{report['standard']}: PASS ({len(report['cases'])} cases, all {n_total} quantities in range)")
    else:
        print(f"{report['standard']}: FAIL ({n_failed} of {n_total} quantities out of range)")


# -- catsim bench -----------------------------------------------------------------------------------------


def _cmd_bench(args: argparse.Namespace) -> int:
    from catsim_core import bench

    use_user_cache()
    _check_json_target(args.json)
    given = [name for name, v in (("--set", args.set), ("--scenario", args.scenario), ("--threads", args.threads),
                                  ("--mode", args.mode != "linearized"), ("--repeat", args.repeat != 1)) if v]
    if args.sweep_cases and given:
        raise ValueError(f"--sweep-cases times the shipped study of EN 50318 passages and takes --workers only, not "
                         f"{', '.join(given)}")
    if not args.sweep_cases and args.workers is not None:
        raise ValueError("--workers goes with --sweep-cases (the Dask workers of the study it times)")
    if args.sweep_cases:
        result = bench.sweep_speedup(workers=args.workers or 2, n_cases=args.sweep_cases)
        print(_table([(key, _format_value(value)) for key, value in result.items()], right=(False, True)))
        if args.json is not None:
            write_json(args.json, result)
            print(f"wrote {args.json}")
        return 0
    overrides = list(args.set or []) + ([f"solver.threads={args.threads}"] if args.threads is not None else [])
    result = bench.run_benchmark(mode=args.mode, scenario_path=args.scenario, overrides=overrides,
                                 repeat=args.repeat)
    print(_table([(key, _format_value(value)) for key, value in result.items()], right=(False, True)))
    if args.json is not None:
        write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


def _positive_int(text: str) -> int:
    """argparse type of ``--repeat`` and ``--workers``: a whole number of at least 1, or a usage error naming the
    value."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1 or str(value) != text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: a whole number, at least 1")
    return value


# -- entry point ------------------------------------------------------------------------------------------


# -- catsim sweep -----------------------------------------------------------------------------------------


def _cmd_sweep(args: argparse.Namespace) -> int:
    from catsim_core import study as studies

    if args.scheduler and args.workers:
        raise ValueError("--workers sets up a local cluster; with --scheduler the running cluster's workers are used")
    if not args.serial:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ValueError("catsim sweep needs dask.distributed: pip install 'catsim[sweep]' (or use --serial)") \
                from None
    if args.serial and args.scheduler:
        raise ValueError("--serial runs the cases in this process; --scheduler would run them on a cluster: give one")
    st = studies.load_study(args.study)
    out = ensure_output_dir(args.out)
    print(f"{len(st.cases)} case{'s' if len(st.cases) != 1 else ''} of {st.source.name} ({', '.join(st.keys) or 'no key'} varied), "
          f"{'serially' if args.serial else args.scheduler or f'{args.workers or os.cpu_count()} local workers'}",
          flush=True)
    with _StudyBar() as bar:
        report = studies.run_study(st, out, workers=args.workers, scheduler=args.scheduler, retries=args.retries,
                                   keep_timeseries=args.keep_timeseries, serial=args.serial, progress=bar)
    written = ["sweep.json", "results.csv"] + (["results.parquet"] if (out / "results.parquet").exists() else [])
    if not args.no_plots and plotting.plots_available():
        written += [p.name for p in plotting.plot_study(out, st, report)]
    print(f"{report['n_done']} done, {report['n_failed']} failed, {report['n_cached']} cached in "
          f"{report['wall_time_s']:.1f} s; wrote {', '.join(written)} and cases/ to {out}")
    for rec in report["cases"]:
        if rec["status"] == "failed":
            print(f"  failed {rec['case_id']} {rec['values']}: {rec['error']}")
    for speed, shares in report.get("en50318_2002_share_in_range", {}).items():
        inside = ", ".join(f"{q} {100 * v:.0f} %" for q, v in shares.items() if q not in ("n_cases", "all"))
        print(f"  EN 50318:2002 ranges at {speed}, share of the {shares['n_cases']} cases inside: all "
              f"{100 * shares['all']:.0f} % ({inside})")
    return 0


class _StudyBar(_ProgressBar):
    """The study's bar: cases done, failed and cached of all, elapsed time and an estimate of the rest."""

    def __init__(self) -> None:
        super().__init__("cases")

    def __call__(self, done: int, failed: int, cached: int, total: int, elapsed_s: float) -> None:  # type: ignore[override]
        if not self.enabled:
            return
        finished = done + failed + cached
        rate = elapsed_s / max(done + failed, 1)  # cached cases take no time
        left = total - finished
        eta = f", about {rate * left:.0f} s left" if done + failed and left else ""
        filled = round(self._WIDTH * finished / max(total, 1))
        self.stream.write(f"\rcases [{'#' * filled}{'.' * (self._WIDTH - filled)}] {done} done, {failed} failed, "
                          f"{cached} cached, {left} left  {elapsed_s:.0f} s{eta}   ")
        self.stream.flush()
        self.drawn = True


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=_PROG, description="3D finite-element simulation of pantograph / overhead contact line interaction.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser("run", help="simulate a scenario and write its results",
                              description="Simulate the passage of a scenario; write summary.json, "
                                          "timeseries.csv, static_profile.csv and PNG plots into DIR.")
    run.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file")
    run.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value, e.g. operation.speed_km_h=250 or "
                          "pantographs[0].static_uplift_N=100 (repeatable)")
    run.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
    run.set_defaults(func=_cmd_run)

    wr = commands.add_parser("wear", help="wear the contact wire by many passages of the scenario's traffic",
                             description="Run the scenario's traffic ([[wear.traffic]], or its own train) for N "
                                         "passages; every [wear] update_every_passages the worn section of the "
                                         "contact wire is updated and the passages run again on it. Writes "
                                         "wear.csv, wear.json, wear.png and cycles/ (each cycle's study) into DIR.")
    wr.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (its [wear] table sets the law)")
    wr.add_argument("--passages", required=True, type=_positive_int, metavar="N", help="passages of the traffic")
    wr.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    wr.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario value, e.g. wear.update_every_passages=50000 (repeatable)")
    wr.add_argument("--workers", type=_positive_int, metavar="N",
                    help="dask worker processes for a cycle's passages (default: the machine's cores)")
    wr.add_argument("--serial", action="store_true", help="run the passages in this process, without dask")
    wr.add_argument("--no-plots", action="store_true", help="do not draw wear.png")
    wr.set_defaults(func=_cmd_wear)

    val = commands.add_parser("validate", help="check the model against a validation standard or measurements",
                              description="en50318: run the EN 50318 reference case at each speed and compare "
                                          "with the acceptance ranges (default: the shipped reconstruction of "
                                          "the 2002 case at 250 and 300 km/h; --reference: the scenario and "
                                          "ranges of a file). measured: compare a run with the measured "
                                          "statistics per section of --reference. Takes minutes. Exit code 0 "
                                          "if every quantity is in range, 1 otherwise.")
    val.add_argument("standard", choices=["en50318", "measured"], help="what to check against")
    val.add_argument("--reference", metavar="FILE.toml",
                     help="reference file: [scenario] (a base plus values) and [[ranges]] per speed (en50318) "
                          "or [[sections]] of measured statistics (measured); see catsim_core/validation.py")
    val.add_argument("--json", metavar="FILE", help="also write the report as JSON")
    val.add_argument("--mode", choices=_MODES, default=None,
                     help="solver mode (default: the scenario's solver.mode; linearized for the shipped case)")
    val.set_defaults(func=_cmd_validate)

    ben = commands.add_parser("bench", help="time a passage on one thread",
                              description="Time the EN 50318:2002 case at 300 km/h (or --scenario) on one "
                                          "thread.")
    ben.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ben.add_argument("--mode", choices=_MODES, default="linearized", help="solver mode (default: %(default)s)")
    ben.add_argument("--scenario", metavar="FILE", help="scenario to time instead of the EN 50318 case")
    ben.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario value, e.g. solver.kernels=numpy (repeatable)")
    ben.add_argument("--repeat", type=_positive_int, default=1, metavar="N",
                     help="time N passages and report the fastest (other load only slows a run down); "
                          "default: %(default)s")
    ben.add_argument("--threads", type=_positive_int, metavar="N",
                     help="solver.threads of the timed runs (2: the two-sided factor's chains on two cores); "
                          "the line passes are also timed against the one-sided factor on one thread")
    ben.add_argument("--sweep-cases", type=_positive_int, metavar="N",
                     help="instead: time a study of N EN 50318 passages (200 to 340 km/h) on --workers Dask "
                          "workers against the same N serially, and print the speed-up")
    ben.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                     help="with --sweep-cases: Dask worker processes (default: 2)")
    ben.set_defaults(func=_cmd_bench)

    swp = commands.add_parser("sweep", help="run a parameter study on dask.distributed",
                              description="Run every case of a study file (grid, explicit cases, Latin-hypercube "
                                          "samples of scenario values) on a dask cluster; write "
                                          "cases/<case_id>/summary.json as each case ends, then sweep.json, "
                                          "results.csv and plots. Finished cases are kept: run it again to "
                                          "resume.")
    swp.add_argument("study", metavar="SWEEP.toml", help="study file (see catsim_core/study.py)")
    swp.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    swp.add_argument("--workers", type=_positive_int, metavar="N",
                     help="worker processes of the local cluster, one thread each (default: the machine's cores)")
    swp.add_argument("--scheduler", metavar="ADDRESS", help="submit to this running dask scheduler "
                     "(tcp://HOST:PORT) instead of starting a local cluster")
    swp.add_argument("--retries", type=_non_negative_int, default=1, metavar="K",
                     help="tries again of a failed case before it is recorded as failed (default: %(default)s)")
    swp.add_argument("--keep-timeseries", action="store_true",
                     help="also bring each case's time series back (cases/<case_id>/timeseries.csv)")
    swp.add_argument("--serial", action="store_true", help="run the cases one after the other in this process, "
                     "without dask (a reference for the speed-up)")
    swp.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
    swp.set_defaults(func=_cmd_sweep)
    return parser


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} must be 0 or more")
    return value


#: Warnings about the user's input, printed as one line each.
_INPUT_WARNINGS = (InputWarning,)


@contextlib.contextmanager
def _warnings_as_lines() -> Iterator[None]:
    """Print each warning of :data:`_INPUT_WARNINGS` as one ``catsim: warning:`` line; others as usual."""
    with warnings.catch_warnings():
        default = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                 file: TextIO | None = None, line: str | None = None) -> None:
            if issubclass(category, _INPUT_WARNINGS):
                print(f"{_PROG}: warning: {_one_line(str(message))}", file=sys.stderr)
            else:
                default(message, category, filename, lineno, file, line)

        for category in _INPUT_WARNINGS:
            warnings.simplefilter("always", category)
        warnings.showwarning = show
        yield


@contextlib.contextmanager
def _recorded_warnings() -> Iterator[list[dict[str, str]]]:
    """Collect ``{"category", "message"}`` of every warning shown in the block; they are still shown as
    they would be (at once, not after a long run)."""
    caught: list[dict[str, str]] = []
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                 file: TextIO | None = None, line: str | None = None) -> None:
            caught.append({"category": category.__name__, "message": _one_line(str(message))})
            shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield caught


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``catsim`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 1 validation failed, 2 user error (bad arguments, input or file), 130
        interrupted.
    """
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_:  # --help, --version, usage errors: argparse has printed its message
        return exit_.code if isinstance(exit_.code, int) else 2
    with _warnings_as_lines():
        try:
            return int(args.func(args))
        except OSError as err:
            where = f": {err.filename}" if err.filename else ""
            _error(f"{err.strerror or err}{where}")
        except REFUSALS as err:  # bad input, a failed step, no static state: each its own message
            _error(str(err))
        except KeyboardInterrupt:
            print(f"\n{_PROG}: interrupted", file=sys.stderr)
            return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
