"""The three-FMU co-simulation of :mod:`co_sim_examples.run_cosim`, run from its SSP by libcosim (libcosimpy).

A second, independent master: libcosim (Open Simulation Platform, C++) loads the SSP archive written by
:func:`co_sim_examples.host.ssp.write_ssp` -- components, connections and parameter values all come from the
SSD -- and runs its fixed-step algorithm at 1 ms. ``python co_sim_examples/run_libcosim.py --stop-time 0.3``
prints the contact-force figures; ``tests/test_cosim_second_master.py`` compares the time series with the
fmpy master to 1e-9.

Master algorithm (libcosim ``fixed_step_algorithm``), the same as run_cosim.py's:

- initialisation: parameters (the SSD's parameter set) set before ``fmi2EnterInitializationMode``; libcosim's
  fixed-step algorithm (in its current source) also transfers the connections a few times in initialisation
  mode, then exits initialisation mode and transfers every connection once more, so the first step starts
  from the outputs at ``t0`` (as the transfer before the first step of :mod:`co_sim_examples.host.master`).
  Values transferred *in* initialisation mode do not change this run: the car body's roof is at rest at
  ``t0`` (the catenary's start inputs, 0), the catenary's initial state ignores the lift, and the tunnel's
  ``position`` (the catenary's outputs are NaN before ``fmi2ExitInitializationMode``) is overwritten before
  the first step. The test shows the same numbers as the fmpy master from ``t0`` on;
- each step, Jacobi: every slave steps from ``t_i`` with the inputs from the outputs at ``t_i``, then all
  connections are transferred (the slaves step in a worker pool; the order does not matter for Jacobi).

Time is integer nanoseconds in libcosim: the step is ``1_000_000`` ns (``from_step_size(1e-3)`` truncates to
0). The FMUs see ``t_i = i * 1e6 * 1e-9`` s, which can differ from ``i * 1e-3`` in the last bit; they step
on their own grid (within 1e-6 of their step), so this does not change any result.

The time series come from a libcosim time-series observer, read through ``cosim_observer_slave_get_real_samples``
directly: libcosimpy 0.0.6's ``time_series_real_samples`` counts samples by non-zero step numbers and so
drops one sample whenever step 0 (the initial values) is asked for.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from co_sim_examples.host.coupling import DIST, ScenarioError, coupling, missing_fmus, pantographs_of, real_channels
from co_sim_examples.host.ssp import write_ssp
from co_sim_examples.run_cosim import stop_time_argument

STEP_NS = 1_000_000
# executions kept to the end of the process (see ``release`` of :func:`run`)
_KEPT: list = []
CHANNELS: dict[str, tuple[str, str]] = real_channels()
"""Channel name (as in run_cosim.CoSimResult.channels) -> (component, variable): the recorded Real outputs of a
scenario with one pantograph (:func:`channels_of` gives those of the SSP run)."""


@dataclass(frozen=True)
class LibcosimResult:
    """Time histories of the libcosim run.

    Attributes
    ----------
    time_ns : ndarray of int64 (n + 1,)
        Communication points ``t0 + i h`` in nanoseconds, as libcosim counts them.
    time_s : ndarray (n + 1,)
    channels : dict of ndarray (n + 1,)
        The names of :class:`co_sim_examples.run_cosim.CoSimResult` (``catsim.pan1.contact_force`` ...).
    wall_time_s : float
        Initialisation and stepping (libcosim initialises in its first step).
    ssp : Path or None
        The SSP archive that was run (None: a temporary one, removed after the run).
    """

    time_ns: np.ndarray
    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    wall_time_s: float
    setup_time_s: float
    ssp: Path | None


def _real_samples(observer, slave: int, ref: int, n: int):
    """(values, step numbers, times in ns) of one Real variable, steps 0 .. n - 1, from a time-series observer."""
    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    values, steps, times = (c_double * n)(), (c_int64 * n)(), (c_int64 * n)()
    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples",
                        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t, c_double * n,
                                  c_int64 * n, c_int64 * n],
                        restype=c_int64)
    got = get(observer.ptr(), slave, ref, 0, n, values, steps, times)
    if got < 0:
        raise RuntimeError(f"libcosim: no samples of slave {slave} variable {ref}")
    return np.array(values[:got]), np.array(steps[:got], dtype=np.int64), np.array(times[:got], dtype=np.int64)


def run(scenario: str | Path | None = None, *, fmu_dir: str | Path = DIST, ssp: str | Path | None = None,
        speed_m_s: float | None = None, stop_time_s: float = 0.3, step_ns: int = STEP_NS,
        car_parameters: dict | None = None, aero_parameters: dict | None = None,
        log_level: str = "WARNING", release: bool = False) -> LibcosimResult:
    """Write the SSP of this coupling (unless ``ssp`` is given), run it under libcosim, return the time series.

    The arguments are those of :func:`co_sim_examples.run_cosim.run` (they go into the SSD's parameter sets);
    ``ssp``: run this archive instead (then ``scenario``, ``speed_m_s`` and the parameters are ignored).
    ``release``: destroy the libcosim execution (fmi2FreeInstance of the three FMUs) before returning. By
    default it is kept to the end of the process, like :meth:`co_sim_examples.host.fmu.Slave.free` (with
    pythonfmu 0.7.0, freeing an instance after an fmi2Fatal corrupts the heap).

    Notes
    -----
    Expected figures: the default case, ``run()`` (bundled EN 50318 line at 300 km/h, car body and tunnel,
    0.3 s: 300 steps of 1 ms), gives a contact force of mean 111.473 N, standard deviation 26.390 N, minimum
    44.184 N and maximum 210.143 N over its 301 samples (``python co_sim_examples/run_libcosim.py``,
    measured); its time series equal the fmpy master's to rtol 1e-9 (tests/test_cosim_second_master.py).
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel[log_level])
    step_ns = int(step_ns)
    if step_ns <= 0:
        raise ValueError("step_ns must be a positive number of nanoseconds")
    n_steps = round(stop_time_s * 1e9) // step_ns
    tmp = None
    if ssp is None:
        tmp = tempfile.TemporaryDirectory(prefix="catsim_ssp_")
        ssp = write_ssp(Path(tmp.name) / "cosim.ssp", fmu_dir, scenario, speed_m_s=speed_m_s,
                        car_parameters=car_parameters, aero_parameters=aero_parameters,
                        stop_time_s=n_steps * step_ns * 1e-9, step_s=step_ns * 1e-9)
    ssp = Path(ssp)
    try:
        t_setup = time.perf_counter()
        try:
            execution = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
        except AssertionError:  # libcosimpy asserts on an archive it cannot read
            raise RuntimeError(f"libcosim: cannot make an execution from {ssp} (not an SSP archive of this "
                               "coupling; python -m co_sim_examples.host.ssp writes one)") from None
        observer, where = _observe(execution, n_steps)
        setup = time.perf_counter() - t_setup
        t_loop = time.perf_counter()
        if not execution.step(n_steps):
            status = execution.status()
            raise RuntimeError(f"libcosim: simulation failed at t = {status.current_time} ns "
                               f"(error code {status.error_code}; the FMUs' reasons are in libcosim's log above)")
        wall = time.perf_counter() - t_loop
        time_ns, channels = _time_series(observer, where, n_steps)
        if not release:
            _KEPT.append((execution, observer))
    finally:
        if tmp is not None:
            tmp.cleanup()
    return LibcosimResult(time_ns, time_ns * 1e-9, channels, wall, setup, None if tmp else ssp)


def channels_of(variables: dict[str, dict]) -> dict[str, tuple[str, str]]:
    """The recorded Real channels of an execution whose slaves have ``variables`` (slave name -> {variable name:
    ...}): those of :func:`~co_sim_examples.host.coupling.coupling` for as many pantographs as the catenary has
    (``pan<k>.contact_force``), of the components there are."""
    n = max(1, pantographs_of(variables.get("catenary", {})))
    return {name: (comp, var) for name, (comp, var) in real_channels(coupling(n)[0]).items() if comp in variables}


def _observe(execution, n_steps: int):
    """A time-series observer of every channel, added to ``execution``; and channel -> (slave, reference)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {comp: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for comp, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 10)
    if not execution.add_observer(observer):
        raise RuntimeError("libcosim: could not add the time-series observer")
    where = {name: (index[comp], refs[comp][var]) for name, (comp, var) in channels_of(refs).items()}
    for name, (slave, ref) in where.items():
        if not observer.start_time_series(slave, ref, CosimVariableType.REAL):
            raise RuntimeError(f"libcosim: cannot observe {name}")
    return observer, where


def _time_series(observer, where: dict[str, tuple[int, int]], n_steps: int):
    """The times (ns) and every channel's samples of steps 0 .. ``n_steps``."""
    channels: dict[str, np.ndarray] = {}
    time_ns = np.zeros(0, dtype=np.int64)
    for name, (slave, ref) in where.items():
        values, steps, times = _real_samples(observer, slave, ref, n_steps + 1)
        if not np.array_equal(steps, np.arange(n_steps + 1)):
            raise RuntimeError(f"libcosim: {name} has samples of steps {steps[:3]} ... {steps[-3:]}, "
                               f"expected 0 .. {n_steps}")
        time_ns = times if not channels else time_ns
        channels[name] = values
    return time_ns, channels


def main(argv: list[str] | None = None) -> int:
    """``python co_sim_examples/run_libcosim.py [--scenario F] [--ssp A] [--stop-time S]``."""
    parser = argparse.ArgumentParser(description="catsim co-simulation with a car body and a tunnel (libcosim)")
    parser.add_argument("--scenario", help="scenario TOML (default: the one the catenary FMU was built from; the bundled EN 50318 line for a default build)")
    parser.add_argument("--ssp", help="run this SSP archive instead of writing one")
    parser.add_argument("--stop-time", type=stop_time_argument, default=0.3, help="simulated time (s)")
    args = parser.parse_args(argv)
    # before libcosim starts: it answers a missing archive or FMU with an assertion or a traceback
    if args.ssp is not None and not Path(args.ssp).is_file():
        parser.error(f"--ssp {args.ssp}: no such file")
    if args.scenario is not None and not Path(args.scenario).is_file():
        parser.error(f"--scenario {args.scenario}: no such file")
    missing = missing_fmus(DIST) if args.ssp is None else []
    if missing:
        parser.error(f"not found: {', '.join(missing)} (build the FMUs with build_fmu.py)")
    try:
        r = run(args.scenario, ssp=args.ssp, stop_time_s=args.stop_time)
    except (RuntimeError, ScenarioError) as err:  # libcosim or the loader refused the run: one line
        print(f"run_libcosim: error: {err}", file=sys.stderr)
        return 1
    print(f"{len(r.time_s) - 1} steps of {STEP_NS} ns in {r.wall_time_s:.1f} s (set-up {r.setup_time_s:.1f} s)")
    forces = [name for name in r.channels if name.startswith("catsim.pan") and name.endswith(".contact_force")]
    for name in forces:
        f = r.channels[name]
        which = f"{name.split('.')[1]} " if len(forces) > 1 else ""
        print(f"{which}contact force: mean {f.mean():.3f} N, std {f.std():.3f} N, min {f.min():.3f} N, "
              f"max {f.max():.3f} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
