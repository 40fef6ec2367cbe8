"""The co-simulation examples: CarBody and TunnelAero FMUs and the fmpy master coupling them to catsim.

Each run is in a fresh interpreter (see tests/test_fmu_catenary.py for why) and short (0.3 s simulated).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmu_support import ROOT, in_fresh_process

SPEED = 300.0 / 3.6


def child_cosim(dist, scenario, out_dir, aero_parameters):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import run

    r = run(scenario, fmu_dir=dist, stop_time_s=0.3, out_dir=out_dir, aero_parameters=aero_parameters)
    return r.time_s, r.channels, None if r.statistics is None else r.statistics.as_dict(), \
        {k: str(v) for k, v in r.files.items()}


def test_validate_example_fmus(dist):
    from fmpy.validation import validate_fmu

    for name in ("CarBody.fmu", "TunnelAero.fmu"):
        assert validate_fmu(str(dist / name)) == [], name


def test_three_fmu_cosimulation(dist, scenario, tmp_path):
    """Car body, tunnel (entered at 40 m) and catenary coupled at 1 ms."""
    aero = {"tunnel_start": 40.0, "tunnel_end": 150.0, "tunnel_factor": 1.5, "time_constant": 0.15,
            "lift_coefficient": 2.5e-3}
    t, ch, stats, files = in_fresh_process(child_cosim, dist, scenario, tmp_path, aero)
    assert np.allclose(np.diff(t), 1e-3) and t[-1] == pytest.approx(0.3)
    assert Path(files["csv"]).is_file()
    # the car body starts at rest (fade-in) and then moves the base by millimetres
    dz = ch["car.pan_base.dz"]
    assert dz[0] == 0.0 and 1e-5 < np.abs(dz).max() < 0.02
    # vz is the time derivative of dz (trapezoidal rule of the Newmark step)
    np.testing.assert_allclose(np.diff(dz), 0.5e-3 * (ch["car.pan_base.vz"][1:] + ch["car.pan_base.vz"][:-1]),
                               atol=1e-12)
    # lift: c V^2 in open air, then the first-order rise towards 1.5 c V^2 after the portal at 40 m
    lift, x = ch["aero.lift"], ch["catsim.pan1.position"]
    open_air = 2.5e-3 * SPEED**2
    assert lift[0] == pytest.approx(open_air, rel=1e-12)
    entry = int(np.argmax(x >= 40.0))  # the tunnel sees the position of the step start (held input)
    k = np.arange(len(t)) - entry
    expected = np.where(k <= 0, open_air, 1.5 * open_air - 0.5 * open_air * np.exp(-np.maximum(k, 0) * 1e-3 / 0.15))
    np.testing.assert_allclose(lift, expected, rtol=1e-9)
    # the pantograph stays on the wire, pressed by static uplift plus lift on average
    force = ch["catsim.pan1.contact_force"]
    assert ch["catsim.pan1.in_contact"].all() and 60.0 < force.mean() < 220.0
    assert stats is not None and 60.0 < stats["mean_N"] < 220.0 and stats["n_samples"] > 100


def test_benchmark_prints_both_runs_and_the_overhead_per_step(dist, scenario, capsys):
    """``run_cosim.py --benchmark``: both wall times, and the overhead as the difference per step."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import benchmark, main

    b = benchmark(scenario, fmu_dir=dist, stop_time_s=0.05)
    assert b["steps"] == b["direct_steps"] == 50 and b["cosim_wall_s"] > 0 and b["direct_wall_s"] > 0
    per_step_s = b["cosim_wall_s"] / 50 - b["direct_wall_s"] / 50
    assert b["overhead_us_per_step"] == pytest.approx(1e6 * per_step_s)
    assert b["overhead_percent"] == pytest.approx(100 * per_step_s / (b["direct_wall_s"] / 50))
    assert b["ratio"] == pytest.approx(b["cosim_wall_s"] / b["direct_wall_s"])
    cpu_per_step_s = b["cosim_cpu_s"] / 50 - b["direct_cpu_s"] / 50
    assert b["cosim_cpu_s"] > 0 and b["cpu_overhead_us_per_step"] == pytest.approx(1e6 * cpu_per_step_s)
    assert main(["--benchmark", "--scenario", str(scenario), "--fmu-dir", str(dist), "--stop-time", "0.02"]) == 0
    out = capsys.readouterr().out
    assert "three-FMU co-simulation:" in out and "direct catsim_core run:" in out
    assert re.search(r"co-simulation overhead: +[-+]\d+\.\d\d % \([-+]\d+\.\d us per communication step\); "
                     r"processor time [-+]\d+\.\d\d % \([-+]\d+\.\d us\)", out)


def test_the_catenary_only_benchmark_times_the_fmu_alone_against_a_run_without_inputs(dist, scenario, capsys):
    """``--benchmark --catenary-only``: CatenaryPantograph under the same master without the example FMUs."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import _cosim_wall_time, main

    # in a fresh interpreter: the FMU must load its own packed catsim_core, not this process's
    wall, cpu, steps, inputs = in_fresh_process(_cosim_wall_time, scenario, dist, 0.02, False)
    assert steps == 20 and wall > 0 and cpu > 0
    assert inputs == {}  # no car body, no tunnel: nothing to replay, the direct run keeps its zero inputs
    assert main(["--benchmark", "--catenary-only", "--scenario", str(scenario), "--fmu-dir", str(dist),
                 "--stop-time", "0.02"]) == 0
    out = capsys.readouterr().out
    assert "CatenaryPantograph FMU alone:" in out and "direct catsim_core run:" in out
    assert "three-FMU" not in out
    with pytest.raises(SystemExit) as err:
        main(["--catenary-only"])
    assert err.value.code == 2
    assert "--catenary-only is an option of --benchmark" in capsys.readouterr().err


def test_the_fmu_overhead_in_turns_times_both_in_one_process(dist, scenario, capsys):
    """``--benchmark --in-turns``: the FMU alone and the core in rounds taking turns, the ratio of the fastest."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import main, overhead_in_turns

    o = overhead_in_turns(scenario, fmu_dir=dist, steps=5, rounds=4)
    assert o["steps"] == 5 and o["rounds"] == 4 and o["fmu_us_per_step"] > 0 and o["core_us_per_step"] > 0
    assert o["overhead_percent"] == pytest.approx(100 * (o["fmu_us_per_step"] / o["core_us_per_step"] - 1))
    lo, hi = o["overhead_percent_range"]
    assert lo <= o["overhead_percent_median"] <= hi
    with pytest.raises(SystemExit):
        main(["--in-turns"])
    assert "--in-turns is an option of --benchmark" in capsys.readouterr().err
    for other in (["--catenary-only"], ["--repeat", "3"], ["--stop-time", "1"]):
        with pytest.raises(SystemExit):
            main(["--benchmark", "--in-turns", *other])
        assert f"--in-turns does not take {other[0]}" in capsys.readouterr().err
    with pytest.raises(ValueError, match="rounds \\* steps = 20000 steps is more than the passage's"):
        overhead_in_turns(scenario, fmu_dir=dist, steps=1000, rounds=20)


def test_benchmark_rounds_take_turns_and_give_the_median_overhead(dist, scenario, monkeypatch, capsys):
    """``--repeat 3``: the rounds swap the order of the two runs, and each round's own overhead gives the
    median and the range (here from fake timings, so the figures are known)."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples import run_cosim

    order, cosim_s, direct_s = [], iter([1.10, 1.30, 1.00]), iter([1.00, 1.00, 0.80])

    class _Done:
        def __init__(self, value):
            self.value = value

        def result(self):
            return self.value

    class _Pool:
        def __init__(self, *args, **kwargs):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, *args):
            order.append(fn.__name__)
            if fn is run_cosim._cosim_wall_time:
                return _Done((next(cosim_s), 0.5, 100, {}))
            return _Done((next(direct_s), 0.5, 100))

    monkeypatch.setattr("concurrent.futures.ProcessPoolExecutor", _Pool)
    b = run_cosim.benchmark(scenario, fmu_dir=dist, repeat=3)
    assert order == ["_cosim_wall_time", "_direct_wall_time", "_direct_wall_time", "_cosim_wall_time",
                     "_cosim_wall_time", "_direct_wall_time"]
    rounds = [100 * (1.10 / 1.00 - 1), 100 * (1.30 / 1.00 - 1), 100 * (1.00 / 0.80 - 1)]  # +10, +30, +25 %
    assert b["overhead_percent_median"] == pytest.approx(sorted(rounds)[1])
    assert b["overhead_percent_range"] == pytest.approx([min(rounds), max(rounds)])
    assert b["overhead_percent"] == pytest.approx(100 * (1.00 / 0.80 - 1))  # the shortest of each: 1.00, 0.80
    run_cosim._print_benchmark(b, 3)
    assert "median +25.00 % over 3 rounds (range +10.00 to +30.00 %" in capsys.readouterr().out


def child_loaded_binaries(dist):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    s = Slave(dist / "TunnelAero.fmu", "aero")
    s.initialize()
    return sys.modules["catsim_pythonfmu_defects"].loaded_pythonfmu_binaries()  # the FMU's own packed copy


def test_pythonfmu_binaries_are_found_for_the_exit_release(dist):
    """catsim_pythonfmu_defects finds the pythonfmu library an FMU brought into the process."""
    paths = in_fresh_process(child_loaded_binaries, dist)
    assert [Path(p).name for p in paths] == ["TunnelAero.so"]


# an outside master, with nothing of catsim's: fmpy's own calls only
EXIT_SCRIPT = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description({fmu!r})
s = FMU2Slave(guid=md.guid, unzipDirectory=extract({fmu!r}), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="x")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
for i in range(3):
    s.doStep(i * 1e-3, 1e-3)
if {free!r}:
    s.terminate()
    s.freeInstance()
print("done", flush=True)
"""


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
@pytest.mark.parametrize("free", [True, False], ids=["freed", "exit-without-free"])
def test_exit_with_a_pythonfmu_fmu_touches_no_freed_memory(dist, tmp_path, free):
    """Normal interpreter exit of a plain fmpy master, with and without fmi2FreeInstance: pythonfmu 0.7.0's
    library destructor would write into the freed control block of its state (valgrind: invalid read in
    finalizePythonInterpreter, at _dl_fini; the host's 'corrupted double-linked list' abort); the FMU itself
    registers the release that resets it in time."""
    script = tmp_path / "exit.py"
    script.write_text(EXIT_SCRIPT.format(fmu=str(dist / "TunnelAero.fmu"), free=free))
    log = tmp_path / "valgrind.log"
    env = {**os.environ, "PYTHONMALLOC": "malloc"}
    run = subprocess.run(["valgrind", f"--log-file={log}", sys.executable, str(script)], check=False, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and run.stdout.strip() == "done", run.stderr[-2000:]
    text = log.read_text()
    assert "ERROR SUMMARY" in text and "finalizePythonInterpreter" not in text


def test_direct_run_with_the_replayed_inputs_computes_what_the_fmu_computed(dist, scenario, tmp_path):
    """The benchmark's direct run: the car body's base motion and the tunnel's lift as the core's inputs."""
    from catsim_core.scenario import load_scenario
    from catsim_core.simulation import simulate

    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import replay_inputs

    aero = {"tunnel_start": 40.0, "tunnel_end": 150.0, "tunnel_factor": 1.5, "time_constant": 0.15,
            "lift_coefficient": 2.5e-3}
    t, ch, _stats, _files = in_fresh_process(child_cosim, dist, scenario, tmp_path, aero)
    n = len(t) - 1
    overrides = ["operation.speed_km_h=300.0", f"operation.end_m={30.0 + SPEED * n * 1e-3 + 1e-6}",
                 "output.statistics_start_m=31", "output.statistics_end_m=50"]
    inputs = {k: v for k, v in ch.items() if k.startswith(("car.", "aero."))}
    hist = simulate(load_scenario(scenario, overrides=overrides), inputs=replay_inputs(inputs)).history
    assert np.abs(ch["car.pan_base.dz"]).max() > 1e-5  # the base really moved
    for fmu_name, core in (("pan1.contact_force", hist.contact_force_N[:, 0]),
                           ("pan1.panhead_height", hist.panhead_height_m[:, 0]),
                           ("pan1.contact_height", hist.contact_point_m[:, 0, 2]), ("pan1.gap", hist.gap_m[:, 0])):
        np.testing.assert_allclose(ch[f"catsim.{fmu_name}"], core[: n + 1], rtol=1e-9, atol=1e-12, err_msg=fmu_name)


def test_cosimulation_sweep_over_speed_on_dask_workers(dist, scenario, tmp_path):
    """Two speeds, each a three-FMU co-simulation on its own worker of a LocalCluster: each runs at its speed
    (the pantograph's distance is v t), and the files list both."""
    pytest.importorskip("dask.distributed")
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim_sweep import sweep, write

    stop = 0.1
    results = sweep([200.0, 250.0], fmu_dir=dist, scenario=scenario, stop_time_s=stop, workers=2)
    assert [r["speed_km_h"] for r in results] == [200.0, 250.0]
    for r in results:
        assert "error" not in r, r
        assert r["steps"] == 100
        assert r["end_position_m"] == pytest.approx(30.0 + r["speed_km_h"] / 3.6 * stop, abs=1e-3)  # + base dx
    files = write(results, tmp_path)
    assert len((tmp_path / "cosim_sweep.csv").read_text().splitlines()) == 3 and files[0].is_file()


def child_default_figures(dist):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import run

    r = run(fmu_dir=dist)
    return len(r.time_s) - 1, r.statistics.as_dict()


@pytest.mark.slow
def test_default_cosimulation_gives_the_figures_run_states(dist):
    """The figures of run_cosim.run's docstring (``python co_sim_examples/run_cosim.py``): the EN 50318 line
    at 300 km/h with the car body and the tunnel, the whole passage (about 30 s)."""
    steps, s = in_fresh_process(child_default_figures, dist)
    assert steps == 6480 and s["n_samples"] == 1440
    for key, value in (("mean_N", 137.685), ("std_N", 34.3503), ("stat_max_N", 240.736), ("stat_min_N", 34.6343),
                       ("max_N", 228.173), ("min_N", 61.2888)):
        assert s[key] == pytest.approx(value, rel=5e-6), key  # the six digits printed
    assert s["contact_loss_percent"] == 0.0


def child_state_round_trip(fmu, parameters, inputs, n_before, n_after):
    """Outputs of ``n_after`` steps run twice from the state saved after ``n_before`` steps: once on, once
    after fmi2SetFMUstate, and once more in a second instance given the serialised state."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    s = Slave(fmu, "a")
    s.initialize(parameters=parameters)
    outputs = [v.name for v in s.model_description.modelVariables if v.causality == "output"]
    refs, h = s.refs(outputs), 1e-3

    def steps(slave, first, n):
        rows = []
        for i in range(first, first + n):
            slave.set(inputs(i))
            slave.fmu.doStep(i * h, h)
            rows.append(slave.fmu.getReal(refs))
        return rows

    steps(s, 0, n_before)
    state = s.fmu.getFMUstate()
    serialised = s.fmu.serializeFMUstate(state)
    on = steps(s, n_before, n_after)
    s.fmu.setFMUstate(state)
    again = steps(s, n_before, n_after)
    b = Slave(fmu, "b", unzip_dir=s.unzip_dir)
    b.initialize(parameters=parameters)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(serialised))
    other = steps(b, n_before, n_after)
    return on, again, other


def _no_inputs(_i):
    return {}


def _position(i):
    return {"position": 30.0 + SPEED * i * 1e-3}


@pytest.mark.parametrize("name, parameters, inputs", [
    ("CarBody.fmu", {"fade_in_length": 2.0, "vertical_amplitude": 5e-3}, _no_inputs),
    ("TunnelAero.fmu", {"tunnel_start": 40.0, "tunnel_end": 60.0}, _position),
], ids=["CarBody", "TunnelAero"])
def test_example_fmus_restore_a_saved_state_bit_identically(dist, name, parameters, inputs):
    """Save after 300 steps (the car body in the middle of a block of states computed ahead), run 400:
    the same 400 after fmi2SetFMUstate, and in another instance given the serialised state."""
    on, again, other = in_fresh_process(child_state_round_trip, dist / name, parameters, inputs, 300, 400)
    assert on == again == other
    assert len({tuple(r) for r in on}) > 100  # the outputs change over those steps


def child_car_body_at_zero(fmu, names):
    """CarBody with each of ``names`` set to 0 (its declared, exclusive minimum), one instance after the other:
    the log lines of each, and the bounce output after 10 steps."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    results = {}
    for name in names:
        s = Slave(fmu, name)
        s.initialize(parameters={name: 0.0})
        for i in range(10):
            s.fmu.doStep(i * 1e-3, 1e-3)
        results[name] = (s.messages(), s.fmu.getReal(s.refs(["pan_base.dz"]))[0], s.fmu.getReal(s.refs([name]))[0])
    return results


def test_car_body_parameters_that_divide_refuse_zero_by_name(dist):
    """A mass, an inertia, a spring, a lever or a wavelength of 0 sits on the declared minimum (FMI 2 declares
    min inclusive) but divides: before, initialisation failed with a bare ZeroDivisionError; now the value is
    refused at once with a line naming the parameter and its range (0.0, inf], and the model runs with the value
    it had."""
    from fmpy import read_model_description

    names = ["mass", "pitch_inertia", "roll_inertia", "bogie_half_distance", "spring_half_spacing",
             "spring_stiffness", "vertical_wavelength", "cross_level_wavelength"]
    results = in_fresh_process(child_car_body_at_zero, dist / "CarBody.fmu", names)
    starts = {v.name: float(v.start) for v in read_model_description(str(dist / "CarBody.fmu")).modelVariables
              if v.name in names}
    for name, (log, dz, value) in results.items():
        assert f"parameter {name} = 0.0 " in log and "is outside its range (0.0, inf]" in log, log
        assert "ZeroDivisionError" not in log
        assert np.isfinite(dz)
        assert value == starts[name]


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf", "abc"])
def test_a_stop_time_that_is_no_positive_time_is_a_usage_error(value, capsys):
    """Before, a negative or NaN --stop-time ended in a traceback from deep in the master (np.full with a
    negative size, int(nan)); now argparse's usage line names the option and what it takes, exit code 2."""
    from co_sim_examples.run_cosim import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--stop-time", value, "--no-plots"])
    assert exit_info.value.code == 2
    assert f"argument --stop-time: {value!r}: a simulated time in s, finite and > 0" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--fmu-dir", "{tmp}/none", "--stop-time", "0.2"], "not found: {tmp}/none/CatenaryPantograph.fmu, "),
    (["--stop-time", "0.2", "--out", "{tmp}/a_file"], "--out {tmp}/a_file: exists and is not a folder"),
    (["--benchmark", "--repeat", "0"], "argument --repeat: '0': a whole number of at least 1"),
    (["--repeat", "3"], "--repeat is an option of --benchmark"),
    (["--stop-time", "0.0005"], "--stop-time 0.0005: at least one communication step, 0.001 s"),
])
def test_run_cosim_refuses_what_would_fail_only_after_the_run(dist, tmp_path, args, message, capsys):
    """A missing FMU folder (a FileNotFoundError traceback), an --out that is a file (a FileExistsError traceback
    after the whole run, the results lost), --repeat 0 (accepted: 'shortest of 0 runs') and --repeat without
    --benchmark (ignored): each a usage line before any FMU is loaded, exit code 2."""
    from co_sim_examples.run_cosim import main

    (tmp_path / "a_file").write_text("kept\n")
    given = [a.replace("{tmp}", str(tmp_path)) for a in args]
    with pytest.raises(SystemExit) as exit_info:
        main(["--fmu-dir", str(dist), *given])
    assert exit_info.value.code == 2
    assert message.replace("{tmp}", str(tmp_path)) in capsys.readouterr().err
    assert (tmp_path / "a_file").read_text() == "kept\n"


def test_run_cosim_says_a_standing_train_needs_a_stop_time_and_shows_the_fmus_warnings(dist, tmp_path):
    """A standing train's passage has no end (a ZeroDivisionError traceback before): one line asking for
    --stop-time. At 420 km/h, 96 % of the wave speed, the catenary FMU warns, and the master now prints that
    warning (it kept it in its log)."""
    script = [sys.executable, str(ROOT / "co_sim_examples" / "run_cosim.py"), "--fmu-dir", str(dist), "--no-plots",
              "--out", str(tmp_path / "o")]
    standing = tmp_path / "standing.toml"
    standing.write_text('base = "en50318_2002"\n[operation]\nspeed_km_h = 0.0\n')
    run = subprocess.run(script + ["--scenario", str(standing)], check=False, capture_output=True, text=True)
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr
    assert run.stderr.strip().endswith("(a standing train): the passage from 30 to 570 m has no end; give a stop "
                                       "time (--stop-time S)"), run.stderr
    fast = tmp_path / "fast.toml"
    fast.write_text('base = "en50318_2002"\n[operation]\nspeed_km_h = 420.0\n')
    run = subprocess.run(script + ["--scenario", str(fast), "--stop-time", "0.05"], check=False, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    assert run.stderr.splitlines() == [("run_cosim: warning: catenary: operation.speed_km_h = 420.0 km/h is 96 % of "
                                       "the contact wire's wave speed (438 km/h); contact quality degrades sharply "
                                       "above 70 %")], run.stderr


@pytest.mark.parametrize("folder", ["jürgen", "pct%41", "a(b)"])
def test_an_extraction_folder_pythonfmu_cannot_load_from_is_refused_before_instantiation(dist, tmp_path, folder):
    """pythonfmu 0.7.0's native library does not decode a percent-encoded resource URI (but a space's): from such
    a folder it ends the host with a segmentation fault inside fmi2Instantiate (seen for a non-ASCII letter, '%',
    '(', ')' and '+', with this FMU and with a ten-line pythonfmu FMU). The examples' host refuses the folder
    first, by name; a space is let through."""
    from fmpy import extract

    from co_sim_examples.host.fmu import Slave

    unzip = tmp_path / folder / "cp"
    extract(str(dist / "TunnelAero.fmu"), str(unzip))
    with pytest.raises(ValueError, match="holds characters a file: URI must percent-encode .* extract it to a folder "
                                         "whose path has only letters"):
        Slave(dist / "TunnelAero.fmu", "x", unzip_dir=str(unzip))


def test_an_extraction_folder_with_a_space_is_let_through(dist, tmp_path):
    """A space is the one escape pythonfmu decodes: such a folder loads (the examples' host does not refuse it)."""
    from co_sim_examples.host.fmu import check_extraction_path

    check_extraction_path(tmp_path / "with space" / "cp")


def child_car_body_state_with_a_zero(fmu):
    """A CarBody state whose vertical_wavelength (a parameter that divides) reads 0: set, then a step."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import Slave

    s = Slave(fmu, "zero")
    s.initialize()
    s.fmu.doStep(0.0, 1e-3)
    import catsim_fmi_common as common  # the FMU's own module, on the path since its instantiation

    st = common.state_from_bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
    st["values"]["vertical_wavelength"] = 0.0
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(common.state_to_bytes(st)))
    wavelength = s.fmu.getReal(s.refs(["vertical_wavelength"]))[0]
    s.fmu.doStep(1e-3, 1e-3)
    return wavelength, s.messages()


def test_a_state_with_a_parameter_outside_its_range_is_refused(dist):
    """The setter refuses a CarBody wavelength of 0 (it divides); a state file carried it past the setter, and
    the next step failed with a ZeroDivisionError. Now the state is refused by the same range check, and the
    instance steps on with the value it had."""
    wavelength, log = in_fresh_process(child_car_body_state_with_a_zero, dist / "CarBody.fmu")
    assert "fmi2SetFMUstate refused: ValueError: saved vertical_wavelength = 0.0 m is outside its range (0.0, inf] m" \
        in log, log
    assert wavelength == 40.0 and "ZeroDivisionError" not in log


@pytest.mark.parametrize(("args", "message"), [
    (["--fmu-dir", "/nonexistent"], "not found: /nonexistent/CatenaryPantograph.fmu"),
    (["--scenario", "/nonexistent.toml"], "--scenario /nonexistent.toml: no such file"),
    (["--speeds=-5"], "--speeds '-5': comma-separated speeds above 0 km/h"),
    (["--stop-time", "-1"], "argument --stop-time: '-1': a simulated time in s, finite and > 0"),
    (["--workers", "0"], "argument --workers: '0': a whole number of at least 1"),
])
def test_the_sweep_example_refuses_bad_arguments_before_its_cluster_starts(dist, args, message, capsys):
    """Before, a missing FMU folder or scenario, a negative speed or stop time started the cluster, printed the
    workers' tracebacks and ended with exit 0 and a CSV of error rows."""
    from co_sim_examples.run_cosim_sweep import main

    fmu_dir = [] if "--fmu-dir" in args else ["--fmu-dir", str(dist)]
    with pytest.raises(SystemExit) as exit_info:
        main([*fmu_dir, *args])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_the_sweep_example_answers_a_scheduler_that_is_none_in_one_line(dist, capsys):
    """``--scheduler notaurl`` ended in distributed's ValueError traceback (``catsim sweep`` gave one line)."""
    from co_sim_examples.run_cosim_sweep import main

    assert main(["--fmu-dir", str(dist), "--speeds", "250", "--stop-time", "0.05", "--scheduler", "notaurl"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [("run_cosim_sweep: error: --scheduler notaurl: no dask scheduler answers there (ValueError: missing "
                   "port number in address 'notaurl'); give the address a scheduler prints, tcp://HOST:PORT")]


def test_the_master_couples_every_pantograph_and_refuses_a_benchmark_too_short_for_the_last(tmp_path):
    """FMUs built from a scenario of two pantographs 100 m apart, the master given no --scenario: it reads the
    FMU's build scenario (its passage, not the EN 50318 line's) and couples each pantograph to a car body and a
    tunnel of its own (the second car started 100 m behind the first); its statistics and plot are pan2's too,
    and a direct run given both pantographs' recorded inputs computes what the FMU computed for both. A
    benchmark whose 0.5 s (42 m) would end before the second pantograph reaches the first one's start is
    refused in one line before any round (it was a traceback after one)."""
    import json

    from fmu_support import build_fmus

    two_mass = "masses_kg = [7.2, 15.0], stiffnesses_N_m = [4200.0, 50.0], dampings_Ns_m = [10.0, 90.0], " \
               "static_uplift_N = 120.0"
    scenario = tmp_path / "two.toml"
    scenario.write_text(f'base = "en50318_2002"\npantographs = [{{name = "lead", {two_mass}}}, {{name = "trail", '
                        f'offset_m = 100.0, {two_mass}}}]\noperation.start_m = 130.0\noperation.end_m = 300.0\n'
                        "output.statistics_start_m = 150.0\noutput.statistics_end_m = 200.0\n")
    dist = build_fmus(tmp_path / "dist", scenario=scenario)
    script = [sys.executable, str(ROOT / "co_sim_examples" / "run_cosim.py"), "--fmu-dir", str(dist)]
    # the whole passage of the FMU's own scenario: 130 .. 300 m at 300 km/h, 2.04 s (the EN 50318 line's 6.48 s
    # ran the pantograph off this line)
    run = subprocess.run(script + ["--out", str(tmp_path / "o")], check=False, capture_output=True, text=True,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "warning" not in run.stderr, run.stderr
    assert run.stdout.startswith("2040 steps of 0.001 s"), run.stdout
    assert "\npan1:\n  mean_N: " in run.stdout and "\npan2:\n  mean_N: " in run.stdout, run.stdout
    assert (tmp_path / "o" / "contact_force.png").is_file() and (tmp_path / "o" / "contact_force_pan2.png").is_file()
    (tmp_path / "o" / "contact_force_pan3.png").write_bytes(b"an earlier run's")  # of a run of three pantographs
    (tmp_path / "o" / "contact_force_notes.png").write_bytes(b"the user's")
    header = (tmp_path / "o" / "cosim.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(tmp_path / "o" / "cosim.csv", delimiter=",", skiprows=1)
    ch = {name: data[:, k] for k, name in enumerate(header)}
    assert ch["catsim.pan1.position"][0] == pytest.approx(130.0)
    assert ch["catsim.pan2.position"][0] == pytest.approx(30.0)
    # the second car meets the same track 100 m (1.2 s) later: its roof moves on its own, by millimetres
    assert 1e-5 < np.abs(ch["car2.pan_base.dz"]).max() < 0.02
    assert np.abs(ch["car2.pan_base.dz"] - ch["car.pan_base.dz"]).max() > 1e-5
    assert {"aero2.lift", "catsim.pan2.contact_force", "catsim.pan2.in_contact"} <= set(ch)
    # the direct run of the same passage with both pantographs' recorded inputs (the benchmark's replay)
    code = ("import json, sys, numpy as np\n"
            f"sys.path.insert(0, {str(ROOT)!r})\n"
            "from co_sim_examples.run_cosim import replay_inputs\n"
            "from catsim_core.scenario import load_scenario\n"
            "from catsim_core.simulation import simulate\n"
            f"header = open({str(tmp_path / 'o' / 'cosim.csv')!r}).readline().strip().split(',')\n"
            f"data = np.loadtxt({str(tmp_path / 'o' / 'cosim.csv')!r}, delimiter=',', skiprows=1)\n"
            "ch = {n: data[:, k] for k, n in enumerate(header) if not n.startswith(('catsim.', 'time'))}\n"
            f"h = simulate(load_scenario({str(scenario)!r}), inputs=replay_inputs(ch, 2)).history\n"
            "print(json.dumps(h.contact_force_N[:, :2].T.tolist()))\n")
    direct = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=tmp_path)
    forces = np.array(json.loads(direct.stdout))
    for k in (1, 2):
        fmu = ch[f"catsim.pan{k}.contact_force"]
        # the CSV holds repr() digits: the FMU's numbers to the last bit
        np.testing.assert_allclose(fmu, forces[k - 1][:len(fmu)], rtol=1e-9, atol=1e-9, err_msg=f"pan{k}")
    assert np.abs(ch["catsim.pan2.contact_force"] - ch["catsim.pan1.contact_force"]).max() > 1.0
    # again into the folder, without plots: the earlier plots go (they would read as this run's), not the user's
    run = subprocess.run(script + ["--out", str(tmp_path / "o"), "--no-plots", "--stop-time", "0.05"], check=False,
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in (tmp_path / "o").glob("*.png")) == ["contact_force_notes.png"]
    run = subprocess.run(script + ["--benchmark", "--stop-time", "0.5"], check=False, capture_output=True, text=True,
                         cwd=tmp_path)
    assert run.returncode == 1 and run.stderr.strip().splitlines()[-1] == (
        "run_cosim: error: --stop-time 0.5 s: the run would end before the last pantograph (100 m behind the first) "
        "reaches the start of the first; give more than 1.2 s"), run.stderr
    assert "Traceback" not in run.stderr and "three-FMU" not in run.stdout  # refused before any round ran
