"""Benchmark: the wall time of a dynamic passage on one thread.

:func:`run_benchmark` times the EN 50318:2002 reference case at 300 km/h (or a given scenario) with
:func:`catsim_core.simulation.simulate`, which pins BLAS to one thread, so the figure is that of one core
and comparable across machines with different core counts. The set-up (line layout, static equilibrium,
factorisation) is reported apart from the passage itself. It returns plain data and prints nothing; the
``catsim bench`` command formats it.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from catsim_core.model import build_model
from catsim_core.params import ParameterError
from catsim_core.scenario import Scenario, bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.stepping import Stepper
from catsim_core.solver.system import System
from catsim_core.summary import run_figures

__all__ = ["in_turns", "line_passes_s_per_step", "line_passes_speedup", "memory_floor", "nonlinear_over_linearized",
           "run_benchmark", "step_over_line_passes", "sweep_speedup"]

_REFERENCE_SPEED_KM_H = 300.0


def run_benchmark(
    mode: Literal["linearized", "nonlinear"] = "linearized",
    scenario_path: str | Path | None = None,
    overrides: list[str] | None = None,
    repeat: int = 1,
) -> dict[str, Any]:
    """Time one passage, or the fastest of ``repeat``.

    Parameters
    ----------
    mode : {"linearized", "nonlinear"}
        ``solver.mode`` of the run; it replaces the mode of a given scenario file too.
    scenario_path : str or Path, optional
        Scenario to time, as it is; default: the bundled ``en50318_2002`` at 300 km/h.
    overrides : list of str, optional
        ``dotted.key=value`` changes applied last, as ``catsim run --set`` (e.g. ``solver.kernels=numpy``).
    repeat : int, default 1
        Passages to time, each with its own set-up; the figures are those of the fastest. On a shared
        machine other load only ever slows a run down, so the fastest of a few is the figure that
        repeats; ``real_time_factor_runs`` lists them all.

    Returns
    -------
    dict
        ``scenario`` (path), ``mode``, ``kernels`` (the implementation used), ``n_dof``, ``dt_s``, ``steps``,
        ``simulated_time_s``, ``wall_time_s`` (the time loop), ``setup_time_s`` (model build), ``real_time_factor``
        (wall time over simulated time: below 1 is faster than real time), ``peak_memory_MB``
        (peak resident set size of this process so far, in MiB), ``repeat`` and ``real_time_factor_runs``
        (every passage's, in the order run); for the linearized mode also ``line_passes_s_per_step`` and
        ``line_passes_real_time_factor`` (see :func:`line_passes_s_per_step`), else None, and the figures of
        :func:`line_passes_speedup` (the line passes against the one-sided factor on one thread, in one
        run); the figures of :func:`memory_floor` with ``step_over_memory_floor`` and
        ``line_passes_over_memory_floor`` (a step, and its line passes, as multiples of the time the bytes a
        step must move take at the read bandwidth measured in this run); the figures of
        :func:`step_over_line_passes` (a whole step against its line passes, timed in turns), or for the
        nonlinear mode those of :func:`nonlinear_over_linearized` (its step against a linearized one, in turns);
        ``factor`` and ``threads`` (the solver's), ``load_average_1min`` (the machine's load when it
        ended: a two-thread figure means little on a busy machine).

    Raises
    ------
    ParameterError
        If the scenario file is missing or invalid, ``mode`` is not a solver mode or ``repeat`` is not a
        positive whole number.
    """
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise ParameterError(f"repeat = {repeat!r} is not allowed: a whole number of passages, at least 1",
                             key="repeat", value=repeat)
    changes = [f"solver.mode={mode}"]
    if scenario_path is None:
        path = bundled_scenario("en50318_2002")
        changes.insert(0, f"operation.speed_km_h={_REFERENCE_SPEED_KM_H!r}")
    else:
        path = Path(scenario_path)
    scenario = load_scenario(path, overrides=changes + list(overrides or []))
    results = [simulate(scenario) for _ in range(repeat)]
    result = min(results, key=lambda r: r.wall_time_s)
    simulated_s = result.steps * scenario.solver.time_step_s
    system = build_model(scenario).system  # one model for the timings below (3 km: 5 s of set-up each)
    floor, n_line, kd = _line_passes(scenario, system=system)
    memory = memory_floor(n_line, kd)
    peak_MB = _peak_memory_MB()  # before the comparison builds two more steppers
    compared = line_passes_speedup(scenario, system=system)
    rest = (step_over_line_passes(scenario, system=system) if scenario.solver.mode == "linearized"
            else nonlinear_over_linearized(scenario, system=system))
    return {
        "scenario": str(path),
        **run_figures(scenario, result),
        "factor": scenario.solver.factor,
        "threads": scenario.solver.threads,
        "peak_memory_MB": peak_MB,
        "repeat": repeat,
        "real_time_factor_runs": [r.wall_time_s / simulated_s for r in results],
        "line_passes_s_per_step": floor,
        "line_passes_real_time_factor": None if floor is None else floor / scenario.solver.time_step_s,
        **memory,
        "step_over_memory_floor": result.wall_time_s / result.steps / memory["memory_floor_s_per_step"],
        "line_passes_over_memory_floor": None if floor is None else floor / memory["memory_floor_s_per_step"],
        **(compared or {}),
        **(rest or {}),
        "load_average_1min": os.getloadavg()[0],
    }


def memory_floor(n_dof: int, half_bandwidth: int, repeats: int = 30) -> dict[str, float]:
    """What a linearized step must read and write over the whole line, at this machine's read bandwidth.

    A step sweeps the banded factor twice (``n (kd + 1)`` doubles each time) and passes over about 19 line
    vectors of ``n`` doubles: each sweep reads and writes its right-hand side (4), the Newmark update reads
    ``u, v, a``, the three ``K_s`` products, the solution, the total right-hand side and the mass (9) and
    writes ``u, v, a``, the three products and the next predictor (7, less the one written in place). The
    read bandwidth is measured here, in the same run, as the fastest of ``repeats`` sums of an array the size
    of the factor (one thread, numpy's vectorised reduction): machines of the same kind differ by a factor
    of four and more in it, so a step's cost is best read as a multiple of this floor.

    Parameters
    ----------
    n_dof : int
        Line DOFs ``n`` (reduced, without the pantographs').
    half_bandwidth : int
        ``kd`` of the effective matrix.
    repeats : int
        Timed sums.

    Returns
    -------
    dict
        ``memory_floor_bytes_per_step``, ``read_bandwidth_GB_s`` (1e9 bytes per second) and
        ``memory_floor_s_per_step`` (their quotient).
    """
    factor = np.ones(n_dof * (half_bandwidth + 1))
    best = np.inf
    float(factor.sum())  # numpy's reduction runs on one thread (no BLAS)
    for _ in range(repeats):
        start = time.perf_counter()
        float(factor.sum())
        best = min(best, time.perf_counter() - start)
    bandwidth = factor.nbytes / best
    moved = 2 * factor.nbytes + 19 * 8 * n_dof
    return {"memory_floor_bytes_per_step": float(moved), "read_bandwidth_GB_s": bandwidth / 1e9,
            "memory_floor_s_per_step": moved / bandwidth}


def line_passes_s_per_step(scenario: Scenario, steps: int = 200, blocks: int = 5) -> float | None:
    """Time a linearized step's passes over the whole line alone: the floor of a step on this machine.

    Every exact step of the linearized mode sweeps the whole factor twice (``U^-T r``, then ``U^-1 y``) and
    makes one Newmark update pass over the line (which also forms the next predictor); the rest of a step
    works on the few unknowns near the pantographs. These passes are timed here on the scenario's own
    factor, with nothing else, as the fastest of ``blocks`` blocks of ``steps`` repetitions, so that
    ``real_time_factor`` can be read against what the line-wide passes alone cost.

    Parameters
    ----------
    scenario : Scenario
    steps, blocks : int
        Repetitions per block and number of blocks.

    Returns
    -------
    float or None
        Seconds per step; None for the nonlinear mode (whose step re-forms the nonlinear forces each
        Newton iteration, so it has no such floor).
    """
    return _line_passes(scenario, steps, blocks)[0]


def _line_passes(scenario: Scenario, steps: int = 200, blocks: int = 5,
                 system: System | None = None) -> tuple[float | None, int, int]:
    """:func:`line_passes_s_per_step`, the line's DOFs and the half-bandwidth of its effective matrix."""
    stepper = LinearizedStepper(system or build_model(scenario).system)
    if scenario.solver.mode != "linearized":
        return None, stepper.n, stepper.kd
    st = stepper.initial_state()
    # a right-hand side of the size of the step's (the arithmetic does not depend on the values)
    rhs = 1e-3 * stepper.s_mass * stepper.system.line.mass
    best = np.inf
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(steps):
            stepper.line_passes(st, rhs)
        best = min(best, (time.perf_counter() - start) / steps)
    return best, stepper.n, stepper.kd


def line_passes_speedup(scenario: Scenario, steps: int = 30, rounds: int = 40,
                        system: System | None = None) -> dict[str, Any] | None:
    """The line passes of the scenario's solver against today's kernels, timed in turns in one process.

    The reference is the same kernels with the one-sided factor on one thread (``solver.factor = "one_sided"``,
    ``solver.threads = 1``). Each of ``rounds`` rounds times ``steps`` repetitions of each, one after the
    other and in turns first (:func:`in_turns`), so that a change of the machine's load falls on both alike.
    ``system``: the scenario's, if already built.

    Returns
    -------
    dict or None
        ``line_passes_one_sided_s_per_step`` and ``line_passes_compared_s_per_step`` (the fastest round's time
        per step of each), ``line_passes_speedup`` (their ratio) and ``line_passes_speedup_range`` (the lowest
        and highest ratio of one round); None for the nonlinear mode.
    """
    if scenario.solver.mode != "linearized":
        return None
    system = system or build_model(scenario).system
    reference = replace(system, options=replace(system.options, factor="one_sided", threads=1))
    compared, one_sided = (_line_passes_call(LinearizedStepper(sysm)) for sysm in (system, reference))
    compared_t, one_sided_t = in_turns(compared, one_sided, steps, rounds)
    ratios = np.array(one_sided_t) / np.array(compared_t)
    return {"line_passes_one_sided_s_per_step": min(one_sided_t),
            "line_passes_compared_s_per_step": min(compared_t),
            "line_passes_speedup": min(one_sided_t) / min(compared_t),
            "line_passes_speedup_range": [float(ratios.min()), float(ratios.max())]}


def step_over_line_passes(scenario: Scenario, steps: int = 50, rounds: int = 30,
                          system: System | None = None) -> dict[str, Any] | None:
    """A whole linearized step against its line passes alone, timed in turns in one process.

    A step of the passage (:meth:`LinearizedStepper.step` and its :func:`~catsim_core.solver.outputs.outputs`, as
    :func:`~catsim_core.simulation.simulate` records them) costs its passes over the whole line plus the work
    at the pantographs (search, windows, the condensed laws, the bookkeeping). Each of ``rounds`` rounds times
    ``steps`` steps of the passage from its start (after 100 steps that compile and warm up) and ``steps``
    line passes on a second state of the same stepper, in turns first (:func:`in_turns`), so that a change of
    the machine's load falls on both alike; the passage goes on from round to round. ``system``: the
    scenario's, if already built.

    Returns
    -------
    dict or None
        ``step_s_per_step`` (the fastest round's), ``step_over_line_passes`` (the fastest round of steps over
        the fastest round of line passes) and ``step_over_line_passes_range`` (the lowest and highest ratio
        of one round); None for the nonlinear mode.
    """
    if scenario.solver.mode != "linearized":
        return None
    system = system or build_model(scenario).system
    stepper = LinearizedStepper(system)
    step_t, pass_t = in_turns(_passage_step(system, stepper), _line_passes_call(stepper), steps, rounds)
    ratios = np.array(step_t) / np.array(pass_t)
    return {"step_s_per_step": min(step_t), "step_over_line_passes": min(step_t) / min(pass_t),
            "step_over_line_passes_range": [float(ratios.min()), float(ratios.max())]}


def nonlinear_over_linearized(scenario: Scenario, steps: int = 20, rounds: int = 30,
                              system: System | None = None) -> dict[str, Any] | None:
    """A nonlinear step of the passage against a linearized one on the same line, timed in turns in one process.

    Each of ``rounds`` rounds times ``steps`` steps (with their outputs) of the nonlinear stepper and as many
    of the linearized one, in turns first (:func:`in_turns`), each going on along its own passage from the
    start (after 100 steps that compile and warm up), so that a change of the machine's load falls on both
    alike. ``system``: the scenario's, if already built.

    Returns
    -------
    dict or None
        ``nonlinear_s_per_step`` and ``linearized_s_per_step`` (the fastest round of each),
        ``nonlinear_over_linearized`` (their ratio) and ``nonlinear_over_linearized_range`` (the lowest and
        highest ratio of one round); None for the linearized mode.
    """
    if scenario.solver.mode != "nonlinear":
        return None
    from catsim_core.solver.nonlinear import NonlinearStepper

    system = system or build_model(scenario).system
    nl_t, lin_t = in_turns(_passage_step(system, NonlinearStepper(system)),
                            _passage_step(system, LinearizedStepper(system)), steps, rounds)
    ratios = np.array(nl_t) / np.array(lin_t)
    return {"nonlinear_s_per_step": min(nl_t), "linearized_s_per_step": min(lin_t),
            "nonlinear_over_linearized": min(nl_t) / min(lin_t),
            "nonlinear_over_linearized_range": [float(ratios.min()), float(ratios.max())]}


def _line_passes_call(stepper: LinearizedStepper) -> Callable[[], None]:
    """One repetition of ``stepper``'s line passes on a state of its own (:meth:`LinearizedStepper.line_passes`)."""
    st = stepper.initial_state()
    # a right-hand side of the size of the step's (the arithmetic does not depend on the values)
    rhs = 1e-3 * stepper.s_mass * stepper.system.line.mass
    return lambda: stepper.line_passes(st, rhs)


def _passage_step(system: System, stepper: Stepper) -> Callable[[], None]:
    """The next step of ``stepper``'s passage with its outputs, as ``simulate`` records them, after 100 steps
    that compile and warm up."""
    from catsim_core.solver.outputs import outputs
    from catsim_core.solver.state import PantographInputs

    st = stepper.initial_state()
    nominal = [PantographInputs() for _ in system.pantographs]

    def step() -> None:
        stepper.step(st, nominal)
        outputs(system, st)

    for _ in range(100):
        step()
    return step


def in_turns(first: Callable[[], None], second: Callable[[], None], steps: int,
              rounds: int) -> tuple[list[float], list[float]]:
    """Seconds per call of ``first`` and of ``second`` in each of ``rounds`` rounds of ``steps`` calls each.

    The order alternates from round to round: timed against itself in 7 rounds, the one-sided factor came out
    1.1 times faster when always second.
    """
    times: tuple[list[float], list[float]] = ([], [])
    for r in range(rounds):
        for k in ((0, 1) if r % 2 == 0 else (1, 0)):
            call = (first, second)[k]
            start = time.perf_counter()
            for _ in range(steps):
                call()
            times[k].append((time.perf_counter() - start) / steps)
    return times


def _peak_memory_MB() -> float:
    """Peak resident set size of this process, MiB (``getrusage`` gives kB on Linux, bytes on macOS)."""
    import resource  # Unix only: imported here so that importing catsim_core.bench works everywhere

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


SWEEP_SPEEDS_KM_H = (200.0, 220.0, 240.0, 260.0, 280.0, 300.0, 320.0, 340.0)
"""The cases of the study benchmark: the EN 50318:2002 line at these speeds, whole passages."""


def sweep_speedup(workers: int = 2, n_cases: int = 8) -> dict[str, Any]:
    """Wall time of a study of ``n_cases`` EN 50318 passages on ``workers`` Dask workers against the same serially.

    The serial run goes case after case in this process (``catsim sweep --serial``); the parallel one starts a
    LocalCluster of one-thread worker processes, whose start-up is part of its wall time. Each into a fresh
    folder, so no case is cached. Needs dask.distributed.

    Returns
    -------
    dict
        ``n_cases``, ``workers``, ``serial_wall_s``, ``parallel_wall_s`` and ``speedup`` (their ratio).
    """
    import tempfile

    from catsim_core.study import load_study, run_study

    if not 1 <= n_cases <= len(SWEEP_SPEEDS_KM_H):
        raise ParameterError(f"--sweep-cases {n_cases}: from 1 to {len(SWEEP_SPEEDS_KM_H)}")
    with tempfile.TemporaryDirectory(prefix="catsim_sweep_bench_") as tmp:
        folder = Path(tmp)
        speeds = ", ".join(repr(v) for v in SWEEP_SPEEDS_KM_H[:n_cases])
        (folder / "bench.toml").write_text(f'scenario = "en50318_2002"\n[grid]\n"operation.speed_km_h" = [{speeds}]\n')
        study = load_study(folder / "bench.toml")
        t0 = time.perf_counter()
        serial = run_study(study, folder / "serial", serial=True)
        t1 = time.perf_counter()
        parallel = run_study(study, folder / "parallel", workers=workers)
        t2 = time.perf_counter()
    for report in (serial, parallel):
        if report["n_done"] != n_cases:
            raise RuntimeError(f"the study benchmark's cases failed: {[c['error'] for c in report['cases']]}")
    return {"n_cases": n_cases, "workers": workers, "serial_wall_s": t1 - t0, "parallel_wall_s": t2 - t1,
            "speedup": (t1 - t0) / (t2 - t1)}
