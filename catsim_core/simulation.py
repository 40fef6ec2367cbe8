"""A run of a scenario: build the model, step it from start to end, record the time histories.

:func:`simulate` is the one place where a whole passage is driven; it knows nothing of files or plots.
Time is ``t = n * dt`` (never accumulated); the leading pantograph is at ``start_m + V t``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from catsim_core.elasticity import elasticity_along_span, taut_stiffness_factor
from catsim_core.history import PARTS, PassageHistory
from catsim_core.model import Model, build_model
from catsim_core.params import parameter_error
from catsim_core.scenario import OutputParams, Scenario
from catsim_core.solver.blas import OneBlasThread
from catsim_core.solver.outputs import Outputs, outputs
from catsim_core.solver.state import PantographInputs, State
from catsim_core.solver.stepping import advance, make_stepper
from catsim_core.static_state import StaticState, evaluate_static_state, warn_static_state
from catsim_core.statistics import (
    ContactForceStatistics,
    SupportZoneStatistics,
    contact_force_statistics,
    max_uplift_mm,
    support_zone_statistics,
)


@dataclass(frozen=True)
class PassageStatistics:
    """EN 50317 statistics of one pantograph over the evaluation window."""

    pantograph: str
    contact_force: ContactForceStatistics
    max_uplift_at_support_mm: float
    window_start_m: float
    window_end_m: float
    support_zones: SupportZoneStatistics | None = None

    def as_dict(self) -> dict:
        d = {"pantograph": self.pantograph, **self.contact_force.as_dict()}
        d["max_uplift_at_support_mm"] = self.max_uplift_at_support_mm
        d["window_start_m"] = self.window_start_m
        d["window_end_m"] = self.window_end_m
        if self.support_zones is not None:
            d.update(self.support_zones.as_dict())
        return d


@dataclass(frozen=True)
class SimulationResult:
    """Time histories and figures of a run.

    Attributes
    ----------
    history : PassageHistory
        Every step's outputs as arrays per pantograph, OCL and panhead part, support uplifts, dropper
        forces and the number of slack droppers; :func:`catsim_core.history.named_channels` names them as
        the columns of ``timeseries.csv``.
    statistics : tuple[PassageStatistics, ...]
    support_x_m : ndarray (n_sup_main,)
        The main OCL's support positions (m); every OCL's are ``history.support_x_m`` with ``support_line``.
    setup_time_s, wall_time_s, cpu_time_s : float
        Model build and factorisation; dynamic passage; processor time of the passage (all threads: unlike
        the wall time, not lengthened while other processes have the processor).
    steps : int
    counters : dict
    static_state : StaticState or None
        The lines' static state against their design (tensions, heights, blow-off, working width).
    """

    scenario: Scenario
    history: PassageHistory
    statistics: tuple[PassageStatistics, ...]
    support_x_m: np.ndarray
    setup_time_s: float
    wall_time_s: float
    cpu_time_s: float
    steps: int
    n_dof: int
    counters: dict
    static_profile: dict
    contacts: list = field(default_factory=list)
    geometry: dict = field(default_factory=dict)
    static_state: StaticState | None = None


ProgressCallback = Callable[[int, int], None]
InputsCallback = Callable[[int], "list[PantographInputs]"]


def simulate(
    scenario: Scenario,
    *,
    progress: ProgressCallback | None = None,
    model: Model | None = None,
    inputs: InputsCallback | None = None,
) -> SimulationResult:
    """Run the scenario's passage (see module docstring).

    Parameters
    ----------
    progress : callable(step, n_steps), optional
        Called about 200 times during the run.
    model : Model, optional
        A model already built for this scenario (skips the set-up).
    inputs : callable(n) -> list of PantographInputs, optional
        The base motion and extra lift of every pantograph during the step to ``t = n dt`` (n = 1 ..
        n_steps), as a vehicle-dynamics or aerodynamics model gives them, the same as the FMU's inputs;
        ``inputs(0)`` gives the base pose of the initial state. Default: none (the nominal base path, no
        extra lift).

    Warns
    -----
    WorkingWidthWarning
        When, in the static state, the contact wire leaves a panhead's working width along its run.
    SpeedWarning
        When the static tension (after a temperature change) puts the speed above 70 % of a contact
        wire's wave speed (see :mod:`catsim_core.static_state`).

    Raises
    ------
    ParameterError
        For a standing train (``operation.speed_km_h = 0``): a passage needs a speed.
    """
    if scenario.operation.speed_km_h <= 0.0:
        raise parameter_error("operation.speed_km_h", scenario.operation.speed_km_h, "km/h",
                              "> 0 for a passage from start_m to end_m (a standing train runs through the FMU, "
                              "train_speed = 0)")
    with OneBlasThread():
        t0 = time.perf_counter()
        if model is None:
            model = build_model(scenario)
        state = evaluate_static_state(scenario, model)
        state.check_speed()
        warn_static_state(state)
        stepper = make_stepper(model.system)
        st = stepper.initial_state(None if inputs is None else list(inputs(0)))
        setup = time.perf_counter() - t0
        n_steps = model.n_steps()
        rec = _Recorder(model, n_steps)
        rec.record(0, outputs(model.system, st))
        every = max(n_steps // 200, 1)

        def after_step(s: State) -> None:
            rec.record(s.step, outputs(model.system, s))
            if progress is not None and s.step % every == 0:
                progress(s.step, n_steps)

        nominal = [PantographInputs() for _ in model.pantographs]
        t1, c1 = time.perf_counter(), time.process_time()
        advance(stepper, st, nominal if inputs is None else inputs, n_steps, after_step=after_step)
        wall, cpu = time.perf_counter() - t1, time.process_time() - c1
    history = rec.history()
    stats = passage_statistics(model, history, scenario.output)
    return SimulationResult(
        scenario=scenario,
        history=history,
        statistics=stats,
        support_x_m=model.contact_x_m[model.ocl.support_station],
        setup_time_s=setup,
        wall_time_s=wall,
        cpu_time_s=cpu,
        steps=n_steps,
        n_dof=model.n,
        counters=dict(st.counters),
        static_profile=static_profile(scenario, model),
        contacts=contact_intervals(history),
        geometry=static_geometry(model),
        static_state=state,
    )


class _Recorder:
    """Preallocated arrays of a :class:`~catsim_core.history.PassageHistory`, filled step by step."""

    def __init__(self, model: Model, n_steps: int):
        n = n_steps + 1
        n_p = len(model.pantographs)
        n_l = len(model.line_names)
        self.pantographs = model.pantograph_names
        self.lines = tuple(model.line_names)
        self.support_x_m = model.support_x_m
        self.support_line = model.support_line
        lines = model.network.lines
        self.dropper_x_m = np.concatenate([ln.station_x_m[ln.dropper_station] for ln in lines])
        self.dropper_line = np.concatenate([np.full(len(ln.dropper_station), li, dtype=np.intp)
                                            for li, ln in enumerate(lines)])
        self.t_s = np.asarray(model.dt * np.arange(n), dtype=np.float64)
        self.position_m = np.zeros((n, n_p))
        self.contact_force_N = np.zeros((n, n_p))
        self.in_contact = np.zeros((n, n_p), dtype=bool)
        self.contact_point_m = np.zeros((n, n_p, 3))
        self.panhead_height_m = np.zeros((n, n_p))
        self.gap_m = np.zeros((n, n_p))
        self.line_contact_force_N = np.zeros((n, n_p, n_l))
        self.line_contact_height_m = np.zeros((n, n_p, n_l))
        self.line_gap_m = np.zeros((n, n_p, n_l))
        self.part_force_N = np.zeros((n, n_p, n_l, len(PARTS)))
        self.support_uplift_m = np.zeros((n, len(model.support_uz)))
        self.dropper_force_N = np.zeros((n, len(model.line.clamp_top)))
        self.n_slack = np.zeros(n, dtype=np.intp)

    def record(self, n: int, out: Outputs) -> None:
        """Copy the outputs ``out`` of step ``n`` into the arrays."""
        self.position_m[n] = out.position_m
        self.contact_force_N[n] = out.contact_force_N
        self.in_contact[n] = out.contact_force_N > 0.0
        self.contact_point_m[n] = out.contact_point_m
        self.panhead_height_m[n] = out.head_height_m
        self.gap_m[n] = out.gap_m
        self.line_contact_force_N[n] = out.line_force_N
        self.line_contact_height_m[n] = out.line_height_m
        self.line_gap_m[n] = out.line_gap_m
        self.part_force_N[n] = out.part_force_N
        self.support_uplift_m[n] = out.support_uplift_m
        self.dropper_force_N[n] = out.dropper_force_N
        self.n_slack[n] = out.n_slack

    def history(self) -> PassageHistory:
        """The recorded history (it shares the recorder's arrays and makes them read-only)."""
        return PassageHistory(
            t_s=self.t_s, pantographs=self.pantographs, lines=self.lines, support_x_m=self.support_x_m,
            support_line=self.support_line, dropper_x_m=self.dropper_x_m, dropper_line=self.dropper_line, position_m=self.position_m,
            contact_force_N=self.contact_force_N, in_contact=self.in_contact,
            contact_point_m=self.contact_point_m, panhead_height_m=self.panhead_height_m, gap_m=self.gap_m,
            line_contact_force_N=self.line_contact_force_N, line_contact_height_m=self.line_contact_height_m,
            line_gap_m=self.line_gap_m, part_force_N=self.part_force_N, support_uplift_m=self.support_uplift_m,
            dropper_force_N=self.dropper_force_N, n_slack=self.n_slack)


def passage_statistics(model: Model, history: PassageHistory, output: OutputParams,
                       window: tuple[float, float] | None = None) -> tuple[PassageStatistics, ...]:
    """EN 50317 statistics of each pantograph over ``output.statistics_start_m .. statistics_end_m``.

    The window is the stretch of line each pantograph travels over; the uplift is the largest over the
    supports inside the window (of every OCL on the run's track, ``model.run_track_lines``) while the pantograph
    is inside it, and the support zones are before those supports. ``window`` = (start, end) in m replaces the
    scenario's (a measured section of a line test, say). The loader makes every pantograph cross the
    scenario's own window; a trailing pantograph that does not reach a given ``window`` during the run gets no
    statistics (it is left out of the tuple).
    """
    out = output
    start, end = (out.statistics_start_m, out.statistics_end_m) if window is None else window
    # the supports of the OCLs on the run's track, whose positions are along it (of every one of them: which
    # line is the running one changes along an overlap, and the order of the [[lines]] tables must not matter)
    on_track = np.isin(np.asarray(history.support_line), model.run_track_lines)
    support_x = np.where(on_track, history.support_x_m, np.nan)
    in_window = (support_x >= start - 1e-9) & (support_x <= end + 1e-9)
    uplift = history.support_uplift_m[:, in_window]
    stats = []
    for i, name in enumerate(history.pantographs):
        x = history.position_m[:, i]
        mask = (x >= start) & (x <= end)
        if not mask.any():
            continue
        cf = contact_force_statistics(history.contact_force_N[:, i], model.dt, mask,
                                      cutoff_Hz=out.filter_cutoff_Hz)
        up = max_uplift_mm(uplift, mask) if uplift.shape[1] else float("nan")
        zones = support_zone_statistics(history.contact_force_N[:, i], x, support_x[on_track], mask)
        stats.append(PassageStatistics(name, cf, up, start, end, zones))
    return tuple(stats)


def static_profile(scenario: Scenario, model: Model) -> dict:
    """Static contact wire heights, dropper lengths and the elasticity along the central span.

    The top-level entries are the main (first) OCL's, as before several OCLs existed; ``"lines"`` holds, for
    every OCL in scenario order, its name, stations, static and design heights and central-span elasticity.
    """
    st = model.network.structure
    factor = taut_stiffness_factor(model)
    lines = []
    for k, (params, ocl) in enumerate(zip(scenario.ocls, model.network.lines)):
        cn = ocl.contact_nodes
        x_e, e = elasticity_along_span(model, params, line=k, factor=factor)
        lines.append({
            "name": params.name,
            "station_x_m": ocl.station_x_m,
            "contact_wire_height_m": st.positions_m[cn, 2] + model.static.u.reshape(-1, 6)[cn, 2],
            "design_contact_wire_height_m": ocl.design_contact_height_m,
            "elasticity_x_m": x_e,
            "elasticity_mm_N": 1e3 * e,
        })
    main = lines[0]
    return {
        "elasticity_x_m": main["elasticity_x_m"],
        "elasticity_mm_N": main["elasticity_mm_N"],
        "station_x_m": model.contact_x_m,
        "contact_wire_height_m": main["contact_wire_height_m"],
        "design_contact_wire_height_m": model.ocl.design_contact_height_m,
        "dropper_x_m": model.contact_x_m[model.ocl.dropper_station],
        "dropper_length_m": model.ocl.dropper_length_m,
        "dropper_static_force_N": model.clamp_static_N,
        "lines": lines,
    }


def contact_intervals(history: PassageHistory, *, min_duration_s: float = 0.0) -> list[dict]:
    """Intervals during which a wire touches a panhead part, for every pantograph.

    A pantograph whose contact is not told apart by OCL and part (one OCL, no horn contact, see
    :meth:`~catsim_core.history.PassageHistory.parts_resolved`) has strip intervals where its total contact
    force is positive.

    Returns
    -------
    list of dict
        ``{"pantograph", "wire", "part", "start_s", "end_s"}`` with wire an OCL name and part ``"strip"``
        or ``"horn"``, sorted by start time; intervals shorter than ``min_duration_s`` are left out.
    """
    t = history.t_s
    out = []
    for i, pantograph in enumerate(history.pantographs):
        resolved = history.parts_resolved(i)
        for li, line in enumerate(history.lines):
            for part_index, part in enumerate(PARTS):
                if resolved:
                    on = history.part_force_N[:, i, li, part_index] > 0.0
                elif part_index == 0:
                    on = history.contact_force_N[:, i] > 0.0
                else:
                    continue
                edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
                for a, b in zip(edges[::2], edges[1::2]):
                    start, end = float(t[a]), float(t[b - 1])
                    if end - start >= min_duration_s:
                        out.append({"pantograph": pantograph, "wire": line, "part": part, "start_s": start,
                                    "end_s": end})
    out.sort(key=lambda d: (d["start_s"], d["wire"], d["part"]))
    return out


def static_geometry(model: Model) -> dict:
    """Static 3D geometry of every OCL for pictures: ``{"wires": [(label, (k, 3))], "droppers": (n, 2, 3)}`` (m).

    The wires are the contact wires, messengers, auxiliary messengers and stitch wires (all of a line's in
    one polyline, NaN rows between them); the droppers include the hangers.
    """
    st = model.network.structure
    xyz = st.positions_m + model.static.u.reshape(-1, 6)[:, :3]
    wires_out = []
    drops = []
    for name, ln in zip(model.line_names, model.network.lines):
        wires_out.append((f"{name}: contact wire", xyz[ln.contact_nodes]))
        wires_out.append((f"{name}: messenger", xyz[ln.messenger_nodes]))
        if len(ln.auxiliary_nodes):
            wires_out.append((f"{name}: auxiliary messenger", xyz[ln.auxiliary_nodes]))
        if len(ln.stitch_beams):
            ends = st.beams.nodes[ln.stitch_beams]
            # one polyline, broken wherever a beam does not start where the one before ended
            breaks = np.flatnonzero(ends[1:, 0] != ends[:-1, 1]) + 1
            pieces = [np.concatenate([xyz[e[:, 0]], xyz[e[-1:, 1]]]) for e in np.split(ends, breaks)]
            gap = np.full((1, 3), np.nan)
            wires_out.append((f"{name}: stitch wires",
                              np.concatenate([row for p in pieces for row in (p, gap)][:-1])))
        drops.append(np.stack([xyz[ln.dropper_lower_nodes], xyz[ln.dropper_top_nodes]], axis=1))
    return {"wires": wires_out, "droppers": np.concatenate(drops)}
