"""The ``catsim`` command, called in-process: result files, user errors as one line, report formats.

The simulated runs use a shortened EN 50318 case (3 spans, 90 m run, coarse mesh and step, under a second);
``validate`` and ``bench`` are checked with their library functions replaced, the real ones taking minutes.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_support import run_cli as _main

from catsim_core import __version__, cli
from catsim_core.params import ParameterError
from catsim_core.scenario import SpeedWarning, bundled_scenario
from catsim_core.solver.errors import ContactSearchError
from catsim_core.validation import EN50318_2002_RANGES

SCENARIO = str(bundled_scenario("en50318_2002"))
SHORT = [
    "line.n_spans=3",
    "operation.start_m=30",
    "operation.end_m=120",
    "output.statistics_start_m=50",
    "output.statistics_end_m=100",
    "solver.element_length_m=0.5",
    "solver.time_step_s=0.002",
]
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _sets(overrides: list[str]) -> list[str]:
    return [arg for o in overrides for arg in ("--set", o)]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One short run into a folder that already holds a file of the user's."""
    out = tmp_path_factory.mktemp("run")
    (out / "notes.txt").write_text("mine\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CATSIM_PROGRESS", "1")
        code, stdout, stderr = _main(["run", SCENARIO, "--out", str(out), *_sets(SHORT)])
    return {"out": out, "code": code, "stdout": stdout, "stderr": stderr}


def _assert_one_error_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("catsim: error: ")
    assert "Traceback" not in stderr
    return lines[0]


# -- catsim run -------------------------------------------------------------------------------------------


def test_run_writes_summary(short_run: dict[str, Any]) -> None:
    assert short_run["code"] == 0, short_run["stderr"]
    summary = json.loads((short_run["out"] / "summary.json").read_text())
    assert list(summary) == ["catsim_version", "scenario_file", "overrides", "inputs", "warnings", "statistics",
                             "contacts", "run", "static", "wave_speed_km_h", "speed_ratio"]
    assert summary["warnings"] == []
    assert {c["wire"] for c in summary["contacts"]} == {"EN_50318_2002_reference_catenary"}
    assert summary["catsim_version"] == __version__
    assert Path(summary["scenario_file"]) == Path(SCENARIO).resolve()
    assert summary["overrides"] == SHORT
    assert math.isfinite(summary["statistics"][0]["mean_N"])
    run = summary["run"]
    assert set(run) == {"mode", "kernels", "n_dof", "dt_s", "steps", "simulated_time_s", "setup_time_s",
                        "wall_time_s", "real_time_factor", "counters"}
    assert run["kernels"] in ("compiled", "numpy")  # what solver.kernels = "auto" chose
    # 90 m at 300 km/h in steps of 2 ms
    assert run["steps"] == math.floor(90.0 / (300.0 / 3.6 * 0.002) + 1e-9)
    assert run["simulated_time_s"] == pytest.approx(run["steps"] * run["dt_s"])
    assert run["real_time_factor"] == pytest.approx(run["wall_time_s"] / run["simulated_time_s"])
    static = summary["static"]
    assert len(static["dropper_x_m"]) == len(static["dropper_length_m"]) == 3 * 9
    assert static["contact_wire_height_min_m"] <= static["contact_wire_height_max_m"]
    # wave speed sqrt(T / rho_A) of the 20 kN, 1.35 kg/m contact wire
    assert summary["wave_speed_km_h"] == pytest.approx(3.6 * math.sqrt(20000.0 / 1.35))
    assert summary["speed_ratio"] == pytest.approx(300.0 / summary["wave_speed_km_h"])


def test_run_override_lands_in_inputs(short_run: dict[str, Any]) -> None:
    inputs = json.loads((short_run["out"] / "summary.json").read_text())["inputs"]
    assert inputs["line"]["n_spans"] == 3
    assert inputs["operation"]["end_m"] == 120.0
    assert inputs["solver"]["time_step_s"] == 0.002


def test_run_writes_csv_files(short_run: dict[str, Any]) -> None:
    out = short_run["out"]
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s"
    assert "pan1.contact_force_N" in header
    table = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    steps = json.loads((out / "summary.json").read_text())["run"]["steps"]
    assert table.shape == (steps + 1, len(header))
    assert (out / "timeseries.columns.json").is_file()
    profile_header = (out / "static_profile.csv").read_text().splitlines()[0]
    assert profile_header == ("station_x_m,contact_wire_height_m,design_contact_wire_height_m,"
                              "contact_wire_lateral_displacement_m")
    profile = np.loadtxt(out / "static_profile.csv", delimiter=",", skiprows=1)
    assert profile[0, 0] == 0.0 and profile[-1, 0] == pytest.approx(3 * 60.0)


def test_run_writes_plots(short_run: dict[str, Any]) -> None:
    pytest.importorskip("matplotlib")
    for name in ("contact_force.png", "heights.png", "static_profile.png"):
        assert (short_run["out"] / name).read_bytes().startswith(_PNG_SIGNATURE)


def test_sample_every_thins_the_timeseries_file_not_the_statistics(short_run: dict[str, Any], tmp_path: Path) -> None:
    """output.sample_every = 4: timeseries.csv holds steps 0, 4, 8, ... (rows = floor(steps / 4) + 1), the
    statistics are those of the run that wrote every step."""
    code, _, _ = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT), "--no-plots",
                        "--set", "output.sample_every=4"])
    assert code == 0
    full = np.loadtxt(short_run["out"] / "timeseries.csv", delimiter=",", skiprows=1)
    thin = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert len(thin) == (len(full) - 1) // 4 + 1
    np.testing.assert_array_equal(thin, full[::4])
    stats = [json.loads((p / "summary.json").read_text())["statistics"] for p in (short_run["out"], tmp_path)]
    assert stats[0] == stats[1]


def test_run_without_plots_removes_an_earlier_runs_plots(tmp_path: Path) -> None:
    """A --no-plots run into a folder with plots of an earlier run: they would sit beside data they do not show."""
    pytest.importorskip("matplotlib")
    code, _, _ = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT)])
    assert code == 0 and (tmp_path / "contact_force.png").is_file()
    (tmp_path / "mine.png").write_bytes(_PNG_SIGNATURE)
    code, _, _ = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT), "--no-plots"])
    assert code == 0
    assert not any((tmp_path / name).exists() for name in cli.PLOT_FILES)
    assert (tmp_path / "mine.png").is_file()  # not one of catsim's


def test_coarse_mesh_warns_of_the_element_passing_frequency() -> None:
    """5 m elements at 300 km/h: v / L = 83.3 / 5 = 16.7 Hz, inside the 20 Hz band of the statistics."""
    from catsim_core.scenario import MeshWarning, load_scenario

    with pytest.warns(MeshWarning, match=f"v / L = {300 / 3.6 / 5:.1f} Hz lies inside the statistics' 0-20 Hz"):
        load_scenario(SCENARIO, overrides=["solver.element_length_m=5"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        load_scenario(SCENARIO, overrides=["solver.element_length_m=4"])  # 20.8 Hz: outside


def test_several_ocls_have_their_profiles_and_elasticity_written(tmp_path: Path) -> None:
    """The overlap section's two OCLs: static_profile.csv and elasticity.csv hold both (line_index 0 and 1), and
    summary.json names them; the two lines are alike, so their central-span elasticities are alike too."""
    overlap = str(bundled_scenario("overlap_section"))
    code, _, stderr = _main(["run", overlap, "--out", str(tmp_path), "--no-plots", "--set", "operation.end_m=80",
                             "--set", "output.statistics_start_m=65", "--set", "output.statistics_end_m=75"])
    assert code == 0, stderr
    header = (tmp_path / "static_profile.csv").read_text().splitlines()[0].split(",")
    profile = np.loadtxt(tmp_path / "static_profile.csv", delimiter=",", skiprows=1)
    assert header[-1] == "line_index" and set(profile[:, -1]) == {0.0, 1.0}
    elasticity = np.loadtxt(tmp_path / "elasticity.csv", delimiter=",", skiprows=1)
    e0, e1 = (elasticity[elasticity[:, -1] == k, 1] for k in (0, 1))
    assert len(e0) == len(e1) and np.max(e0) == pytest.approx(np.max(e1), rel=0.05)
    lines = json.loads((tmp_path / "summary.json").read_text())["static"]["lines"]
    assert [ln["name"] for ln in lines] == ["out", "in"] and [ln["line_index"] for ln in lines] == [0, 1]


def test_line_names_the_loader_takes_make_channel_names(tmp_path: Path) -> None:
    """A '-' in an OCL's name, or a digit first, is a name the loader takes: its results' columns get the key
    (``in_2``, ``ocl_2nd``), the channel rule's letters, digits, '_' and '.', not a refusal after the run."""
    overlap = str(bundled_scenario("overlap_section"))
    code, _, stderr = _main(["run", overlap, "--out", str(tmp_path), "--no-plots", "--set", "operation.end_m=80",
                             "--set", "output.statistics_start_m=65", "--set", "output.statistics_end_m=75",
                             "--set", "lines[0].name=2nd", "--set", "lines[1].name=in-2"])
    assert code == 0, stderr
    header = (tmp_path / "timeseries.csv").read_text(encoding="utf-8-sig").splitlines()[0].split(",")
    assert "pan1.in_2.contact_force_N" in header and "pan1.ocl_2nd.contact_force_N" in header
    lines = json.loads((tmp_path / "summary.json").read_text())["static"]["lines"]
    assert [ln["name"] for ln in lines] == ["2nd", "in-2"]


def test_each_trailing_pantograph_gets_a_contact_force_plot_and_a_rerun_removes_it(tmp_path: Path) -> None:
    """Two pantographs 100 m apart: contact_force_pan2.png beside the leading one's plots; a rerun with one
    pantograph into the folder removes it, since it would read as that run's."""
    pytest.importorskip("matplotlib")
    two_mass = "masses_kg = [7.2, 15.0], stiffnesses_N_m = [4200.0, 50.0], dampings_Ns_m = [10.0, 90.0], " \
               "static_uplift_N = 120.0"
    pans = f'[{{name = "lead", {two_mass}}}, {{name = "trail", offset_m = 100.0, {two_mass}}}]'
    short = ["--set", "operation.start_m=130", "--set", "operation.end_m=300", "--set", "output.statistics_start_m=150",
             "--set", "output.statistics_end_m=200"]
    code, stdout, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), "--set", f"pantographs={pans}", *short])
    assert code == 0, stderr
    assert (tmp_path / "contact_force_pan2.png").stat().st_size > 0 and (tmp_path / "contact_force.png").exists()
    assert "contact_force_pan2.png" in stdout
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), *short])
    assert code == 0, stderr
    assert not (tmp_path / "contact_force_pan2.png").exists() and (tmp_path / "contact_force.png").exists()


def test_run_leaves_other_files_alone(short_run: dict[str, Any]) -> None:
    assert (short_run["out"] / "notes.txt").read_text() == "mine\n"


def test_run_prints_statistics_and_progress(short_run: dict[str, Any]) -> None:
    stdout, stderr = short_run["stdout"], short_run["stderr"]
    assert "pan1 (EN 50318 two-mass)" in stdout
    for label in ("mean contact force F_m", "standard deviation sigma", "contact loss", "maximum uplift"):
        assert label in stdout
    assert "\r" in stderr and stderr.endswith("\n")  # CATSIM_PROGRESS=1 draws the bar


def test_a_window_without_a_support_says_so_instead_of_printing_nan(tmp_path: Path) -> None:
    # the EN 50318 supports stand every 60 m: a window from 65 to 100 m holds none
    window = [o for o in SHORT if not o.startswith("output.statistics_start_m")] + ["output.statistics_start_m=65"]
    code, stdout, _ = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(window), "--no-plots"])
    assert code == 0
    assert "nan" not in stdout
    assert "no support (steady arm) lies in the window" in stdout
    (stats,) = json.loads((tmp_path / "summary.json").read_text())["statistics"]
    assert stats["max_uplift_at_support_mm"] is None


def test_run_no_plots_and_speed_warning(tmp_path: Path) -> None:
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT),
                             "--set", "operation.speed_km_h=320", "--no-plots"])
    assert code == 0
    assert stderr.startswith("catsim: warning: operation.speed_km_h = 320.0 km/h is 73 % ")
    (shown,) = json.loads((tmp_path / "summary.json").read_text())["warnings"]
    assert shown["category"] == "SpeedWarning" and shown["message"].startswith("operation.speed_km_h = 320.0")
    assert not list(tmp_path.glob("*.png"))


def test_run_working_width_warning_is_one_line_then_the_dewirement_stops_the_run(tmp_path: Path) -> None:
    """A 60 m/s cross wind blows the EN 50318 contact wire about q L^2 / (8 T) = 0.6 m off at mid-span:
    beyond the 0.6 m half width of the 1.2 m collector strip. The static state says so in one warning line; the
    passage then loses the wire there and stops with one error line (a dewirement), writing nothing."""
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT), "--no-plots",
                             "--set", "environment.cross_wind_speed_m_s=60"])
    assert code == 2
    warning, error = stderr.strip().splitlines()
    assert warning.startswith("catsim: warning: EN 50318 two-mass: in the static state the contact wire of line "
                              "'EN_50318_2002_reference_catenary' is +0.6")
    assert "outside the panhead's working half width 0.600 m" in warning
    assert error.startswith("catsim: error: pantograph 1 at ") and "dewirement" in error
    assert not (tmp_path / "summary.json").exists()


def test_run_lists_its_warnings_and_the_static_state_in_the_summary(tmp_path: Path) -> None:
    """A warning of a run that completes (5 m elements: the element-passing frequency 16.7 Hz inside the 20 Hz
    band) is one line on stderr and an entry of summary.json; the static state lists both wires."""
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT), "--no-plots",
                             "--set", "solver.element_length_m=5"])
    assert code == 0
    (line,) = stderr.strip().splitlines()
    assert line.startswith("catsim: warning: solver.element_length_m = 5 m at 300 km/h")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["warnings"] == [{"category": "MeshWarning", "message": line[len("catsim: warning: "):]}]
    assert summary["static"]["working_width"][0]["excursions"] == []
    wires = {(w["line"], w["wire"]) for w in summary["static"]["wires"]}
    assert wires == {("EN_50318_2002_reference_catenary", "contact_wire"),
                     ("EN_50318_2002_reference_catenary", "messenger")}


def test_run_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    code, stdout, stderr = _main(["run", str(missing), "--out", str(tmp_path / "out")])
    assert code == 2
    assert str(missing) in _assert_one_error_line(stderr)
    assert stdout == ""
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("override", "named"), [
    ("line.spam=1", "line.spam"),
    ("line.contact_wire.tension_N=-5", "line.contact_wire.tension_N"),
    ("operation.speed_km_h=500", "operation.speed_km_h"),
    ("operation.speed_km_h", "operation.speed_km_h"),  # no '='
])
def test_run_bad_set(tmp_path: Path, override: str, named: str) -> None:
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), "--set", override])
    assert code == 2
    assert named in _assert_one_error_line(stderr)


@pytest.mark.parametrize(("overrides", "message"), [
    # a window of 0.01 m at 300 km/h and 1 ms (0.0833 m a step): before, an empty statistics list and exit 0, or
    # with plots an IndexError after the data files were written
    (["operation.start_m=230", "operation.end_m=250", "output.statistics_start_m=240.01",
      "output.statistics_end_m=240.02"],
     "output.statistics_end_m = 240.02 m is not allowed: >= statistics_start_m + one step's travel = 240.093 m"),
    # before, refused by the filter after the whole passage had run
    (["solver.time_step_s=0.005", "output.filter_cutoff_Hz=150"],
     ("output.filter_cutoff_Hz = 150.0 Hz is not allowed: < the Nyquist frequency of the step, "
      "1 / (2 solver.time_step_s) = 100 Hz")),
    (["operation.start_m=240", "operation.end_m=240.5", "output.statistics_start_m=240",
      "output.statistics_end_m=240.5"],
     f"operation.end_m = 240.5 m is not allowed: >= operation.start_m + 15 steps' travel = {240 + 15 / 3.6 * 0.3:.6g} m"),
])
def test_a_run_whose_statistics_would_have_no_samples_is_refused_at_load(tmp_path: Path, overrides: list[str],
                                                                         message: str) -> None:
    """The statistics need a cut-off below the step's Nyquist frequency, a passage of 15 steps or more (16
    samples: the zero-phase filter pads by 15) and a window of at least one step's travel; the loader says so
    before the run, naming the key."""
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path / "out"), *_sets(overrides)])
    assert code == 2
    assert message in _assert_one_error_line(stderr)
    assert not (tmp_path / "out").exists()


def test_a_passage_of_fifteen_steps_is_enough_for_the_statistics() -> None:
    """The fewest steps the loader lets through (15, ``MIN_PASSAGE_STEPS``) give the filter the 16 samples it
    needs: the statistics of such a run come out."""
    from catsim_core.scenario import MIN_PASSAGE_STEPS, load_scenario
    from catsim_core.simulation import simulate

    end = 240 + MIN_PASSAGE_STEPS * 300 / 3.6 * 1e-3
    scenario = load_scenario(SCENARIO, overrides=["operation.start_m=240", f"operation.end_m={end!r}",
                                                  "output.statistics_start_m=240", f"output.statistics_end_m={end!r}"])
    result = simulate(scenario)
    assert result.statistics[0].contact_force.n_samples == MIN_PASSAGE_STEPS + 1


def test_run_bad_set_keeps_previous_results(short_run: dict[str, Any]) -> None:
    summary = short_run["out"] / "summary.json"
    before = summary.read_bytes(), summary.stat().st_mtime_ns
    code, _, stderr = _main(["run", SCENARIO, "--out", str(short_run["out"]), *_sets(SHORT),
                             "--set", "line.contact_wire.tension_N=-5"])
    assert code == 2
    _assert_one_error_line(stderr)
    assert (summary.read_bytes(), summary.stat().st_mtime_ns) == before


def test_run_contact_search_error_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def lost(*args: Any, **kwargs: Any) -> Any:
        raise ContactSearchError("pantograph 1 left the contact wire at 12.00 m")

    monkeypatch.setattr("catsim_core.simulation.simulate", lost)
    code, _, stderr = _main(["run", SCENARIO, "--out", str(tmp_path), *_sets(SHORT)])
    assert code == 2
    assert "left the contact wire" in _assert_one_error_line(stderr)
    assert not (tmp_path / "summary.json").exists()


def test_a_line_without_static_equilibrium_is_one_line_naming_the_temperature(short_run: dict[str, Any]) -> None:
    """+80 K (inside the allowed -80..80 K) between the EN 50318 line's fixed ends takes EA alpha dT = 16,320 N of
    the messenger's 16,000 N tension: no static equilibrium. Before, the run ended in a StaticConvergenceError
    traceback; now one line says why and what to change (exit 2), and the user's files stay."""
    summary = short_run["out"] / "summary.json"
    before = (summary.read_bytes(), summary.stat().st_mtime_ns)
    code, _, stderr = _main(["run", SCENARIO, "--out", str(short_run["out"]), *_sets(SHORT),
                             "--set", "environment.temperature_change_K=80"])
    assert code == 2
    line = _assert_one_error_line("\n".join(ln for ln in stderr.strip().splitlines()
                                            if not ln.startswith("catsim: warning: ")))
    ea_alpha = 1.2e7 * 17e-6  # the catalogue's EN50318-messenger: EA (N) times its expansion (1/K)
    assert f"environment.temperature_change_K = 80 K takes {ea_alpha * 80:.0f} N of line.messenger's 16000 N" \
        in line, line
    assert "no static equilibrium" in line and "fixed terminations" in line
    assert (summary.read_bytes(), summary.stat().st_mtime_ns) == before


@pytest.mark.parametrize("mode", ["linearized", "nonlinear"])
def test_dewirement_stops_the_run_with_one_line(short_run: dict[str, Any], mode: str) -> None:
    """The stagger (0.45 m) beyond the collector's half width (0.4 m): the wire slips off the strip's end. The run
    stops with one line naming the pantograph, the time, the position and the wire's lateral offset (exit 2)
    instead of averaging the panhead's ride above the wire into statistics, and the user's files stay."""
    summary = short_run["out"] / "summary.json"
    before = (summary.read_bytes(), summary.stat().st_mtime_ns)
    code, _, stderr = _main(["run", SCENARIO, "--out", str(short_run["out"]), *_sets(SHORT),
                             "--set", "line.stagger_m=0.45", "--set", "pantographs[0].collector_width_m=0.8",
                             "--set", f"solver.mode={mode}"])
    assert code == 2
    # the static state's working-width warning comes first, then the one error line
    errors = [ln for ln in stderr.strip().splitlines() if not ln.startswith("catsim: warning: ")]
    line = _assert_one_error_line("\n".join(errors))
    assert re.search(r"pantograph 1 at \d+\.\d\d m, t = \d\.\d{4} s: the contact wire of OCL '.+' is [-+]0\.4\d{3} m "
                     r"from the panhead's centre, beyond the end of its collector \(half width 0\.4000 m on that "
                     r"side\)", line), line
    assert "dewirement" in line
    assert (summary.read_bytes(), summary.stat().st_mtime_ns) == before


def test_version() -> None:
    code, stdout, _ = _main(["--version"])
    assert code == 0
    assert stdout.strip() == f"catsim {__version__}"


# -- catsim validate --------------------------------------------------------------------------------------


def _fake_report(failing: str | None = None) -> dict[str, Any]:
    """A report of validate_en50318's shape: every value at the middle of its range, one optionally out."""
    cases = []
    for speed, ranges in EN50318_2002_RANGES.items():
        quantities = {}
        for name, (low, high) in ranges.items():
            value = 0.5 * (low + high)
            ok = True
            if name == failing:
                value, ok = high + 1.0, False
            quantities[name] = {"value": value, "min": low, "max": high, "pass": ok}
        cases.append({"speed_km_h": speed, "static_uplift_N": 120.0, "mode": "linearized", "n_dof": 29336,
                      "element_length_m": 0.25, "dt_s": 0.001,
                      "pass": all(q["pass"] for q in quantities.values()),
                      "inputs_provenance": {"C": 1, "S": 18, "U": 18, "D": 0, "untagged": 7}, "quantities": quantities})
    return {"standard": "EN 50318:2002", "reference": "shipped reconstruction", "pass": all(c["pass"] for c in cases),
            "cases": cases}


def test_validate_pass(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def fake(mode: str = "linearized", progress: Any = None, reference: Any = None) -> dict[str, Any]:
        calls.append(mode)
        progress("250 km/h", 10, 100)
        warnings.warn("speed is 73 % of the wave speed", SpeedWarning, stacklevel=1)
        return _fake_report()

    monkeypatch.setattr("catsim_core.validation.validate_en50318", fake)
    report = tmp_path / "en50318.json"
    code, stdout, stderr = _main(["validate", "en50318", "--json", str(report), "--mode", "nonlinear"])
    assert code == 0
    assert calls == ["nonlinear"]
    assert "catsim: warning: speed is 73 % of the wave speed" in stderr
    assert "EN 50318:2002, 250 km/h" in stdout and "EN 50318:2002, 300 km/h" in stdout
    assert stdout.startswith("reference: the shipped reconstruction of the EN 50318:2002 case") \
        and "1 [C], 18 [S], 18 [U], 0 [D], 7 untagged; not the standard's tables" in stdout.splitlines()[0]
    assert "110 .. 120" in stdout and "-5 .. 20" in stdout
    assert "FAIL" not in stdout
    assert stdout.strip().splitlines()[-2] == "EN 50318:2002: PASS (2 cases, all 16 quantities in range)"
    assert json.loads(report.read_text()) == _fake_report()


def test_validate_fail(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("catsim_core.validation.validate_en50318",
                        lambda mode="linearized", progress=None, reference=None: _fake_report(failing="std_N"))
    code, stdout, _ = _main(["validate", "en50318"])
    assert code == 1
    fails = [line for line in stdout.splitlines() if line.endswith("FAIL")]
    assert len(fails) == 2 and all("standard deviation sigma" in line for line in fails)
    assert stdout.strip().splitlines()[-1] == "EN 50318:2002: FAIL (2 of 16 quantities out of range)"


def test_validate_json_folder_checked_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def never(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the validation must not start")

    monkeypatch.setattr("catsim_core.validation.validate_en50318", never)
    code, _, stderr = _main(["validate", "en50318", "--json", str(tmp_path / "no" / "such" / "r.json")])
    assert code == 2
    assert "--json" in _assert_one_error_line(stderr)
    # an existing folder: before, the whole validation ran and the report was lost, with an error naming an
    # internal temporary file
    code, _, stderr = _main(["validate", "en50318", "--json", str(tmp_path)])
    assert code == 2
    assert f"--json {tmp_path} is a folder: give a file name" in _assert_one_error_line(stderr)


def test_validation_ranges_are_read_only() -> None:
    names = {"mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N", "min_N", "max_uplift_at_support_mm",
             "contact_loss_percent"}
    assert set(EN50318_2002_RANGES) == {250.0, 300.0}
    assert all(set(r) == names for r in EN50318_2002_RANGES.values())
    with pytest.raises(TypeError):
        EN50318_2002_RANGES[250.0]["mean_N"] = (0.0, 1000.0)  # type: ignore[index]


# -- catsim bench -----------------------------------------------------------------------------------------


def test_bench_table_and_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = {"scenario": "en50318_2002.toml", "mode": "linearized", "n_dof": 29336, "dt_s": 0.001,
               "steps": 6480, "simulated_time_s": 6.48, "wall_time_s": 22.0, "setup_time_s": 0.34,
               "real_time_factor": 22.0 / 6.48, "peak_memory_MB": 312.5}
    seen = {}

    def fake(mode: str = "linearized", scenario_path: Any = None, overrides: Any = None,
             repeat: int = 1) -> dict[str, Any]:
        seen.update(mode=mode, scenario_path=scenario_path, overrides=overrides, repeat=repeat)
        return dict(figures)

    monkeypatch.setattr("catsim_core.bench.run_benchmark", fake)
    target = tmp_path / "bench.json"
    code, stdout, _ = _main(["bench", "--json", str(target), "--scenario", "s.toml", "--set", "solver.kernels=numpy",
                             "--repeat", "3"])
    assert code == 0
    assert seen == {"mode": "linearized", "scenario_path": "s.toml", "overrides": ["solver.kernels=numpy"],
                    "repeat": 3}
    rows = stdout.splitlines()[:len(figures)]
    assert [row.split()[0] for row in rows] == list(figures)
    # values right-aligned in one column
    assert len({len(row) for row in rows}) == 1
    assert rows[-1].split()[1] == "312.5" and rows[2].split()[1] == "29336"
    assert json.loads(target.read_text()) == figures


@pytest.mark.parametrize("bad", ["0", "-2", "two", "1.5"])
def test_bench_repeat_must_be_a_positive_whole_number(bad: str) -> None:
    code, _, stderr = _main(["bench", "--repeat", bad])
    assert code == 2
    assert "--repeat" in stderr and repr(bad) in stderr and "at least 1" in stderr


def test_bench_sweep_prints_the_speedup(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = {}

    def fake(workers: int = 2, n_cases: int = 8) -> dict[str, Any]:
        seen.update(workers=workers, n_cases=n_cases)
        return {"n_cases": n_cases, "workers": workers, "serial_wall_s": 60.0, "parallel_wall_s": 32.0,
                "speedup": 60.0 / 32.0}

    monkeypatch.setattr("catsim_core.bench.sweep_speedup", fake)
    code, stdout, _ = _main(["bench", "--sweep-cases", "8", "--workers", "2"])
    assert code == 0 and seen == {"workers": 2, "n_cases": 8}
    assert re.search(r"speedup\s+1\.875", stdout), stdout


def test_bench_reports_the_fastest_of_repeated_passages(monkeypatch: pytest.MonkeyPatch) -> None:
    from types import SimpleNamespace

    from catsim_core import bench

    walls = iter([3.0, 2.0, 2.5])

    def fake_simulate(scenario: Any) -> SimpleNamespace:
        return SimpleNamespace(steps=1000, n_dof=10, wall_time_s=next(walls), setup_time_s=0.1)

    monkeypatch.setattr(bench, "simulate", fake_simulate)
    monkeypatch.setattr(bench, "_line_passes", lambda scenario, **kw: (4e-4, 10, 3))
    monkeypatch.setattr(bench, "memory_floor", lambda n, kd: {"memory_floor_s_per_step": 1e-4})
    monkeypatch.setattr(bench, "step_over_line_passes", lambda scenario, **kw: {"step_over_line_passes": 2.5})
    result = bench.run_benchmark(repeat=3)
    assert result["wall_time_s"] == 2.0 and result["real_time_factor"] == pytest.approx(2.0 / 1.0)
    assert result["real_time_factor_runs"] == pytest.approx([3.0, 2.0, 2.5]) and result["repeat"] == 3
    # the line-wide passes' floor, per step and as a real-time factor (dt = 1 ms)
    assert result["line_passes_s_per_step"] == 4e-4 and result["line_passes_real_time_factor"] == pytest.approx(0.4)
    # a step (2 ms) and its line passes as multiples of the memory floor
    assert result["step_over_memory_floor"] == pytest.approx(2e-3 / 1e-4)
    assert result["line_passes_over_memory_floor"] == pytest.approx(4e-4 / 1e-4)
    assert result["step_over_line_passes"] == 2.5  # timed in turns by its own function
    with pytest.raises(ParameterError, match="repeat"):
        bench.run_benchmark(repeat=0)


@pytest.mark.parametrize("kernels", ["compiled", "numpy"])
def test_line_passes_solve_the_step_system_and_are_timed_for_the_linearized_mode_only(kernels: str) -> None:
    """``catsim bench``'s floor times the real passes: after one, the line's displacement is S^-1 rhs."""
    import scipy.sparse as sp

    from catsim_core import bench
    from catsim_core.model import build_model
    from catsim_core.scenario import load_scenario
    from catsim_core.solver.linearized import LinearizedStepper

    if kernels == "compiled":
        pytest.importorskip("numba")
    scenario = load_scenario(SCENARIO, SHORT + [f"solver.kernels={kernels}"])
    stepper = LinearizedStepper(build_model(scenario).system)
    st = stepper.initial_state()
    rhs = np.random.default_rng(3).standard_normal(stepper.n)
    stepper.line_passes(st, rhs)
    line = stepper.system.line
    s = stepper.s_stiff * line.k_struct + stepper.k_clamp + sp.diags(stepper.s_mass * line.mass)
    assert np.abs(s @ st.u - rhs).max() < 1e-9 * np.abs(rhs).max() * np.abs(s).max()
    # the passes leave the stepper as it was for the states it steps: a state stepped before them steps on
    # as on a stepper that never ran them
    from catsim_core.solver.outputs import outputs
    from catsim_core.solver.state import PantographInputs

    clean = LinearizedStepper(stepper.system)
    a, b = stepper.initial_state(), clean.initial_state()
    inputs = [PantographInputs()]
    for _ in range(3):
        stepper.step(a, inputs)
        clean.step(b, inputs)
    stepper.line_passes(a.copy(), rhs)
    stepper.step(a, inputs)
    clean.step(b, inputs)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(outputs(stepper.system, a).contact_force_N, outputs(clean.system, b).contact_force_N)
    assert bench.line_passes_s_per_step(scenario, steps=3, blocks=2) > 0.0
    # against the one-sided factor on one thread, in turns: the ratio of the fastest rounds, within the
    # range of the rounds' ratios
    compared = bench.line_passes_speedup(scenario, steps=3, rounds=2)
    assert compared is not None
    low, high = compared["line_passes_speedup_range"]
    assert compared["line_passes_speedup"] == pytest.approx(
        compared["line_passes_one_sided_s_per_step"] / compared["line_passes_compared_s_per_step"])
    assert 0.0 < low <= high
    # a whole step against its line passes, in turns: the ratio of the fastest rounds, within their range
    rest = bench.step_over_line_passes(scenario, steps=3, rounds=2)
    assert rest is not None
    low, high = rest["step_over_line_passes_range"]
    assert 0.0 < low <= rest["step_over_line_passes"] * (1 + 1e-12) and rest["step_s_per_step"] > 0.0
    assert rest["step_over_line_passes"] <= high * (1 + 1e-12)
    nonlinear = load_scenario(SCENARIO, SHORT + ["solver.mode=nonlinear"])
    assert bench.line_passes_s_per_step(nonlinear) is None
    assert bench.line_passes_speedup(nonlinear) is None
    assert bench.step_over_line_passes(nonlinear) is None
    # the nonlinear mode against the linearized one, in turns
    modes = bench.nonlinear_over_linearized(nonlinear, steps=2, rounds=2)
    assert modes is not None and bench.nonlinear_over_linearized(scenario) is None
    low, high = modes["nonlinear_over_linearized_range"]
    assert modes["nonlinear_over_linearized"] == pytest.approx(modes["nonlinear_s_per_step"] / modes["linearized_s_per_step"])
    assert 0.0 < low <= high


def test_memory_floor_is_the_bytes_of_a_step_over_the_measured_bandwidth() -> None:
    """Two sweeps through an n (kd + 1) factor and 19 line vectors of n doubles, at the bandwidth measured."""
    from catsim_core.bench import memory_floor

    n, kd = 20_000, 20
    fig = memory_floor(n, kd, repeats=5)
    assert fig["memory_floor_bytes_per_step"] == 8 * (2 * n * (kd + 1) + 19 * n)
    assert fig["read_bandwidth_GB_s"] > 0.0
    assert fig["memory_floor_s_per_step"] == pytest.approx(
        fig["memory_floor_bytes_per_step"] / (1e9 * fig["read_bandwidth_GB_s"]), rel=1e-12)


def test_a_step_that_runs_past_more_than_two_elements_warns() -> None:
    """solver.time_step_s = 0.01 s (its maximum) at 300 km/h: 0.833 m a step over 0.25 m elements, which ran
    without a word (standard deviation 49.3 N against 38.4 N at 1 ms); at 6 ms, exactly two elements a step, no
    warning."""
    import warnings

    from catsim_core.scenario import MeshWarning, load_scenario

    with pytest.warns(MeshWarning, match=r"solver.time_step_s = 0.01 s at 300 km/h: the pantograph runs 0.833 m a "
                                         r"step, more than two elements \(solver.element_length_m = 0.25 m\)"):
        load_scenario(SCENARIO, overrides=["solver.time_step_s=0.01"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        load_scenario(SCENARIO, overrides=["solver.time_step_s=0.006"])


def test_every_line_s_wave_speed_is_checked() -> None:
    """The overlap's second line ('in') with 5000 N: its contact wire's wave speed is 219 km/h, below the 250 km/h
    run. Before, the loader checked the main line alone and the run failed after the static solve, blaming a
    temperature change of 0; with 7000 N (96 %) nothing warned."""
    import warnings

    from catsim_core.scenario import load_scenario

    overlap = str(bundled_scenario("overlap_section"))
    with pytest.raises(ParameterError, match=r"operation.speed_km_h = 250.0 km/h is not allowed: below the wave speed "
                                             r"sqrt\(T / rho_A\) of the contact wire of line 'in' \(lines\[1\]\), "
                                             r"219.1 km/h"):
        load_scenario(overlap, overrides=["lines[1].contact_wire.tension_N=5000"])
    with pytest.warns(SpeedWarning, match=r"is 96 % of the wave speed of the contact wire of line 'in' \(259 km/h\)"):
        load_scenario(overlap, overrides=["lines[1].contact_wire.tension_N=7000"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", SpeedWarning)
        load_scenario(overlap)


def test_validate_refuses_a_json_report_over_its_reference_file(tmp_path: Path) -> None:
    """--json at the reference file itself would replace the TOML with the report (the next run then fails on
    it): refused before anything runs, the file left as it was."""
    ref = tmp_path / "ref.toml"
    ref.write_text('[scenario]\nbase = "en50318_2002"\n\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [0.0, 1.0]\n')
    before = ref.read_bytes()
    code, _, stderr = _main(["validate", "en50318", "--reference", str(ref), "--json", str(tmp_path / "." / "ref.toml")])
    assert code == 2 and "is the reference file" in stderr and stderr.count("\n") == 1, stderr
    assert ref.read_bytes() == before


def test_a_failing_quantity_prints_the_digits_that_put_it_outside(monkeypatch: pytest.MonkeyPatch) -> None:
    """38.3 against 38.3021 .. 38.3021 looked like a pass: a failing row prints value and range to 10 digits."""
    report = _fake_report()
    q = report["cases"][1]["quantities"]["std_N"]
    q["value"], q["pass"] = q["max"] + 2e-4, False
    report["pass"] = report["cases"][1]["pass"] = False
    monkeypatch.setattr("catsim_core.validation.validate_en50318", lambda mode=None, progress=None, reference=None: report)
    code, stdout, _ = _main(["validate", "en50318"])
    row = next(line for line in stdout.splitlines() if line.endswith("FAIL"))
    assert code == 1 and f"{q['value']:.10g}" in row and f"{q['min']:.10g} .. {q['max']:.10g}" in row, row


@pytest.mark.parametrize(("args", "message"), [
    (["bench", "--sweep-cases", "1", "--set", "nosuch.key=1"],
     "--sweep-cases times the shipped study of EN 50318 passages and takes --workers only, not --set"),
    (["bench", "--sweep-cases", "1", "--mode", "nonlinear", "--threads", "2"], "not --threads, --mode"),
    (["bench", "--workers", "3"], "--workers goes with --sweep-cases"),
    (["sweep", "speed_sweep", "--out", "OUT", "--serial", "--scheduler", "tcp://127.0.0.1:1"],
     "--serial runs the cases in this process; --scheduler would run them on a cluster: give one"),
])
def test_options_that_would_be_ignored_are_refused(args, message, tmp_path: Path) -> None:
    """QA: `bench --sweep-cases` ran with --set, --scenario, --mode, --threads and --repeat ignored (a misspelt
    key included), --workers without it was ignored, and `sweep --serial --scheduler` ignored the scheduler."""
    code, _, stderr = _main([str(tmp_path / "o") if a == "OUT" else a for a in args])
    assert code == 2 and message in stderr and stderr.count("\n") == 1, stderr
