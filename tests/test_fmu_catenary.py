"""The built CatenaryPantograph FMU: clean model description, equal to a direct core run, robust to misuse.

Every test that loads the FMU does so in a fresh interpreter (multiprocessing "spawn", one task per
process): pythonfmu imports the FMU's packed sources into the host by module name, so a process that had
imported catsim_core already would test the development tree instead of what ships. This module imports
neither catsim_core nor fmpy at module level, because the spawned children import it.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmu_support import ROOT, build_fmus, in_fresh_process, short_scenario_text, two_pantograph_scenario_text

OUTPUTS = ("pan1.contact_force", "pan1.contact_height", "pan1.panhead_height", "pan1.gap", "pan1.position",
           "pan1.base_force.z")

EN_LINE = "EN_50318_2002_reference_catenary"  # FMI name part of the bundled line "EN 50318:2002 reference catenary"


# ------------------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    """CatenaryPantograph.fmu built from the current sources by ``build_fmu.py`` in its own process."""
    return build_fmus(tmp_path_factory.mktemp("dist"), only="catenary") / "CatenaryPantograph.fmu"


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(short_scenario_text())
    return path


@pytest.fixture(scope="module")
def two_pantographs(tmp_path_factory) -> tuple[Path, Path]:
    """CatenaryPantograph.fmu built for the EN 50318 line with a trailing pantograph 200 m behind, and that
    scenario."""
    folder = tmp_path_factory.mktemp("two")
    scenario = folder / "two_pantographs.toml"
    scenario.write_text(two_pantograph_scenario_text(200.0))
    return build_fmus(folder / "dist", only="catenary", scenario=scenario) / "CatenaryPantograph.fmu", scenario


def _slave(fmu, name, **kw):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    return Slave(fmu, name, **kw)


def _run(slave, times, inputs=None):
    """Step through communication points ``times`` (t_0 .. t_N), returning the outputs at each."""
    refs = slave.refs(OUTPUTS)
    rows = [slave.fmu.getReal(refs)]
    for t, t_next in itertools.pairwise(times):
        if inputs is not None:
            slave.set(inputs)
        slave.fmu.doStep(t, t_next - t)
        rows.append(slave.fmu.getReal(refs))
    return np.array(rows)


def child_run(fmu, scenario, times, parameters, inputs):
    """One run; also reports where catsim_core was imported from."""
    s = _slave(fmu, "run")
    s.initialize(parameters={"scenario": str(scenario), **parameters}, inputs=inputs)
    out = _run(s, times, inputs)
    in_contact = s.fmu.getBoolean([s.vr["pan1.in_contact"]])[0]
    s.free()
    return out, in_contact, sys.modules["catsim_core"].__file__


def child_step_sizes(fmu, scenario, schedules, inputs):
    """The same case under several communication-step schedules, one instance after the other."""
    results = []
    for k, times in enumerate(schedules):
        s = _slave(fmu, f"h{k}")
        s.initialize(parameters={"scenario": str(scenario)}, inputs=inputs)
        results.append(_run(s, times, inputs))
        s.free()
    return results


def child_state(fmu, scenario):
    """Save, run, restore, run; serialise into a second instance; reset and run again."""
    h = 1e-3
    s = _slave(fmu, "a")
    s.initialize(parameters={"scenario": str(scenario)}, inputs={"pan1.aero_lift": 8.0})
    first = _run(s, [i * h for i in range(51)])
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    run1 = _run(s, [(50 + i) * h for i in range(101)], {"pan1.base.dz": 1e-3})
    s.fmu.setFMUstate(state)
    run2 = _run(s, [(50 + i) * h for i in range(101)], {"pan1.base.dz": 1e-3})
    s.fmu.freeFMUstate(state)
    b = _slave(fmu, "b", unzip_dir=s.unzip_dir)
    b.initialize(parameters={"scenario": str(scenario)})
    restored = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(restored)
    run3 = _run(b, [(50 + i) * h for i in range(101)], {"pan1.base.dz": 1e-3})
    b.free()
    s.fmu.reset()
    s.initialize(parameters={"scenario": str(scenario)}, inputs={"pan1.aero_lift": 8.0})
    again = _run(s, [i * h for i in range(51)])
    s.free()
    return first, run1, run2, run3, again


def child_two_instances(fmu, scenario):
    """Two instances with different uplift stepped alternately, and the first one alone."""
    times = [i * 1e-3 for i in range(121)]
    a = _slave(fmu, "a")
    b = _slave(fmu, "b", unzip_dir=a.unzip_dir)
    a.initialize(parameters={"scenario": str(scenario)})
    b.initialize(parameters={"scenario": str(scenario), "static_uplift": 160.0}, inputs={"pan1.aero_lift": 20.0})
    refs = a.refs(OUTPUTS)
    out_a, out_b = [a.fmu.getReal(refs)], [b.fmu.getReal(refs)]
    for t0, t1 in itertools.pairwise(times):
        a.fmu.doStep(t0, t1 - t0)
        b.fmu.doStep(t0, t1 - t0)
        out_a.append(a.fmu.getReal(refs))
        out_b.append(b.fmu.getReal(refs))
    b.free()
    solo = _slave(fmu, "solo", unzip_dir=a.unzip_dir)
    solo.initialize(parameters={"scenario": str(scenario)})
    out_solo = _run(solo, times)
    solo.free()
    a.free()
    return np.array(out_a), np.array(out_b), out_solo


def child_simulate_twice(fmu, scenario):
    """``fmpy.simulate_fmu`` twice in one host, as a parameter loop does: each run extracts the FMU and deletes the
    folder afterwards. Forces of each run and where catsim_core came from after it."""
    from fmpy import simulate_fmu

    runs = []
    for static_uplift in (120.0, 120.0, 140.0):
        r = simulate_fmu(str(fmu), stop_time=0.005, output_interval=1e-3, output=["pan1.contact_force"],
                         start_values={"scenario": str(scenario), "static_uplift": static_uplift})
        runs.append((r["pan1.contact_force"].copy(), sys.modules["catsim_core"].__file__))
    return runs


def child_misuse(fmu, scenario):
    """Statuses and log lines of calls an FMU must refuse."""
    from co_sim_examples.host.fmu import FMICallException  # noqa: F401 (after _slave put ROOT on sys.path)

    def status(call, *args):
        try:
            call(*args)
            return 0
        except Exception as err:  # noqa: BLE001
            return getattr(err, "status", -1)

    report = {}
    s = _slave(fmu, "early")
    report["step_before_init"] = status(s.fmu.doStep, 0.0, 1e-3)
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"scenario": str(scenario)})
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    report["negative_step"] = status(s.fmu.doStep, 0.0, -1e-3)
    report["log_negative"] = s.messages()
    s.free()

    s = _slave(fmu, "gap", unzip_dir=None)
    s.initialize(parameters={"scenario": str(scenario)})
    s.fmu.doStep(0.0, 1e-3)
    report["non_contiguous"] = status(s.fmu.doStep, 0.005, 1e-3)
    report["after_refusal"] = status(s.fmu.doStep, 1e-3, 1e-3)
    report["log_non_contiguous"] = s.messages()
    s.free()

    s = _slave(fmu, "nan")
    s.initialize(parameters={"scenario": str(scenario)})
    s.fmu.doStep(0.0, 1e-3)
    s.set({"pan1.aero_lift": math.nan})
    report["nan_input"] = status(s.fmu.doStep, 1e-3, 1e-3)
    report["log_nan"] = s.messages()
    s.free()

    s = _slave(fmu, "fixed")
    s.initialize(parameters={"scenario": str(scenario)})
    s.set({"train_speed": 50.0})
    report["log_fixed"] = s.messages()
    report["speed_after"] = s.fmu.getReal([s.vr["train_speed"]])[0]
    s.free()

    s = _slave(fmu, "badpath")
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"scenario": str(Path(scenario).parent / "no such 100% file.toml")})
    s.fmu.enterInitializationMode()
    report["bad_path"] = status(s.fmu.exitInitializationMode)
    report["step_after_bad_path"] = status(s.fmu.doStep, 0.0, 1e-3)
    report["log_bad_path"] = s.messages()
    s.free(release=True)  # fmi2FreeInstance of a failed instance: safe, since nothing was raised
    return report


def child_off_the_line(fmu, scenario):
    """A run past the end of the modelled line (4 spans of 60 m) gets fmi2Discard."""
    s = _slave(fmu, "off")
    s.initialize(parameters={"scenario": str(scenario)})
    try:
        s.fmu.doStep(0.0, 3.0)  # 30 m + 250 m > 240 m
        st = 0
    except Exception as err:  # noqa: BLE001
        st = err.status
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    last = s.fmu.getRealStatus(fmi2LastSuccessfulTime)
    msg = s.messages()
    s.free()
    return st, last, msg


def child_per_line(fmu, scenario, n):
    """n steps of 1 ms: the totals and the per-OCL outputs of pan1, and its horn flag, at each point."""
    names = ("pan1.contact_force", f"pan1.{EN_LINE}.contact_force", "pan1.contact_height",
             f"pan1.{EN_LINE}.contact_height")
    s = _slave(fmu, "lines")
    s.initialize(parameters={"scenario": str(scenario)}, inputs={"pan1.aero_lift": 10.0})
    refs, horn = s.refs(names), [s.vr["pan1.horn_contact"]]
    rows, horns = [s.fmu.getReal(refs)], [s.fmu.getBoolean(horn)[0]]
    for k in range(n):
        s.fmu.doStep(k * 1e-3, 1e-3)
        rows.append(s.fmu.getReal(refs))
        horns.append(s.fmu.getBoolean(horn)[0])
    s.free()
    return np.array(rows), horns


TWO_PAN = ("pan1.contact_force", "pan1.position", "pan2.contact_force", "pan2.position", "pan2.base_force.z",
           f"pan2.{EN_LINE}.contact_force", f"pan2.{EN_LINE}.contact_height", "pan2.panhead_height")


def child_two_pantographs(fmu, scenario, n, pan2_inputs):
    """The two-pantograph FMU, n steps of 1 ms, without and with inputs on pan2 (two instances)."""
    runs = []
    for k, inputs in enumerate(({}, pan2_inputs)):
        s = _slave(fmu, f"two{k}")
        s.initialize(parameters={"scenario": str(scenario)}, inputs=inputs)
        refs = s.refs(TWO_PAN)
        rows = [s.fmu.getReal(refs)]
        for i in range(n):
            s.set(inputs)
            s.fmu.doStep(i * 1e-3, 1e-3)
            rows.append(s.fmu.getReal(refs))
        runs.append(np.array(rows))
        s.fmu.terminate()
    return runs


def _exit_init_and_step(s) -> tuple:
    """The statuses of fmi2ExitInitializationMode and of a first 1 ms step (0: OK, else the FMI status)."""
    statuses = []
    for call, args in ((s.fmu.exitInitializationMode, ()), (s.fmu.doStep, (0.0, 1e-3))):
        try:
            call(*args)
            statuses.append(0)
        except Exception as err:  # noqa: BLE001
            statuses.append(getattr(err, "status", -1))
    return tuple(statuses)


def child_mismatch(fmu, scenario):
    """Status of fmi2ExitInitializationMode with a scenario that does not fit the build, and the log."""
    s = _slave(fmu, "mismatch")
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"scenario": str(scenario)})
    s.fmu.enterInitializationMode()
    statuses = _exit_init_and_step(s)
    logs = list(s.logs)
    s.free(release=True)
    return statuses, logs


def child_warm_line(fmu, scenario):
    """Log of an initialisation whose static state warns (a line with fixed ends, 30 K warmer)."""
    s = _slave(fmu, "warm")
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"scenario": str(scenario), "temperature_change": 30.0})
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    logs = list(s.logs)
    s.free()
    return logs


# ------------------------------------------------------------------------------------------------ tests
def test_validate_reports_no_problems(fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []


def test_model_description_is_honest(fmu):
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    assert re.fullmatch(r"\{[0-9a-f-]{36}\}", md.guid)
    assert md.generationDateAndTime is None
    reals = [v for v in md.modelVariables if v.type == "Real"]
    assert all(v.unit for v in reals), [v.name for v in reals if not v.unit]
    de = md.defaultExperiment
    # (end_m - start_m) / V of the bundled line at 300 km/h
    assert float(de.stopTime) == pytest.approx((570.0 - 30.0) / (300.0 / 3.6), rel=1e-12)
    assert float(de.stepSize) == 1e-3
    deps = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.outputs}
    assert deps["pan1.contact_force"] == []
    assert deps["pan1.position"] == ["pan1.base.dx"]
    assert deps["pan1.base_force.z"] == ["pan1.aero_lift", "pan1.base.dz", "pan1.base.vz"]


def test_variables_follow_the_layout_and_keep_their_references(fmu, two_pantographs):
    """The single-pantograph variables keep their value references 0..19; the per-OCL outputs and the horn
    flag come after them, then pan2's variables."""
    from fmpy import read_model_description

    single = ["scenario", "train_speed", "temperature_change", "cross_wind_speed", "static_uplift"]
    single += [f"pan1.{b}" for b in ("base.dx", "base.dy", "base.dz", "base.vz", "base.roll", "base.pitch",
                                     "base.yaw", "aero_lift")]
    totals = ["contact_force", "in_contact", "contact_height", "panhead_height", "gap", "position", "base_force.z"]
    single += [f"pan1.{t}" for t in totals]
    per_line = [f"{EN_LINE}.contact_force", f"{EN_LINE}.contact_height", "horn_contact"]
    md = read_model_description(str(fmu))
    assert [(v.valueReference, v.name) for v in md.modelVariables] == list(enumerate(
        single + [f"pan1.{x}" for x in per_line] + ["solver_threads"]))
    threads = md.modelVariables[-1]
    assert (threads.type, threads.causality, threads.variability, threads.start) == ("Integer", "parameter",
                                                                                     "fixed", "1")
    assert (threads.min, threads.max) == ("1", "2")
    two = read_model_description(str(two_pantographs[0]))
    names = [v.name for v in two.modelVariables]
    assert names[:23] == single + [f"pan1.{x}" for x in per_line]
    pan2_inputs = [f"pan2.{x.split('.', 1)[1]}" for x in single[5:13]]
    assert names[23:] == (pan2_inputs + [f"pan2.{t}" for t in totals] + [f"pan2.{x}" for x in per_line]
                          + ["solver_threads"])
    horn = next(v for v in two.modelVariables if v.name == "pan2.horn_contact")
    assert (horn.type, horn.causality, horn.variability) == ("Boolean", "output", "discrete")
    deps = {o.variable.name: sorted(d.name for d in o.dependencies) for o in two.outputs}
    assert deps["pan2.position"] == ["pan2.base.dx"]
    assert deps["pan2.base_force.z"] == ["pan2.aero_lift", "pan2.base.dz", "pan2.base.vz"]


def test_two_pantograph_build_validates(two_pantographs):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(two_pantographs[0])) == []


def test_rebuild_is_identical(fmu, tmp_path):
    subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--only", "catenary", "--dest", str(tmp_path)],
                   check=True, cwd=ROOT, capture_output=True)
    assert (tmp_path / fmu.name).read_bytes() == fmu.read_bytes()


def test_equals_direct_core_run(fmu, scenario):
    """Zero base motion: the FMU's outputs at every 1 ms communication point equal the core's run."""
    from catsim_core.scenario import load_scenario
    from catsim_core.simulation import simulate

    n = 300
    out, in_contact, core_file = in_fresh_process(child_run, fmu, scenario, [i * 1e-3 for i in range(n + 1)], {}, {})
    assert "resources" in core_file and str(ROOT) not in core_file  # the FMU ran its own packed catsim_core
    # the values the FMU's default parameters stand for (catsim_catenary_pantograph_fmu.scenario_values)
    overrides = ["operation.speed_km_h=300.0", "environment.temperature_change_K=0.0",
                 "environment.cross_wind_speed_m_s=0.0"]
    sc = load_scenario(scenario, overrides=overrides + [
        f"operation.end_m={30.0 + 83.34 * n * 1e-3}", "output.statistics_start_m=31", "output.statistics_end_m=50"])
    hist = simulate(sc).history
    core = {"pan1.contact_force": hist.contact_force_N[:, 0], "pan1.contact_height": hist.contact_point_m[:, 0, 2],
            "pan1.panhead_height": hist.panhead_height_m[:, 0], "pan1.gap": hist.gap_m[:, 0],
            "pan1.position": hist.position_m[:, 0]}
    for k, name in enumerate(OUTPUTS[:5]):
        np.testing.assert_allclose(out[:, k], core[name][: n + 1], rtol=1e-9, atol=0.0, err_msg=name)
    assert in_contact == bool(hist.in_contact[n, 0])
    # base force in the static state: the static uplift (pantograph.py)
    assert out[0, 5] == pytest.approx(120.0, rel=1e-12)


def test_two_solver_threads_give_the_one_thread_run(fmu, scenario):
    """``solver_threads = 2`` (an Integer parameter): the two halves of the factor on two threads, the contact
    force of one thread within 1e-9 of its peak; a value outside 1..2 is refused with a log line."""
    times = [i * 1e-3 for i in range(201)]
    one, _, _ = in_fresh_process(child_run, fmu, scenario, times, {}, {})
    two, _, _ = in_fresh_process(child_run, fmu, scenario, times, {"solver_threads": 2}, {})
    np.testing.assert_allclose(two[:, 0], one[:, 0], rtol=0.0, atol=1e-9 * np.abs(one[:, 0]).max())
    read, logs = in_fresh_process(child_threads_refused, fmu, scenario)
    assert read == 1
    assert any("solver_threads = 3" in m and "outside its range" in m for m in logs)


def child_threads_refused(fmu, scenario):
    s = _slave(fmu, "threads")
    s.initialize(parameters={"scenario": str(scenario), "solver_threads": 3})
    read = s.fmu.getInteger([s.vr["solver_threads"]])[0]
    s.free()
    return read, [m for _status, _category, m in s.logs]


def _schedules(end_s: float) -> dict[str, list[float]]:
    """Communication points: fixed steps of 0.5, 1, 2 and 5 ms and a varying step, from 0 to ``end_s``."""
    out = {f"{h * 1e3:g} ms": [k * h for k in range(round(end_s / h) + 1)] for h in (0.5e-3, 1e-3, 2e-3, 5e-3)}
    ticks = [0]  # in 0.1 ms, so that the points are t0 + k * 0.1 ms, not sums of rounded steps
    for h in [3, 17, 10, 25, 7, 50, 8] * 40:
        if (ticks[-1] + h) * 1e-4 > end_s + 1e-12:
            break
        ticks.append(ticks[-1] + h)
    out["varying"] = [k * 1e-4 for k in ticks]
    return out


def child_schedules(fmu, scenarios, schedules, inputs):
    """Every scenario (by internal step) under every schedule: position and contact force at each point."""
    results = {}
    for dt_name, scenario in scenarios.items():
        for name, times in schedules.items():
            s = _slave(fmu, f"{dt_name}-{name}")
            s.initialize(parameters={"scenario": str(scenario)}, inputs=inputs)
            out = _run(s, times, inputs)
            results[dt_name, name] = out[:, [OUTPUTS.index("pan1.position"), OUTPUTS.index("pan1.contact_force")]]
            s.free()
    return results


def child_start_times(fmu, scenario, starts, steps):
    """Per start time t0: ``steps`` communication steps of 1 ms, t = t0 + k h as a master forms it, the outputs
    at each point; then a step that starts 50 ms after the last one ended, and its status."""
    results = {}
    for t0 in starts:
        s = _slave(fmu, f"t0-{t0:g}")
        s.initialize(start_time=t0, parameters={"scenario": str(scenario)})
        out = _run(s, [t0 + k * 1e-3 for k in range(steps + 1)])
        try:
            s.fmu.doStep(t0 + (steps + 50) * 1e-3, 1e-3)
            gap = 0, ""
        except Exception as err:  # noqa: BLE001
            gap = err.status, s.messages()
        results[t0] = (out, gap)
        s.free()
    return results


def test_a_large_start_time_keeps_the_grid_and_refuses_a_gap(fmu, scenario):
    """t0 = 1e8 s (a clock in seconds since some epoch): before, t + h - t0 rounded below the grid point at 8 of
    30 points (the force of the step before), and a step 50 ms after the previous one's end was taken as
    continuing it (a relative tolerance of 1e-9 s per second is 0.1 s there). Now the force is t0 = 0's at every
    point, bit for bit, the position to the rounding of t - t0 (1.5e-8 s at 1e8 s, times 83.3 m/s), and the gap
    is refused."""
    starts = (0.0, 1e6, 1e8)
    results = in_fresh_process(child_start_times, fmu, scenario, starts, 30)
    force, position = OUTPUTS.index("pan1.contact_force"), OUTPUTS.index("pan1.position")
    reference = results[0.0][0]
    for t0 in starts:
        out, gap = results[t0]
        np.testing.assert_array_equal(out[:, force], reference[:, force])
        np.testing.assert_allclose(out[:, position], reference[:, position], rtol=0.0,
                                   atol=4 * math.ulp(t0) * 300.0 / 3.6 + 1e-12)
        assert gap[0] == 2 and "does not continue the previous step" in gap[1], (t0, gap)  # refused: fmi2Discard


INTERNAL_STEPS_S = (0.5e-3, 1e-3, 2e-3)


def test_model_time_follows_the_master_at_every_step_size(fmu, tmp_path):
    """Internal steps 0.5, 1, 2 ms under communication steps 0.5, 1, 2, 5 ms and a varying one: the position is
    start + v t at every communication point; the contact force is the direct core run's at the last internal
    point at or before it (equal where the two grids coincide)."""
    from catsim_core.scenario import load_scenario
    from catsim_core.simulation import simulate
    from catsim_core.solver.state import PantographInputs

    end, v, start = 0.1, 300.0 / 3.6, 30.0
    scenarios = {}
    for dt in INTERNAL_STEPS_S:
        path = tmp_path / f"dt{dt * 1e3:g}ms.toml"
        path.write_text(short_scenario_text(time_step_s=dt))
        scenarios[f"{dt * 1e3:g} ms"] = path
    schedules = _schedules(end)
    inputs = {"pan1.aero_lift": 15.0, "pan1.base.dz": 2e-3}
    results = in_fresh_process(child_schedules, fmu, scenarios, schedules, inputs)
    held = PantographInputs(lift_N=15.0, base_dz_m=2e-3)
    for dt, (dt_name, path) in zip(INTERNAL_STEPS_S, scenarios.items()):
        n_end = round(end / dt) + 1
        sc = load_scenario(path, overrides=[f"operation.end_m={start + v * n_end * dt!r}",
                                            "output.statistics_start_m=31", "output.statistics_end_m=35"])
        assert sc.solver.time_step_s == dt
        direct = simulate(sc, inputs=lambda n, p=held: [p]).history.contact_force_N[:, 0]
        for name, times in schedules.items():
            out, t = results[dt_name, name], np.asarray(times)
            np.testing.assert_allclose(out[:, 0], start + v * t, rtol=0.0, atol=1e-9, err_msg=f"{dt_name}, {name}")
            n = np.floor(t / dt + 1e-6).astype(int)
            on_grid = np.abs(t / dt - np.round(t / dt)) < 1e-6
            assert on_grid.sum() >= 4, (dt_name, name)
            np.testing.assert_allclose(out[on_grid, 1], direct[n[on_grid]], rtol=0.0, atol=1e-9,
                                       err_msg=f"{dt_name}, {name}")
            # between grid points: the outputs of the last internal step at or before the point (held)
            np.testing.assert_array_equal(out[:, 1], direct[n])


@pytest.fixture(scope="module")
def fmu_2ms(tmp_path_factory) -> Path:
    """CatenaryPantograph.fmu built from the short line with a 2 ms internal step."""
    folder = tmp_path_factory.mktemp("dt2ms")
    path = folder / "short_2ms.toml"
    path.write_text(short_scenario_text(time_step_s=2e-3))
    return build_fmus(folder / "dist", only="catenary", scenario=path) / "CatenaryPantograph.fmu"


def child_default_run(fmu, times):
    s = _slave(fmu, "default")
    s.initialize()
    out = _run(s, times)
    s.free()
    return out


def test_fmu_built_with_2ms_step_keeps_time(fmu_2ms):
    """The case of the report: built from a 2 ms scenario and stepped at 2 ms, the pantograph has run
    v t = 4.17 m at 300 km/h after 0.05 s (it ran 8.33 m when the facade counted 1 ms steps)."""
    times = [k * 2e-3 for k in range(26)]
    out = in_fresh_process(child_default_run, fmu_2ms, times)
    np.testing.assert_allclose(out[:, OUTPUTS.index("pan1.position")], 30.0 + 300 / 3.6 * np.asarray(times),
                               rtol=0.0, atol=1e-9)


def test_state_rollback_is_bit_identical(fmu, scenario):
    first, run1, run2, run3, again = in_fresh_process(child_state, fmu, scenario)
    np.testing.assert_array_equal(run1, run2)  # fmi2GetFMUstate / fmi2SetFMUstate
    np.testing.assert_array_equal(run1, run3)  # serialised into another instance
    np.testing.assert_array_equal(first, again)  # fmi2Reset and a new initialisation
    assert not np.array_equal(run1[1:], run1[:-1])  # the run did move


def test_two_instances_are_independent(fmu, scenario):
    out_a, out_b, solo = in_fresh_process(child_two_instances, fmu, scenario)
    np.testing.assert_array_equal(out_a, solo)
    assert out_b[0, 0] == pytest.approx(160.0)  # static contact force = the overriding static uplift
    assert out_a[0, 0] == pytest.approx(120.0)


def test_a_second_run_after_the_first_extraction_is_deleted_builds_its_model(fmu, tmp_path):
    # before: the second simulate_fmu found catsim_core's modules of the deleted first extraction in sys.modules
    # and failed to read the package's data (FileNotFoundError ... resources/catsim_core/scenarios): a scenario
    # that starts from a shipped one reads it there
    scenario = tmp_path / "from_shipped.toml"
    scenario.write_text('base = "en50318_2002"\n[operation]\nstart_m = 230.0\nend_m = 300.0\n'
                        '[output]\nstatistics_start_m = 240.0\nstatistics_end_m = 290.0\n')
    (first, file1), (second, file2), (third, file3) = in_fresh_process(child_simulate_twice, fmu, scenario)
    assert first[0] == pytest.approx(120.0) and third[0] == pytest.approx(140.0)  # the static contact force
    np.testing.assert_array_equal(first, second)
    assert len({file1, file2, file3}) == 3  # each run imported the core from its own extraction
    assert all("resources" in Path(f).parts for f in (file1, file2, file3))


def test_misuse_is_refused_not_crashing(fmu, scenario):
    r = in_fresh_process(child_misuse, fmu, scenario)
    assert r["step_before_init"] == 2
    assert r["negative_step"] == 2 and "must be positive" in r["log_negative"]
    assert r["non_contiguous"] == 2 and "does not continue" in r["log_non_contiguous"]
    assert r["after_refusal"] == 2
    assert r["nan_input"] == 2 and "pan1.aero_lift = nan" in r["log_nan"]
    assert "train_speed is fixed" in r["log_fixed"] and r["speed_after"] == pytest.approx(300 / 3.6)
    # pythonfmu could only report a failed initialisation as fmi2Fatal, which ruins the heap on the
    # fmi2FreeInstance that follows: the FMU answers with an fmi2Error log line and refuses every step
    assert r["bad_path"] == 0 and r["step_after_bad_path"] == 2
    assert "initialisation failed: scenario file not found" in r["log_bad_path"]
    assert "no such 100% file.toml" in r["log_bad_path"]
    assert "fmi2DoStep refused: initialisation failed" in r["log_bad_path"]


def test_running_off_the_line_is_discarded(fmu, scenario):
    status, last, msg = in_fresh_process(child_off_the_line, fmu, scenario)
    assert status == 2
    assert "has left the modelled line" in msg
    assert last == 0.0  # pythonfmu reports the step start as the last successful time


def test_per_line_outputs_equal_the_totals_on_one_line(fmu, scenario):
    """One OCL, strips only: the OCL's contact force is the total at every step (the same sum), the horn flag
    stays false."""
    out, horns = in_fresh_process(child_per_line, fmu, scenario, 200)
    np.testing.assert_array_equal(out[:, 1], out[:, 0])
    assert np.ptp(out[:, 0]) > 1.0  # the force moved
    # the contact point height of the line is the total's where the strip touches the wire
    np.testing.assert_allclose(out[:, 3], out[:, 2], rtol=0.0, atol=1e-9)
    assert not any(horns)


def test_trailing_pantograph_has_its_own_inputs_and_outputs(two_pantographs):
    """pan2 runs 200 m behind pan1 at the static uplift; a 30 N lift on pan2 raises pan2's force by about
    30 N on average. pan1 feels it only through the implicit solution of the whole line (no wave of the
    contact wire, about 120 m/s, travels 200 m in 0.2 s): by a small fraction of pan2's change."""
    fmu, scenario = two_pantographs
    lift = 30.0
    plain, lifted = in_fresh_process(child_two_pantographs, fmu, scenario, 200,
                                     {"pan2.aero_lift": lift, "pan2.base.dx": 0.25})
    c = {name: k for k, name in enumerate(TWO_PAN)}
    np.testing.assert_allclose(plain[:, c["pan1.position"]] - plain[:, c["pan2.position"]], 200.0, rtol=1e-12)
    assert plain[0, c["pan2.contact_force"]] == pytest.approx(120.0, rel=1e-9)  # static uplift
    assert plain[0, c["pan2.base_force.z"]] == pytest.approx(120.0, rel=1e-9)
    assert np.ptp(plain[:, c["pan2.contact_force"]]) > 1.0  # pan2 moves along the line and its force varies
    np.testing.assert_array_equal(plain[:, c[f"pan2.{EN_LINE}.contact_force"]], plain[:, c["pan2.contact_force"]])
    assert np.all(np.isfinite(plain[:, c[f"pan2.{EN_LINE}.contact_height"]]))
    # the inputs of pan2 reach pan2
    np.testing.assert_array_equal(lifted[:, c["pan1.position"]], plain[:, c["pan1.position"]])
    pan1_change = np.abs(lifted[:, c["pan1.contact_force"]] - plain[:, c["pan1.contact_force"]]).max()
    pan2_change = np.abs(lifted[:, c["pan2.contact_force"]] - plain[:, c["pan2.contact_force"]]).max()
    assert pan2_change > lift and pan1_change < 0.02 * pan2_change
    np.testing.assert_allclose(lifted[:, c["pan2.position"]] - plain[:, c["pan2.position"]], 0.25, rtol=1e-9)
    gain = lifted[100:, c["pan2.contact_force"]].mean() - plain[100:, c["pan2.contact_force"]].mean()
    assert 0.3 * lift < gain < 2.0 * lift
    assert lifted[0, c["pan2.base_force.z"]] == pytest.approx(120.0 + lift, rel=1e-9)


def test_scenario_that_does_not_fit_the_build_is_refused(fmu, two_pantographs, scenario, tmp_path):
    """Another pantograph count or another OCL name than the build's: initialisation fails with a log line of
    status fmi2Error naming the difference, and the steps are refused."""
    status, logs = in_fresh_process(child_mismatch, two_pantographs[0], scenario)
    assert status == (0, 2)
    errors = [m for st, _c, m in logs if st == 3]
    assert any("has 1 pantograph instead of 2" in m and "build_fmu.py --scenario" in m for m in errors), logs
    assert not any("Traceback" in m for m in errors)

    renamed = tmp_path / "renamed.toml"
    renamed.write_text(Path(scenario).read_text().replace('name = "EN 50318:2002 reference catenary"',
                                                          'name = "100% other line"'))
    status, logs = in_fresh_process(child_mismatch, fmu, renamed)
    assert status == (0, 2)
    errors = [m for st, _c, m in logs if st == 3]
    assert any("OCLs ('100% other line') instead of ('EN 50318:2002 reference catenary')" in m
               for m in errors), logs


def child_parameter_refused(fmu, speed_m_s):
    """Status of fmi2ExitInitializationMode with the packed scenario and ``train_speed`` set, and the log."""
    s = _slave(fmu, "speed")
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"train_speed": speed_m_s})
    s.fmu.enterInitializationMode()
    statuses = _exit_init_and_step(s)
    logs = list(s.logs)
    s.free(release=True)
    return statuses, logs


def test_a_parameter_the_loader_refuses_is_named_as_the_master_set_it(fmu):
    """train_speed = 138.9 m/s (500 km/h, above the contact wire's wave speed): the log line named
    ``operation.speed_km_h = 500.0 km/h`` in ``[in /tmp/.../resources/catsim_default_scenario.toml]``, a key and a
    file the master never wrote; it now names the parameter in its unit and the key it sets."""
    status, logs = in_fresh_process(child_parameter_refused, fmu, 500.0 / 3.6)
    assert status[1] == 2, (status, logs)
    errors = [m for st, _c, m in logs if st >= 2]
    assert any("parameter train_speed = 138.889 m/s (it sets the scenario's operation.speed_km_h): "
               "operation.speed_km_h = 500" in m for m in errors), errors
    assert not any("catsim_default_scenario.toml" in m for m in errors), errors


def test_static_state_warnings_reach_the_host_logger(fmu, scenario):
    """30 K warmer between fixed ends: the static tension drops and 300 km/h comes above 70 % of the wave
    speed; the FMU says so in an fmi2Warning log line (status 1) and initialises."""
    logs = in_fresh_process(child_warm_line, fmu, scenario)
    warned = [m for st, _c, m in logs if st == 1]
    assert any("wave speed of the contact wire" in m and "static tension" in m for m in warned), logs


# ------------------------------------------------------------------------------------------------ misuse, part 2
def child_value_references(fmu, scenario):
    """Unknown references, an output set, a Real read as Boolean: statuses, returned values and the log."""
    from fmpy.fmi2 import fmi2Fatal  # noqa: F401 (fmpy raises FMICallException with .status on errors)

    def call(f, *args):
        try:
            return 0, f(*args)
        except Exception as err:  # noqa: BLE001
            return getattr(err, "status", -1), None

    s = _slave(fmu, "refs")
    s.initialize(parameters={"scenario": str(scenario)})
    force = s.vr["pan1.contact_force"]
    r = {"get_unknown": call(s.fmu.getReal, [999]),
         "set_output": call(s.fmu.setReal, [force], [5.0]),
         "set_unknown": call(s.fmu.setReal, [999], [1.0]),
         "bool_of_real": call(s.fmu.getBoolean, [force]),
         "string_unknown": call(s.fmu.setString, [12345], ["x"]),
         "step_after": call(s.fmu.doStep, 0.0, 1e-3),
         "force_after": s.fmu.getReal([force])[0],
         "errors": [m for st, _c, m in s.logs if st == 3]}
    s.free()
    clean = _slave(fmu, "clean")  # the same first step on an instance that saw no misuse
    clean.initialize(parameters={"scenario": str(scenario)})
    clean.fmu.doStep(0.0, 1e-3)
    r["force_clean"] = clean.fmu.getReal([clean.vr["pan1.contact_force"]])[0]
    clean.free()
    return r


def test_bad_value_references_are_logged_and_the_instance_stays_usable(fmu, scenario):
    """pythonfmu 0.7.0 answers a Python exception with fmi2Fatal and leaves the instance unusable: the FMU answers
    instead with an fmi2Error log line naming the reference (the call itself returns fmi2OK: pythonfmu lets
    Python give no other status there) and stays usable."""
    r = in_fresh_process(child_value_references, fmu, scenario)
    assert r["get_unknown"][0] == 0 and math.isnan(r["get_unknown"][1][0])
    assert r["set_output"][0] == 0 and r["set_unknown"][0] == 0
    assert r["bool_of_real"] == (0, [False])
    assert r["step_after"][0] == 0 and r["force_after"] == pytest.approx(r["force_clean"], rel=1e-12)
    assert 100.0 < r["force_after"] < 160.0  # the static 120 N and the start of the passage
    errors = "\n".join(r["errors"])
    assert "fmi2GetReal: value reference 999 is no variable of this FMU" in errors
    assert "value reference 6 is the Real output 'pan1.contact_force': an output cannot be set" in errors \
        or "'pan1.contact_force': an output cannot be set" in errors
    assert "fmi2SetString: value reference 12345 is no variable" in errors
    assert "Traceback" not in errors and "KeyError" not in errors


def child_states_refused(fmu, scenario, marker):
    """A pickle that would create ``marker``, a truncated state and another FMU's state are all refused."""
    import pickle

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    s = _slave(fmu, "states")
    s.initialize(parameters={"scenario": str(scenario)})
    s.fmu.doStep(0.0, 1e-3)
    good = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    before = s.fmu.getReal([s.vr["pan1.contact_force"]])[0]
    statuses = {}
    header_end = good.index(b"}", 30)
    forged_guid = good.replace(b'"guid":{"m"', b'"guid":{"m"')  # unchanged: the guid is a plain string below
    text = bytes(good)
    guid_at = text.index(b'"guid":"') + 8
    forged_guid = text[:guid_at] + b"0" + text[guid_at + 1:]
    for name, blob in (("pickle", pickle.dumps(Evil())), ("truncated", good[: len(good) // 2]),
                       ("garbage", b"\x00" * 64), ("other guid", forged_guid), ("header", good[:header_end])):
        state = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(state)
        statuses[name] = s.fmu.getReal([s.vr["pan1.contact_force"]])[0]
    step = s.fmu.doStep(1e-3, 1e-3)  # still where it was: the next step continues from 1 ms
    errors = [m for st, _c, m in s.logs if st == 3]
    s.free()
    return before, statuses, step, errors


def test_state_files_are_data_not_code(fmu, scenario, tmp_path):
    """fmi2DeSerializeFMUstate reads a JSON header and raw arrays, never pickle: a crafted pickle runs nothing and
    is refused with an fmi2Error log line when set; so are truncated bytes and a state of another FMU (GUID)."""
    marker = tmp_path / "pickle-ran"
    before, statuses, step, errors = in_fresh_process(child_states_refused, fmu, scenario, marker)
    assert not marker.exists()
    assert all(v == before for v in statuses.values()), statuses
    assert step is None  # fmpy returns None on fmi2OK
    text = "\n".join(errors)
    assert "not a catsim FMU state" in text
    assert "truncated" in text or "announces" in text
    assert "GUID" in text
    assert len([m for m in errors if m.startswith("fmi2SetFMUstate")]) == 5


def child_crafted_states(fmu, scenario):
    """States of this FMU whose arrays have the right types but whose contents do not fit the model, each set,
    then the outputs and train_speed read; then a step on from 1 ms against the same step from the good state."""
    s = _slave(fmu, "crafted")
    s.initialize(parameters={"scenario": str(scenario)})
    s.fmu.doStep(0.0, 1e-3)
    import catsim_fmi_common as common  # the FMU's own module, on the path since its instantiation

    good = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    refs, speed_ref = s.refs(OUTPUTS), [s.vr["train_speed"]]
    before, speed = s.fmu.getReal(refs), s.fmu.getReal(speed_ref)[0]
    s.fmu.doStep(1e-3, 1e-3)
    expected_next = s.fmu.getReal(refs)
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(good))

    def pair_field(k, value):
        def change(st):
            pairs = st["model"]["stepper_state"]["pairs"]
            key = next(iter(pairs))
            fields = list(pairs[key])
            fields[k] = value
            pairs[key] = tuple(fields)
        return change

    def not_finite(st):
        saved = st["model"]["stepper_state"]
        saved["u"] = saved["u"].copy()
        saved["u"][5] = math.nan

    def short_array_and_speed(st):
        st["values"]["train_speed"] = 50.0
        st["model"]["stepper_state"]["v"] = st["model"]["stepper_state"]["v"][:-1]

    def scenario_gone(st):
        st["values"]["scenario"] = "/no/such/scenario.toml"

    results = {}
    for name, change in (("element", pair_field(4, 10**12)), ("s", pair_field(5, 2.0)), ("u", not_finite),
                         ("short", short_array_and_speed), ("scenario", scenario_gone)):
        st = common.state_from_bytes(good)
        change(st)
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(common.state_to_bytes(st)))
        results[name] = (s.fmu.getReal(refs), s.fmu.getReal(speed_ref)[0])
    step = s.fmu.doStep(1e-3, 1e-3)  # still where it was: the next step continues from 1 ms
    after = s.fmu.getReal(refs)
    errors = [m for level, _c, m in s.logs if level == 3]
    # a pair out of contact with a force of -2e-14 N is one the solver leaves (the crossing's side line): taken
    st = common.state_from_bytes(good)
    pair_field(2, -2.1e-14)(st)
    pair_field(0, False)(st)
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(common.state_to_bytes(st)))
    taken = len([m for level, _c, m in s.logs if level == 3]) == len(errors)
    s.free()
    return before, speed, results, step, after, expected_next, errors, taken


def test_a_state_that_does_not_fit_the_model_is_refused_and_the_instance_left_as_it_was(fmu, scenario):
    """A state file is data from outside: a contact pair on element 10**12 (before, the host ended with a
    segmentation fault at the next fmi2GetReal, the compiled kernels reading far outside the wires), a position
    on an element outside 0..1, a NaN displacement, an array one short together with another train speed, a
    scenario file gone since: each is refused with an fmi2Error line naming what does not fit, and the
    instance keeps its parameters (train_speed read 50 after the short array before), its model and its state:
    the next step gives the same numbers as from the good state."""
    before, speed, results, step, after, expected_next, errors, taken = in_fresh_process(child_crafted_states,
                                                                                        fmu, scenario)
    assert taken  # the round-off force of a pair out of contact (-2e-14 N) is no reason to refuse a state
    assert results == dict.fromkeys(results, (before, speed))
    assert step is None  # fmpy returns None on fmi2OK
    assert after == expected_next
    text = "\n".join(errors)
    assert len([m for m in errors if m.startswith("fmi2SetFMUstate refused")]) == 5, text
    assert errors[0].count("the instance is left as it was") == 1
    assert "element = 1000000000000: an integer from 0 to" in text
    assert "s = 2.0: a finite number in [-1e-09, 1.000000001] is needed" in text
    assert "saved u is not finite" in text
    assert "saved v: ndarray of shape" in text
    assert "/no/such/scenario.toml" in text


def child_input_out_of_range(fmu, scenario):
    s = _slave(fmu, "range")
    s.initialize(parameters={"scenario": str(scenario)})
    s.fmu.doStep(0.0, 1e-3)
    s.set({"pan1.base.dz": 1e6})
    try:
        s.fmu.doStep(1e-3, 1e-3)
        status = 0
    except Exception as err:  # noqa: BLE001
        status = err.status
    msg = s.messages()
    s.free()
    return status, msg


def test_input_outside_its_declared_range_is_refused(fmu, scenario):
    """A base displacement of 1e6 m (a unit or an absolute position given as a displacement) is refused with
    fmi2Discard and the input's name, value and declared range; the modelDescription declares the range."""
    from fmpy import read_model_description

    status, msg = in_fresh_process(child_input_out_of_range, fmu, scenario)
    assert status == 2
    assert "input pan1.base.dz = 1000000.0 m is outside its range [-1.0, 1.0] m" in msg
    dz = next(v for v in read_model_description(str(fmu)).modelVariables if v.name == "pan1.base.dz")
    assert (float(dz.min), float(dz.max)) == (-1.0, 1.0)


def child_input_out_of_range_at_init(fmu, scenario, name, value):
    """Status of fmi2ExitInitializationMode and of a step with input ``name`` set in initialisation mode."""
    s = _slave(fmu, "init_range")
    s.fmu.setupExperiment(startTime=0.0)
    s.set({"scenario": str(scenario)})
    s.fmu.enterInitializationMode()
    s.set({name: value})
    statuses = _exit_init_and_step(s)
    msg = s.messages()
    s.free(release=True)
    return statuses, msg


@pytest.mark.parametrize(("name", "value", "text"), [
    ("pan1.aero_lift", 1e6, "input pan1.aero_lift = 1000000.0 N is outside its range [-1000.0, 1000.0] N"),
    ("pan1.base.roll", 1.5, "input pan1.base.roll = 1.5 rad is outside its range"),
])
def test_an_input_out_of_range_in_initialisation_fails_it_by_name(fmu, scenario, name, value, text):
    """Inputs set in initialisation mode make the initial state: a lift of 1e6 N went into pan1.base_force.z
    unchecked, a roll of 1.5 rad failed initialisation as a dewirement. Both now fail it as a step's input does,
    naming the input, its value and range; the steps are refused with the same reason."""
    status, msg = in_fresh_process(child_input_out_of_range_at_init, fmu, scenario, name, value)
    assert status == (0, 2), (status, msg)
    assert f"initialisation failed: {text}" in msg and "fmi2ExitInitializationMode refused" in msg, msg
    assert "Dewirement" not in msg


def child_null_string(fmu):
    """fmi2SetString of the scenario with a NULL string, then the scenario parameter's value and the log."""
    import ctypes

    s = _slave(fmu, "null")
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.fmi2SetString(s.fmu.component, (ctypes.c_uint * 1)(s.vr["scenario"]), 1, (ctypes.c_char_p * 1)(None))
    value = s.fmu.getString([s.vr["scenario"]])[0]
    msg = s.messages()
    s.free(release=True)
    return value, msg


def test_a_null_string_is_refused_not_read_as_none(fmu):
    """A NULL fmi2String for ``scenario`` became the text 'None' ('scenario file not found: None' at
    initialisation); it is refused with an error log line and the parameter keeps its value."""
    value, msg = in_fresh_process(child_null_string, fmu)
    assert value in (b"", "") and "fmi2SetString: scenario = NULL: an FMI 2.0 string is never NULL" in msg, msg


def child_discard_keeps_last_outputs(fmu, scenario):
    """A 5 ms step that runs off the line in its middle: outputs before and after the discarded step."""
    s = _slave(fmu, "keep")
    s.initialize(parameters={"scenario": str(scenario), "train_speed": 100.0})
    refs = s.refs(OUTPUTS)
    t, h = 0.0, 5e-3
    while True:
        before = s.fmu.getReal(refs)
        try:
            s.fmu.doStep(t, h)
        except Exception as err:  # noqa: BLE001
            status = err.status
            break
        t += h
    after = s.fmu.getReal(refs)
    msg = s.messages()
    s.free()
    return status, t, before, after, msg


def test_discarded_step_leaves_the_outputs_of_the_last_successful_time(fmu, scenario):
    """Internal steps done before the failing one are undone: the outputs after fmi2Discard are those of the
    step's start, and the message names the pantograph's position and the time."""
    status, _t, before, after, msg = in_fresh_process(child_discard_keeps_last_outputs, fmu, scenario)
    assert status == 2
    assert after == before
    # on the way, once: past operation.end_m (200 m) the line's last span and its fixed end follow, where the
    # force rises to kilonewtons before the pantograph leaves the line
    assert msg.count("the leading pantograph has run past the scenario's operation.end_m = 200 m") == 1, msg
    assert re.search(r"step to t = [\d.]+ s discarded: pantograph 1 at 2\d\d\.\d\d m, t = [\d.]+ s has no contact "
                     r"wire over its panhead: it has left the modelled lines", msg), msg


def child_past_the_end_after_rollback(fmu, scenario):
    """Run to 1.6 s (190 m), save the state, run past 200 m, roll back, run past again."""
    s = _slave(fmu, "rollback_end")
    s.initialize(parameters={"scenario": str(scenario), "train_speed": 100.0})
    t, h = 0.0, 5e-3
    for _ in range(320):
        s.fmu.doStep(t, h)
        t += h
    saved, t_saved = s.fmu.getFMUstate(), t
    for _ in range(30):  # to 1.75 s: 205 m
        s.fmu.doStep(t, h)
        t += h
    before = s.messages().count("has run past")
    s.fmu.setFMUstate(saved)
    t = t_saved
    for _ in range(30):
        s.fmu.doStep(t, h)
        t += h
    after = s.messages().count("has run past")
    # a fresh instance given a state already past the end warns at its next step, once
    data = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    fresh = _slave(fmu, "fresh_past_end")
    fresh.initialize(parameters={"scenario": str(scenario), "train_speed": 100.0})
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(data))
    for _ in range(2):
        fresh.fmu.doStep(t, h)
        t += h
    fresh_count = fresh.messages().count("has run past")
    s.free()
    fresh.free()
    return before, after, fresh_count


def test_a_rollback_before_the_end_warns_again_past_it(fmu, scenario):
    """The past-the-end warning's flag follows the state: rolled back to before operation.end_m (200 m, start
    30 m at 100 m/s: 1.7 s), a master hears it again when the run passes it a second time; an instance that
    never warned, given a state past it, warns at its next step."""
    assert in_fresh_process(child_past_the_end_after_rollback, fmu, scenario) == (1, 2, 1)


def child_standing_train(fmu, scenario):
    s = _slave(fmu, "standing")
    s.initialize(parameters={"scenario": str(scenario), "train_speed": 0.0})
    out = _run(s, [k * 1e-3 for k in range(201)])
    s.free()
    return out


def test_standing_train_presses_its_static_uplift(fmu, scenario):
    """train_speed = 0: a standing train with its pantograph raised; the contact force is the static uplift
    (120 N, the EN 50318 pantograph has no lift at rest) and the pantograph stays at its start position."""
    out = in_fresh_process(child_standing_train, fmu, scenario)
    force = out[:, OUTPUTS.index("pan1.contact_force")]
    assert force[0] == pytest.approx(120.0, rel=1e-9)
    # the static state is solved to an out-of-balance force of 1e-4 N (solver/statics.py); what is left rings on in the
    # line's lightly damped modes (0.018 N at most over 2 s, measured)
    np.testing.assert_allclose(force, 120.0, rtol=0.0, atol=5 * 1e-2)
    np.testing.assert_array_equal(out[:, OUTPUTS.index("pan1.position")], 30.0)


FREE_AFTER_FAILED_INIT = """
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description({fmu!r})
vr = {{v.name: v.valueReference for v in md.modelVariables}}
s = FMU2Slave(guid=md.guid, unzipDirectory=extract({fmu!r}), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="x")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.setString([vr["scenario"]], ["/no/such/file.toml"])
s.enterInitializationMode()
s.exitInitializationMode()
s.freeInstance()
import gc
gc.collect()
print("done", flush=True)
"""


def test_free_after_a_failed_initialisation_leaves_the_heap_intact(fmu, tmp_path):
    """A plain fmpy master frees an instance whose initialisation failed (a bad scenario path), under
    PYTHONMALLOC=debug. Raised as fmi2Fatal, the failure made pythonfmu release the instance's objects, and
    fmi2FreeInstance released them again: a segmentation fault in the next garbage collection."""
    script = tmp_path / "free.py"
    script.write_text(FREE_AFTER_FAILED_INIT.format(fmu=str(fmu)))
    env = {**os.environ, "PYTHONMALLOC": "debug"}
    run = subprocess.run([sys.executable, "-X", "faulthandler", str(script)], check=False, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "done", run.stderr[-2000:]


def child_dewirement(fmu, scenario):
    s = _slave(fmu, "dewired")
    s.initialize(parameters={"scenario": str(scenario)})
    status, k = 0, 0
    while status == 0 and k < 2000:
        try:
            s.fmu.doStep(k * 1e-3, 1e-3)
        except Exception as err:  # noqa: BLE001
            status = err.status
        k += 1
    msg = s.messages()
    s.free()
    return status, msg


def test_dewirement_is_discarded_with_its_cause(fmu, tmp_path):
    """A stagger (0.45 m) beyond the collector's half width (0.4 m): the step where the wire slips off the strip
    is discarded, the log names the pantograph, position, time and the wire's lateral offset."""
    path = tmp_path / "wide.toml"
    text = re.sub(r"(?m)^stagger_m\s*=.*$", "stagger_m = 0.45", short_scenario_text())
    path.write_text(re.sub(r"(?m)^collector_width_m\s*=.*$", "collector_width_m = 0.8", text))
    status, msg = in_fresh_process(child_dewirement, fmu, path)
    assert status == 2
    assert re.search(r"discarded: pantograph 1 at \d+\.\d\d m, t = [\d.]+ s: the contact wire of OCL .+ is "
                     r"[-+]0\.4\d{3} m from the panhead's centre.*dewirement", msg), msg


def test_build_reports_scenario_warnings_as_one_line_each(tmp_path):
    """A scenario that warns (350 km/h: 80 % of the contact wire's wave speed) builds, with the warning as one
    'build_fmu: warning:' line, not Python's warning with its source line."""
    path = tmp_path / "fast.toml"
    path.write_text(re.sub(r"(?m)^speed_km_h\s*=.*$", "speed_km_h = 350.0", short_scenario_text()))
    run = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--only", "catenary", "--dest",
                          str(tmp_path / "dist"), "--scenario", str(path)], cwd=ROOT, capture_output=True, text=True,
                         check=False)
    assert run.returncode == 0, run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines and all(line.startswith("build_fmu: warning: ") for line in lines), run.stderr
    assert any("wave speed" in line for line in lines)


NAMES = ["EN 50318:2002 reference catenary", "in-2", "2nd", "::", "_a_", "ü line", "x.y"]


def child_line_identifiers(root):
    sys.path.insert(0, str(Path(root) / "fmu_src"))
    import catsim_catenary_pantograph_fmu as fmu_module

    return [fmu_module.line_identifier(n) for n in NAMES]


def test_the_fmus_line_names_follow_the_cores_result_names():
    """The FMU writes the core's rule out (it imports catsim_core late): the same identifier for every name."""
    from catsim_core.scenario import load_scenario_table

    keys = []
    for name in NAMES:
        scenario = load_scenario_table({"base": "en50318_2002", "line": {"name": name}}, ROOT / "catsim_core" / "x.toml")
        keys.append(scenario.main_line.key)
    assert in_fresh_process(child_line_identifiers, str(ROOT)) == keys == [
        "EN_50318_2002_reference_catenary", "in_2", "ocl_2nd", "line", "a", "line", "x_y"]


def test_the_log_categories_say_what_logall_shows(fmu):
    """pythonfmu files a warning, a discard and an error under their own status's category and only the other
    messages under logAll, so a master enabling logAll alone saw no warning or error; its description said
    'Log all messages.'. The modelDescription now says what each category holds."""
    import zipfile
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    described = {c.get("name"): c.get("description") for c in root.iterfind("LogCategories/Category")}
    assert set(described) == {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"}
    assert described["logAll"].startswith("Log the information messages (fmi2OK status)")
