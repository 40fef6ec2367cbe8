"""Every shipped scenario through the FMU: built for it, started with its values, stepped on its own grid.

The FMUs are built from the current sources and loaded in fresh interpreters (see tests/fmu_support.py), two at
a time; each runs 20 communication steps of its scenario's internal step.
"""

from __future__ import annotations

import multiprocessing
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from fmu_support import ROOT, build_fmus, in_fresh_process

SCENARIOS = sorted((ROOT / "catsim_core" / "scenarios").glob("*.toml"))
PARAMETERS = ("train_speed", "temperature_change", "cross_wind_speed", "static_uplift")
N_STEPS = 20


def _expected(path: Path) -> dict[str, float]:
    from catsim_core.scenario import load_scenario

    sc = load_scenario(path)
    return {"train_speed": sc.operation.speed_m_s, "temperature_change": sc.environment.temperature_change_K,
            "cross_wind_speed": sc.environment.cross_wind_speed_m_s,
            "static_uplift": sc.pantographs[0].static_uplift_N, "dt": sc.solver.time_step_s,
            "start_m": sc.operation.start_m}


def child_default_run(fmu, dt, n_steps, scenario=""):
    """Initialise with the start values (and ``scenario``, if given); the parameters as read back, and the
    position and contact force of pan1 over ``n_steps`` steps of ``dt``."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    s = Slave(fmu, "default")
    s.initialize(parameters={"scenario": scenario} if scenario else None)
    params = dict(zip(PARAMETERS, s.fmu.getReal(s.refs(PARAMETERS))))
    refs = s.refs(("pan1.position", "pan1.contact_force"))
    rows = [s.fmu.getReal(refs)]
    for k in range(n_steps):
        s.fmu.doStep(k * dt, dt)
        rows.append(s.fmu.getReal(refs))
    s.free()
    return params, np.array(rows)


@pytest.fixture(scope="module")
def built(tmp_path_factory, dist) -> dict[str, Path]:
    """CatenaryPantograph.fmu built for every shipped scenario, beside the example FMUs (which do not depend
    on the scenario) in one folder per scenario."""
    root = tmp_path_factory.mktemp("per_scenario")
    out = {}
    for p in SCENARIOS:
        fmu = build_fmus(root / p.stem, only="catenary", scenario=p) / "CatenaryPantograph.fmu"
        for name in ("CarBody.fmu", "TunnelAero.fmu"):
            shutil.copyfile(dist / name, fmu.parent / name)
        out[p.stem] = fmu
    return out


def test_start_values_are_the_scenarios(built):
    """The modelDescription's start values of the parameters are the values of the scenario built from (an FMU
    built from koyama2021_table1 starts at its 110 km/h, one from en50318_2002_plus30K at +30 K)."""
    from fmpy import read_model_description

    for path in SCENARIOS:
        md = read_model_description(str(built[path.stem]))
        starts = {v.name: float(v.start) for v in md.modelVariables if v.name in PARAMETERS}
        expected = _expected(path)
        for name in PARAMETERS:
            assert starts[name] == pytest.approx(expected[name], rel=1e-12, abs=1e-12), (path.stem, name)
        assert float(md.defaultExperiment.stepSize) == expected["dt"]


def test_every_shipped_scenario_runs_through_the_fmu(built):
    """Each FMU, initialised with its start values, runs its scenario: parameters read back as the scenario's,
    position start + v t on the scenario's grid, a finite, positive contact force."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx, max_tasks_per_child=1) as pool:
        futures = {p.stem: pool.submit(child_default_run, built[p.stem], _expected(p)["dt"], N_STEPS)
                   for p in SCENARIOS}
        results = {name: f.result(timeout=600) for name, f in futures.items()}
    for path in SCENARIOS:
        params, rows = results[path.stem]
        expected = _expected(path)
        for name in PARAMETERS:
            assert params[name] == pytest.approx(expected[name], rel=1e-12, abs=1e-12), (path.stem, name)
        t = np.arange(N_STEPS + 1) * expected["dt"]
        np.testing.assert_allclose(rows[:, 0], expected["start_m"] + expected["train_speed"] * t, rtol=0.0,
                                   atol=1e-9, err_msg=path.stem)
        assert np.all(np.isfinite(rows[:, 1])) and np.all(rows[:, 1] > 0.0), path.stem


def test_parameters_left_by_the_master_follow_the_scenario_it_points_to(built):
    """The EN 50318 FMU pointed at the +30 K scenario (a file that starts from another, base = ...): the master
    sets no parameter, so the temperature change is that file's +30 K, and so reads back."""
    plus30 = ROOT / "catsim_core" / "scenarios" / "en50318_2002_plus30K.toml"
    params, rows = in_fresh_process(child_default_run, built["en50318_2002"], 1e-3, 5, str(plus30))
    assert params["temperature_change"] == 30.0
    assert params["train_speed"] == pytest.approx(300 / 3.6, rel=1e-12)
    assert np.all(rows[:, 1] > 0.0)


def child_cosim(fmu_dir, scenario, stop_time_s):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import run

    r = run(scenario, fmu_dir=fmu_dir, stop_time_s=stop_time_s)
    return r.time_s, r.channels


def test_cosimulation_example_runs_every_shipped_scenario(built):
    """run_cosim.run (car body, tunnel, catenary) on every shipped scenario with the FMU built for it, the
    scenarios that start from another (base = ...) included: they read through catsim_core's loader, so the
    run follows the scenario's speed and start."""
    ctx = multiprocessing.get_context("spawn")
    stop = 0.05
    with ProcessPoolExecutor(2, mp_context=ctx, max_tasks_per_child=1) as pool:
        futures = {p.stem: pool.submit(child_cosim, built[p.stem].parent, p, stop) for p in SCENARIOS}
        results = {name: f.result(timeout=600) for name, f in futures.items()}
    for path in SCENARIOS:
        t, ch = results[path.stem]
        expected = _expected(path)
        np.testing.assert_allclose(ch["catsim.pan1.position"],
                                   expected["start_m"] + expected["train_speed"] * t + ch["car.pan_base.dx"],
                                   rtol=0.0, atol=1e-9, err_msg=path.stem)
        assert t[-1] == pytest.approx(stop) and np.all(ch["catsim.pan1.contact_force"] > 0.0), path.stem
        assert ch["aero.lift"][0] > 0.0 if expected["train_speed"] > 0 else True


def test_ssp_of_a_scenario_with_a_base_reads_its_values(tmp_path, dist):
    """The SSP writer reads the scenario through the loader too: the +30 K scenario (base = en50318_2002) gets
    its passage time and speed, and the car body its start position."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.ssp import write_ssp

    plus30 = ROOT / "catsim_core" / "scenarios" / "en50318_2002_plus30K.toml"
    ssp = write_ssp(tmp_path / "x.ssp", dist, plus30)
    import zipfile

    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert 'name="pantograph_start_position"' in ssd
    assert f'stopTime="{(570.0 - 30.0) / (300 / 3.6)!r}"' in ssd


def test_an_fmu_built_from_a_scenario_with_a_worn_wire_runs_it(tmp_path):
    """build_fmu --scenario of a file whose [line.worn_wire] names a CSV beside it (a catsim wear output): the
    staged scenario carries the residual heights, and the FMU's contact force over the worn stretch at the
    start equals a direct core run of that scenario, and differs from the new line's."""
    import warnings

    from catsim_core.scenario import load_scenario
    from catsim_core.simulation import simulate

    (tmp_path / "wear.csv").write_text("x_m,residual_height_mm\n0,13.2\n31,13.2\n33,12.2\n36,12.2\n38,13.2\n600,13.2\n")
    worn = tmp_path / "worn.toml"
    worn.write_text('base = "en50318_2002"\n[line.worn_wire]\nfile = "wear.csv"\n')
    fmu = build_fmus(tmp_path / "fmu", only="catenary", scenario=worn) / "CatenaryPantograph.fmu"
    n = 120  # 10 m at 300 km/h: over the worn stretch 33..36 m and its ramps
    _, rows = in_fresh_process(child_default_run, fmu, 1e-3, n)
    short = ["operation.end_m=50", "output.statistics_start_m=30", "output.statistics_end_m=50"]
    forces = []
    for path in (worn, ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            forces.append(simulate(load_scenario(path, overrides=short)).history.contact_force_N[: n + 1, 0])
    np.testing.assert_array_equal(rows[:, 1], forces[0])
    assert np.abs(forces[0] - forces[1]).max() > 1.0
