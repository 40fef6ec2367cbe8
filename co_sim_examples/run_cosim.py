"""Co-simulation of CatenaryPantograph with the CarBody and TunnelAero example FMUs under a fmpy master.

``python co_sim_examples/run_cosim.py`` runs the default case (the bundled EN 50318 line at 300 km/h, car body
and tunnel, the whole passage), prints the contact-force statistics and writes ``results/cosim/``
(``cosim.csv`` and ``contact_force.png``); :func:`run` states the figures it prints. ``--benchmark
[--repeat N]`` times the three-FMU run against a direct catsim_core run of the same scenario and prints both
wall times and the co-simulation's overhead, in per cent and in microseconds per communication step
(:func:`benchmark`); with ``--catenary-only`` the co-simulation is CatenaryPantograph alone, so the overhead
is the FMU's own, and ``--in-turns`` times the FMU alone against the core in one process, in rounds that take
turns (:func:`overhead_in_turns`: a ratio that a change of the machine's load moves less). Build the FMUs
first: ``python build_fmu.py``.

The coupling is the table of :mod:`co_sim_examples.host.coupling` (the same in ``co_sim_examples/cosim.ssp``
for other masters)::

    CarBody.pan_base.{dx,dy,dz,vz,roll,pitch,yaw} -> CatenaryPantograph.pan1.base.{...}
    TunnelAero.lift                               -> CatenaryPantograph.pan1.aero_lift
    CatenaryPantograph.pan1.position              -> TunnelAero.position

and, for a scenario of several pantographs, the same for each ``pan<k>`` with its own car body and tunnel
instance (``car<k>.*`` and ``aero<k>.*`` in the results; :func:`co_sim_examples.host.coupling.coupling`);
the statistics and plots are then every pantograph's, each over the window along its own position.

and the master is :func:`co_sim_examples.host.master.cosimulate`: fixed step ``h`` (1 ms), Jacobi, every FMU
stepping from ``t_i = t0 + i h`` with the inputs from the outputs at ``t_i``, one FMI call per FMU and
direction. Nothing here imports catsim_core before the FMUs are loaded (they must use their own packed copy);
the statistics are computed with catsim_core afterwards.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from co_sim_examples.host.coupling import (
    DIST,
    ROOT,
    ScenarioError,
    ScenarioFacts,
    channel_prefixes,
    component_parameters,
    master_scenario,
    missing_fmus,
    scenario_facts,
)
from co_sim_examples.host.master import CoSimulationError, cosimulate

if TYPE_CHECKING:  # catsim_core is imported only after the FMUs are loaded (they bring their own copy)
    from catsim_core.statistics import ContactForceStatistics


@dataclass(frozen=True)
class CoSimResult:
    """Time histories and figures of a co-simulation.

    Attributes
    ----------
    time_s : ndarray (n + 1,)
        Communication points ``t0 + i h``.
    channels : dict of ndarray (n + 1,)
        ``catsim.<output>``, ``car.<output>``, ``aero.lift`` (and ``car<k>.<output>``, ``aero<k>.lift`` of the
        further pantographs).
    statistics : ContactForceStatistics or None
        EN 50317 figures of pan1's contact force over the scenario's window (None if the run does not reach
        it).
    wall_time_s : float
        The stepping loop, initialisation excluded.
    cpu_time_s : float
        Processor time of the stepping loop (not lengthened while other processes have the processor).
    setup_time_s : float
        Instantiation and initialisation of the FMUs.
    step_s : float
        The communication step.
    files : dict of Path
        What :func:`write_results` wrote (``csv``, ``plot``).
    filter_cutoff_Hz : float
        The statistics' low-pass cut-off.
    pantograph_statistics : tuple of (ContactForceStatistics or None)
        Every pantograph's, in scenario order (the first is ``statistics``): each over the window along its
        own position, as ``catsim run`` takes them.
    warnings : tuple of str
        The FMUs' warnings (:attr:`co_sim_examples.host.master.MasterRun.warnings`).
    """

    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    statistics: ContactForceStatistics | None
    wall_time_s: float
    cpu_time_s: float
    setup_time_s: float
    step_s: float
    files: dict[str, Path] = field(default_factory=dict)
    filter_cutoff_Hz: float = 20.0
    pantograph_statistics: tuple = ()
    warnings: tuple[str, ...] = ()


STEP_S = 1e-3
"""The communication step of :func:`run` (s), the bundled line's own step."""


def run(scenario: str | Path | None = None, *, fmu_dir: str | Path = DIST, speed_m_s: float | None = None,
        stop_time_s: float | None = None, step_s: float = STEP_S, car_body: bool = True, tunnel: bool = True,
        car_parameters: dict | None = None, aero_parameters: dict | None = None,
        out_dir: str | Path | None = None, plots: bool = False, facts: ScenarioFacts | None = None) -> CoSimResult:
    """Couple the three FMUs at fixed steps and return the time histories and the contact-force statistics.

    Parameters
    ----------
    scenario : path, optional
        Scenario TOML for CatenaryPantograph; default: the one the catenary FMU was built from
        (:func:`~co_sim_examples.host.coupling.master_scenario`; the bundled EN 50318 line for a default build).
    fmu_dir : path
        Folder with CatenaryPantograph.fmu, CarBody.fmu, TunnelAero.fmu (``python build_fmu.py``).
    speed_m_s : float, optional
        Train speed, given to all three FMUs; default: the scenario's.
    stop_time_s : float, optional
        Default: the whole passage of the scenario.
    step_s : float
        Communication step.
    car_body, tunnel : bool
        Couple the example FMU; without it the input stays at its start value (0).
    car_parameters, aero_parameters : dict, optional
        Further parameters of the car body and of the tunnel, by FMI name.
    out_dir : path, optional
        Write ``cosim.csv`` (and ``contact_force.png`` if ``plots``) there.
    facts : ScenarioFacts, optional
        ``scenario_facts(scenario, fmu_dir)``, if the caller has read them already (each reading starts an
        interpreter, 0.7 s).

    Notes
    -----
    Expected figures: the default case, ``run()`` (EN 50318 line at 300 km/h, car body and tunnel from
    30 m to 570 m: 6480 steps of 1 ms), gives over the window 240-360 m (20 Hz low-pass) a mean contact
    force of 137.685 N, a standard deviation of 34.3503 N, statistical maximum 240.736 N and minimum
    34.6343 N, actual maximum 228.173 N and minimum 61.2888 N, and no contact loss, from 1440 samples
    (``python co_sim_examples/run_cosim.py``, measured).
    """
    if facts is None:
        facts = scenario_facts(scenario, fmu_dir)
    speed = facts.speed_m_s if speed_m_s is None else float(speed_m_s)
    t0 = 0.0
    stop = facts.passage_time_s(speed) if stop_time_s is None else stop_time_s
    n_steps = int(np.floor((stop - t0) / step_s + 1e-9))
    components, connections = facts.coupling()
    present = [c.name for c in components if c.name == "catenary" or (car_body and c.fmu == "CarBody.fmu")
               or (tunnel and c.fmu == "TunnelAero.fmu")]
    parameters = component_parameters(facts, scenario, speed_m_s=speed, car_parameters=car_parameters,
                                      aero_parameters=aero_parameters, components=present)
    m = cosimulate(fmu_dir, parameters, step_s=step_s, n_steps=n_steps, start_time_s=t0, components=components,
                   connections=connections)
    every = tuple(_statistics(facts, m.channels, step_s, k) for k in range(1, facts.pantographs + 1))
    result = CoSimResult(m.time_s, m.channels, every[0], wall_time_s=m.wall_time_s,
                         cpu_time_s=m.cpu_time_s, setup_time_s=m.setup_time_s, step_s=step_s,
                         filter_cutoff_Hz=facts.filter_cutoff_Hz, pantograph_statistics=every, warnings=m.warnings)
    if out_dir is not None:
        result.files.update(write_results(result, Path(out_dir), plots=plots))
    return result


def _statistics(facts: ScenarioFacts, channels: dict, step_s: float, k: int = 1) -> ContactForceStatistics | None:
    """Pantograph ``k``'s contact-force statistics over the scenario's evaluation window along its own position,
    or None if the run ends before it has crossed the window."""
    from catsim_core.statistics import contact_force_statistics

    x = channels[f"catsim.pan{k}.position"]
    mask = (x >= facts.statistics_start_m) & (x <= facts.statistics_end_m)
    if x[-1] < facts.statistics_end_m or mask.sum() < 10:
        return None
    return contact_force_statistics(channels[f"catsim.pan{k}.contact_force"], step_s, mask,
                                    cutoff_Hz=facts.filter_cutoff_Hz)


def write_results(result: CoSimResult, out_dir: Path, *, plots: bool = False) -> dict[str, Path]:
    """``cosim.csv`` (one column per channel, SI units in the header) and, if asked, ``contact_force.png`` (and
    ``contact_force_pan<k>.png`` for every further pantograph, as ``catsim run`` names them)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"csv": out_dir / "cosim.csv"}
    names = list(result.channels)
    with files["csv"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time_s", *names])
        data = np.column_stack([result.time_s, *(result.channels[n] for n in names)])
        w.writerows(data.tolist())
    if plots:
        files["plot"] = plot_contact_force(result, out_dir / "contact_force.png")
        for k in range(2, len(result.pantograph_statistics) + 1):
            files[f"plot_pan{k}"] = plot_contact_force(result, out_dir / f"contact_force_pan{k}.png", k)
    # an earlier run's plots of pantographs this run has not (or of a run with plots, this one without): only
    # the names this function writes, no other file
    for old in out_dir.glob("contact_force*.png"):
        if re.fullmatch(r"contact_force(_pan\d+)?\.png", old.name) and old not in files.values():
            old.unlink()
    return files


def plot_contact_force(result: CoSimResult, path: Path, k: int = 1) -> Path:
    """Pantograph ``k``'s contact force (unfiltered and filtered), base motion and lift along the line, as a
    PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catsim_core.statistics import lowpass_zero_phase

    car, aero = channel_prefixes(k)
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    x = result.channels[f"catsim.pan{k}.position"]
    force = result.channels[f"catsim.pan{k}.contact_force"]
    if len(result.pantograph_statistics) > 1:
        axes[0].set_title(f"pantograph {k} of {len(result.pantograph_statistics)}")
    axes[0].plot(x, force, lw=0.5, color="0.6", label="unfiltered, every communication step")
    if len(force) > 30:  # filtfilt needs a few samples
        axes[0].plot(x, lowpass_zero_phase(force, result.step_s, result.filter_cutoff_Hz), lw=0.9,
                     label=f"low-pass {result.filter_cutoff_Hz:g} Hz (as the statistics)")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[0].set_ylabel("contact force (N)")
    if f"{car}.pan_base.dz" in result.channels:
        axes[1].plot(x, 1e3 * result.channels[f"{car}.pan_base.dz"], lw=0.8, label="base dz")
        axes[1].plot(x, 1e3 * result.channels[f"{car}.pan_base.dy"], lw=0.8, label="base dy")
        axes[1].legend()
    axes[1].set_ylabel("base motion (mm)")
    if f"{aero}.lift" in result.channels:
        axes[2].plot(x, result.channels[f"{aero}.lift"], lw=0.8)
    axes[2].set_ylabel("aerodynamic lift (N)")
    axes[2].set_xlabel("pantograph position (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def benchmark(scenario: str | Path | None = None, *, fmu_dir: str | Path = DIST,
              stop_time_s: float | None = None, repeat: int = 1, catenary_only: bool = False,
              facts: ScenarioFacts | None = None) -> dict[str, Any]:
    """Wall time of the three-FMU co-simulation and of the direct catsim_core run of the same scenario.

    With ``catenary_only`` the co-simulation is CatenaryPantograph alone under the same master (no car body,
    no tunnel: its inputs stay at their start values, zero, and the direct run has zero inputs too), so the
    difference is the FMU's own cost: its FMI calls and its facade, without the two example models' work.

    The direct run is given the co-simulation's base motion and lift (:func:`replay_inputs`), so both compute
    the same passage and the difference is the co-simulation's own cost: the FMI calls, the FMU facade, the two
    example FMUs' work and the master. Both are timed without their set-up (model build): the FMU loop from
    the first to the last doStep (with the transfers and the recording), the core the stepping loop of
    :func:`catsim_core.simulation.simulate` (with its recording). Each runs in a fresh interpreter, so the
    FMU loads its own packed catsim_core and neither run warms the other's caches. With ``repeat`` > 1 the
    two run in ``repeat`` rounds, one of each per round, the order swapped from round to round; the shortest
    time of each counts (the least disturbed by other processes), and each round's own overhead gives the
    median and the range over the rounds: two runs made one after the other share the machine's load of the
    moment, which on a shared machine moves a single run by 15 % or more. The processor times are reported as
    well. ``facts``: ``scenario_facts(scenario, fmu_dir)``, if the caller has read them (each reading starts an
    interpreter).

    Returns
    -------
    dict
        ``cosim_wall_s``, ``direct_wall_s``, ``cosim_cpu_s``, ``direct_cpu_s`` (s), ``steps``,
        ``direct_steps``, ``ratio`` (co-simulation over direct wall time), ``overhead_percent`` and
        ``overhead_us_per_step``: the co-simulation's extra wall time per communication step, which stays
        meaningful whatever the core's own speed; ``cpu_overhead_percent``, ``cpu_overhead_us_per_step``:
        the same in processor time; ``overhead_percent_median`` and ``overhead_percent_range`` (lowest and
        highest) of the rounds' own wall-time overheads.

    Notes
    -----
    Expected figures depend on the machine: those measured on the project's machine (about +70 to +420 us
    per communication step, +6 to +21 %) are in fmu_src/README.md, "Co-simulation overhead".
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if stop_time_s is not None:  # before any round: the direct run's window must be one every pantograph crosses
        facts = facts or scenario_facts(scenario, fmu_dir)
        if stop_time_s * facts.speed_m_s <= facts.last_offset_m:
            shortest = math.ceil(1e3 * facts.last_offset_m / facts.speed_m_s) / 1e3
            raise ScenarioError(f"--stop-time {stop_time_s:g} s: the run would end before the last pantograph "
                                f"({facts.last_offset_m:g} m behind the first) reaches the start of the first; "
                                f"give more than {shortest:g} s")
    ctx = multiprocessing.get_context("spawn")
    cosim, direct = [], []
    inputs = None
    for r in range(max(1, repeat)):
        # the direct run needs the co-simulation's inputs: the first round runs the co-simulation first
        for kind in (("cosim", "direct") if r % 2 == 0 else ("direct", "cosim")):
            with ProcessPoolExecutor(1, mp_context=ctx, max_tasks_per_child=1) as pool:
                if kind == "cosim":
                    *timing, inputs = pool.submit(_cosim_wall_time, scenario, fmu_dir, stop_time_s,
                                                  not catenary_only).result()
                    cosim.append(tuple(timing))
                else:
                    # the same scenario: the car body's base motion and the tunnel's lift as the core's inputs
                    direct.append(pool.submit(_direct_wall_time, scenario, stop_time_s, inputs or None,
                                              fmu_dir).result())
    out: dict[str, Any] = {"steps": cosim[0][2], "direct_steps": direct[0][2], "catenary_only": catenary_only}
    for kind, k in (("wall", 0), ("cpu", 1)):
        co, di = min(r[k] for r in cosim), min(r[k] for r in direct)
        per_step_us = 1e6 * (co / out["steps"] - di / out["direct_steps"])
        prefix = "" if kind == "wall" else "cpu_"
        out.update({f"cosim_{kind}_s": co, f"direct_{kind}_s": di, f"{prefix}overhead_us_per_step": per_step_us,
                    f"{prefix}overhead_percent": 100.0 * per_step_us / (1e6 * di / out["direct_steps"])})
    out["ratio"] = out["cosim_wall_s"] / out["direct_wall_s"]
    rounds = [100.0 * ((c[0] / out["steps"]) / (d[0] / out["direct_steps"]) - 1.0) for c, d in zip(cosim, direct)]
    out["overhead_percent_median"] = float(np.median(rounds))
    out["overhead_percent_range"] = [min(rounds), max(rounds)]
    return out


def overhead_in_turns(scenario: str | Path | None = None, *, fmu_dir: str | Path = DIST, steps: int = 50,
                      rounds: int = 30) -> dict[str, Any]:
    """The CatenaryPantograph FMU's cost per communication step against the core's, timed in turns in one process.

    A fresh interpreter loads the FMU (so it runs its own packed catsim_core, which the process then imports
    for the core's run too) and steps two passages of the same scenario in ``rounds`` rounds of ``steps``
    steps each, taking turns first (as ``catsim bench`` times its ratios). The FMU gets, per communication
    step of the model's own step ``dt`` (1 ms on the bundled line, as :func:`run`'s master), the FMI traffic
    of that master: ``fmi2SetReal`` of its inputs (8 per pantograph), ``fmi2DoStep``, ``fmi2GetReal`` of the Real outputs
    the master records and ``fmi2GetBoolean`` of ``pan1.in_contact``, copied into a record row. The core gets
    what :func:`catsim_core.simulation.simulate` does per step without its recording
    (:func:`~catsim_core.solver.stepping.advance` and the step's outputs). Inputs are zero in both. A change
    of the machine's load falls on both alike, so the ratio moves less than that of two runs made one after
    the other (:func:`benchmark`); the rounds' median and range say by how much.

    Raises
    ------
    ValueError
        If ``rounds * steps`` is more than the scenario's passage.

    Returns
    -------
    dict
        ``fmu_us_per_step``, ``core_us_per_step`` (each the fastest round's), ``overhead_percent`` (the
        fastest rounds' ratio, less 1, in per cent), ``overhead_percent_median`` and
        ``overhead_percent_range`` (of the rounds' own ratios), ``steps``, ``rounds``.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), max_tasks_per_child=1) as pool:
        return pool.submit(_overhead_in_turns, scenario, fmu_dir, steps, rounds).result()


def _overhead_in_turns(scenario, fmu_dir, steps: int, rounds: int) -> dict[str, Any]:
    from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2True, fmi2Warning

    from co_sim_examples.host.fmu import Slave

    facts = scenario_facts(scenario, fmu_dir)
    components, connections = facts.coupling()
    catenary = next(c for c in components if c.name == "catenary")
    inputs = [c.end_connector for c in connections if c.end_element == "catenary"]
    slave = Slave(Path(fmu_dir) / catenary.fmu, "catenary")
    try:
        slave.initialize(0.0, component_parameters(facts, scenario, components=["catenary"])["catenary"])
        zeros, row = (fmi2Real * len(inputs))(), (fmi2Real * len(catenary.recorded))()
        flags = (fmi2Boolean * len(catenary.recorded_boolean))()
        set_inputs = slave.prepared_call("fmi2SetReal", inputs, zeros)
        get_real = slave.prepared_call("fmi2GetReal", catenary.recorded, row)
        get_boolean = slave.prepared_call("fmi2GetBoolean", catenary.recorded_boolean, flags)
        do_step, component = slave.fmu.dll.fmi2DoStep, slave.fmu.component
        # the record rows as the master writes them: numpy views of the call buffers, copied every step
        values, values_boolean = np.ctypeslib.as_array(row), np.ctypeslib.as_array(flags)
        record, record_boolean = np.zeros((steps, len(row))), np.zeros((steps, len(flags)), bool)

        # the FMU's packed catsim_core, imported by the FMU above
        from catsim_core.bench import in_turns
        from catsim_core.model import build_model
        from catsim_core.scenario import load_scenario
        from catsim_core.solver.outputs import outputs
        from catsim_core.solver.state import PantographInputs
        from catsim_core.solver.stepping import advance, make_stepper

        with master_scenario(scenario, fmu_dir) as path:
            model = build_model(load_scenario(path))
        if rounds * steps > model.n_steps():
            raise ValueError(f"rounds * steps = {rounds * steps} steps is more than the passage's {model.n_steps()}")
        system = model.system
        stepper = make_stepper(system)
        state = stepper.initial_state()
        nominal = [PantographInputs() for _ in system.pantographs]
        h = system.dt
        clock = [0]  # the FMU's communication steps so far: t = n h

        def fmu_round() -> None:
            for k in range(steps):
                set_inputs()
                if do_step(component, clock[0] * h, h, fmi2True) > fmi2Warning:
                    raise RuntimeError(f"fmi2DoStep failed: {slave.messages()}")
                clock[0] += 1
                get_real()
                get_boolean()
                record[k], record_boolean[k] = values, values_boolean

        def core_outputs(st) -> None:
            outputs(system, st)

        def core_round() -> None:
            advance(stepper, state, nominal, state.step + steps, after_step=core_outputs)

        # one call a round (a round of steps each), as catsim bench takes its turns
        times = [np.array(t) / steps for t in in_turns(fmu_round, core_round, 1, rounds)]
    finally:
        slave.free()
    ratios = times[0] / times[1]
    return {"fmu_us_per_step": 1e6 * float(times[0].min()), "core_us_per_step": 1e6 * float(times[1].min()),
            "overhead_percent": float(100.0 * (times[0].min() / times[1].min() - 1.0)),
            "overhead_percent_median": float(100.0 * (np.median(ratios) - 1.0)),
            "overhead_percent_range": [float(100.0 * (ratios.min() - 1.0)), float(100.0 * (ratios.max() - 1.0))],
            "steps": steps, "rounds": rounds}


def _cosim_wall_time(scenario, fmu_dir, stop_time_s, examples: bool = True) -> tuple[float, float, int, dict]:
    r = run(scenario, fmu_dir=fmu_dir, stop_time_s=stop_time_s, car_body=examples, tunnel=examples)
    inputs = {k: v for k, v in r.channels.items() if not k.startswith("catsim.")}  # the car bodies' and tunnels'
    return r.wall_time_s, r.cpu_time_s, len(r.time_s) - 1, inputs


def replay_inputs(channels: dict[str, np.ndarray], pantographs: int = 1):
    """The co-simulation's inputs to CatenaryPantograph as :func:`catsim_core.simulation.simulate` takes them.

    With the Jacobi master of :func:`run`, catsim's step from ``t_{n-1}`` to ``t_n`` has the car body's and
    the tunnel's outputs at ``t_{n-1}`` as inputs (record row ``n - 1``), and its initial state is made with
    the inputs' start values (zero) during initialisation. A direct run given these inputs computes what the
    FMU computed.

    Parameters
    ----------
    channels : dict of ndarray (n + 1,)
        ``car.pan_base.<dx, dy, dz, vz, roll, pitch, yaw>`` and ``aero.lift`` of pan1, ``car<k>.*`` and
        ``aero<k>.lift`` of pantograph ``k`` (any missing: zero).
    pantographs : int
        The scenario's pantographs.
    """
    from catsim_core.solver.state import PantographInputs

    zero = np.zeros(len(next(iter(channels.values())))) if channels else np.zeros(1)
    fields = {"base_dx_m": "dx", "base_dy_m": "dy", "base_dz_m": "dz", "base_vz_m_s": "vz",
              "base_roll_rad": "roll", "base_pitch_rad": "pitch", "base_yaw_rad": "yaw"}
    per_pantograph = []
    for k in range(1, pantographs + 1):
        car, aero = channel_prefixes(k)
        columns = {f: channels.get(f"{car}.pan_base.{b}", zero).tolist() for f, b in fields.items()}
        columns["lift_N"] = channels.get(f"{aero}.lift", zero).tolist()
        names = list(columns)
        per_pantograph.append([PantographInputs()] + [PantographInputs(**{f: columns[f][n] for f in names})
                                                      for n in range(len(columns["lift_N"]))])
    rows = list(zip(*per_pantograph))

    def inputs(n: int) -> list:
        return list(rows[n])  # rows[n] holds record row n - 1; rows[0]: the start values

    return inputs


def _direct_wall_time(scenario, stop_time_s, channels=None, fmu_dir=None) -> tuple[float, float, int]:
    from catsim_core.scenario import load_scenario
    from catsim_core.simulation import simulate
    from catsim_core.solver.kernel_cache import use_user_cache

    use_user_cache()  # as the FMU does: the kernels of the per-user cache, not numba's default one

    with master_scenario(scenario, fmu_dir) as path:
        overrides = []
        if stop_time_s is not None:
            sc = load_scenario(path)
            op = sc.operation
            end = op.start_m + stop_time_s * op.speed_m_s + 1e-6
            # a window every pantograph crosses (the loader asks for one): from the start to where the last
            # one ends
            last = max(p.offset_m for p in sc.pantographs)  # benchmark() refused a run too short for it
            overrides += [f"operation.end_m={end}", f"output.statistics_start_m={op.start_m}",
                          f"output.statistics_end_m={end - last}"]
        scenario_run = load_scenario(path, overrides=overrides)
    direct = simulate(scenario_run, inputs=None if channels is None
                      else replay_inputs(channels, len(scenario_run.pantographs)))
    return direct.wall_time_s, direct.cpu_time_s, direct.steps


def main(argv: list[str] | None = None) -> int:
    """``python co_sim_examples/run_cosim.py [--scenario F] [--fmu-dir D] [--out D] [--stop-time S]
    [--no-plots] [--benchmark [--repeat N] [--catenary-only] | --benchmark --in-turns]``."""
    parser = argparse.ArgumentParser(description="catsim co-simulation with a car body and a tunnel (fmpy)")
    parser.add_argument("--scenario", help="scenario TOML (default: the one the catenary FMU was built from; the bundled EN 50318 line for a default build)")
    parser.add_argument("--fmu-dir", default=str(DIST), help="folder with the three FMUs (default: dist/)")
    parser.add_argument("--out", default=str(ROOT / "results" / "cosim"), help="output folder")
    parser.add_argument("--stop-time", type=stop_time_argument, help="simulated time (s); default: the whole passage")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--benchmark", action="store_true", help="time the co-simulation against the core")
    parser.add_argument("--repeat", type=positive_int_argument, default=1,
                        help="with --benchmark: alternate the two runs this many times, keep the shortest of each")
    parser.add_argument("--catenary-only", action="store_true",
                        help="with --benchmark: CatenaryPantograph alone (no car body, no tunnel), the FMU's own cost")
    parser.add_argument("--in-turns", action="store_true",
                        help="with --benchmark: the FMU alone against the core in one process, in rounds taking turns")
    args = parser.parse_args(argv)
    _check_benchmark_options(parser, args)
    _check_paths(parser, args)
    try:
        facts = scenario_facts(args.scenario, args.fmu_dir)
        if args.in_turns:
            _print_in_turns(overhead_in_turns(args.scenario, fmu_dir=args.fmu_dir))
            return 0
        if args.benchmark:
            _print_benchmark(benchmark(args.scenario, fmu_dir=args.fmu_dir, stop_time_s=args.stop_time,
                                       repeat=args.repeat, catenary_only=args.catenary_only, facts=facts),
                             args.repeat)
            return 0
        r = run(args.scenario, fmu_dir=args.fmu_dir, stop_time_s=args.stop_time, out_dir=args.out,
                plots=not args.no_plots, facts=facts)
    except CoSimulationError as err:  # an FMU refused a step: its reason, not a traceback
        print(f"run_cosim: error: {err}", file=sys.stderr)
        return 1
    except ScenarioError as err:  # a scenario the loader refuses, or one this master cannot run as asked
        print(f"run_cosim: error: {err}", file=sys.stderr)
        return 1
    _print_run(r)
    return 0


def _print_run(r: CoSimResult) -> None:
    """The FMUs' warnings (stderr), the steps, every pantograph's statistics and the files written."""
    for text in r.warnings:
        print(f"run_cosim: warning: {text}", file=sys.stderr)
    print(f"{len(r.time_s) - 1} steps of {r.step_s} s in {r.wall_time_s:.1f} s (set-up {r.setup_time_s:.1f} s)")
    several = len(r.pantograph_statistics) > 1
    for k, stats in enumerate(r.pantograph_statistics, start=1):
        if several:
            print(f"pan{k}:" if stats is not None else f"pan{k}: the run ends before it has crossed the window")
        if stats is not None:
            for key, value in stats.as_dict().items():
                print(f"  {key}: {value:.6g}" if isinstance(value, float) else f"  {key}: {value}")
    for f in r.files.values():
        print(f"wrote {f}")


def _check_paths(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Before any run: a missing FMU, or an output path that is a file, would fail only after it (or mid-way,
    with a traceback)."""
    missing = missing_fmus(args.fmu_dir, _needed_components(args))
    if missing:
        parser.error(f"not found: {', '.join(missing)} (build the FMUs with build_fmu.py, or give --fmu-dir)")
    if not args.benchmark and Path(args.out).exists() and not Path(args.out).is_dir():
        parser.error(f"--out {args.out}: exists and is not a folder")
    if args.stop_time is not None and args.stop_time < STEP_S * (1 - 1e-9):
        parser.error(f"--stop-time {args.stop_time:g}: at least one communication step, {STEP_S:g} s (it ran "
                     "no step and wrote a CSV of the start alone)")


def _needed_components(args: argparse.Namespace) -> tuple:
    """The components whose FMU files a run with these options needs (the catenary alone with
    ``--catenary-only`` or ``--in-turns``), known before the scenario is read."""
    from co_sim_examples.host.coupling import COMPONENTS

    alone = args.benchmark and (args.catenary_only or args.in_turns)
    return tuple(c for c in COMPONENTS if c.name == "catenary" or not alone)


def positive_int_argument(text: str) -> int:
    """``--repeat`` (and the sweep's ``--workers``): a whole number of at least 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: a whole number of at least 1")
    return value


def stop_time_argument(text: str) -> float:
    """``--stop-time``: a finite, positive number of seconds (argparse turns the ValueError into a usage line)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: a simulated time in s, finite and > 0")
    return value


def _check_benchmark_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse the options of ``--benchmark`` without it, and those ``--in-turns`` does not take."""
    for flag in ("catenary_only", "in_turns"):
        if getattr(args, flag) and not args.benchmark:
            parser.error(f"--{flag.replace('_', '-')} is an option of --benchmark")
    if args.repeat != 1 and not args.benchmark:
        parser.error("--repeat is an option of --benchmark")
    if args.in_turns:
        for flag, given in (("--catenary-only", args.catenary_only), ("--repeat", args.repeat != 1),
                            ("--stop-time", args.stop_time is not None)):
            if given:
                parser.error(f"--in-turns does not take {flag} (it times the FMU alone, 30 rounds of 50 steps)")


def _print_in_turns(o: dict[str, Any]) -> None:
    lo, hi = o["overhead_percent_range"]
    print(f"CatenaryPantograph FMU alone: {o['fmu_us_per_step']:7.1f} us per step, the core {o['core_us_per_step']:7.1f} "
          f"us ({o['rounds']} rounds of {o['steps']} steps each, taking turns, fastest of each)")
    print(f"FMU overhead:             {o['overhead_percent']:+7.2f} %; rounds: median "
          f"{o['overhead_percent_median']:+.2f} % (range {lo:+.2f} to {hi:+.2f} %)")


def _print_benchmark(b: dict[str, Any], repeat: int) -> None:
    cosim = "CatenaryPantograph FMU alone" if b["catenary_only"] else "three-FMU co-simulation"
    for name, run_ in ((cosim, "cosim"), ("direct catsim_core run", "direct")):
        n = b["steps" if run_ == "cosim" else "direct_steps"]
        wall, cpu = b[f"{run_}_wall_s"], b[f"{run_}_cpu_s"]
        print(f"{name + ':':25s} {wall:7.2f} s for {n} steps ({1e6 * wall / n:7.1f} us per step; "
              f"processor time {1e6 * cpu / n:7.1f} us)")
    shortest = "" if repeat == 1 else f"; shortest of {repeat} runs each"
    print(f"co-simulation overhead:   {b['overhead_percent']:+7.2f} % ({b['overhead_us_per_step']:+.1f} us per "
          f"communication step); processor time {b['cpu_overhead_percent']:+.2f} % "
          f"({b['cpu_overhead_us_per_step']:+.1f} us){shortest}")
    if repeat > 1:
        lo, hi = b["overhead_percent_range"]
        print(f"overhead of each round:   median {b['overhead_percent_median']:+.2f} % over {repeat} rounds "
              f"(range {lo:+.2f} to {hi:+.2f} %; the order of the two runs swapped every round)")


if __name__ == "__main__":
    sys.exit(main())
