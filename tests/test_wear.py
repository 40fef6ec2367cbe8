"""Contact-wire wear: the law's closed form, the worn section's geometry, the volume the section update keeps,
the worn line's dynamics, the [wear] and [line.worn_wire] inputs, and ``catsim wear`` end to end."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from catsim_core.params import ParameterError
from catsim_core.scenario import bundled_scenario, load_scenario, scenario_table
from catsim_core.wear import (
    WearParams,
    passage_wear_volume_m3,
    segment_area_m2,
    segment_depth_m,
    wear_rate_m2,
    worn_section,
)

EN50318 = bundled_scenario("en50318_2002")
SHORT = ["line.n_spans=4", "operation.end_m=200", "output.statistics_start_m=120", "output.statistics_end_m=180"]
"""The EN 50318 line cut to four spans, the passage from 30 to 200 m (about 2 s at 300 km/h)."""


def _scenario(*overrides: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario(EN50318, overrides=[*SHORT, *overrides])


# ------------------------------------------------------------------------------------------------ the law
def test_constant_force_and_speed_wear_the_closed_form_per_bin() -> None:
    """F = 120 N at V = 300 km/h along 0..100 m: every bin inside the run loses (k F / H + k_e I^2 R_c / V) L."""
    wear = WearParams()
    v, force, current = 300.0 / 3.6, 120.0, 300.0
    s = np.arange(0.0, 100.0 + 1e-9, v * 1e-3)
    rate = wear_rate_m2(np.full(len(s), force), v, current, wear)
    edges = np.linspace(10.0, 90.0, 321)  # 0.25 m bins, the samples 8.3 cm apart straddle their edges
    volume = passage_wear_volume_m3(edges, s, rate)
    closed = (1e-4 * 120.0 / 1.0e9 + 5e-4 * 1e-9 * 300.0**2 * 0.01 / v) * 0.25
    np.testing.assert_allclose(volume, closed, rtol=1e-12)


def test_no_wear_where_the_contact_force_is_zero() -> None:
    """The force zero (contact lost) over 40..60 m: the bins there lose nothing, the others their rate times L."""
    wear = WearParams()
    v = 250.0 / 3.6
    s = np.arange(0.0, 100.0, v * 1e-3)
    force = np.where((s > 40.0) & (s < 60.0), 0.0, 100.0)
    edges = np.arange(0.0, 100.0, 0.5)
    volume = passage_wear_volume_m3(edges, s, wear_rate_m2(force, v, 300.0, wear))
    mid = 0.5 * (edges[1:] + edges[:-1])
    assert np.all(volume[(mid > 41.0) & (mid < 59.0)] == 0.0)
    full = (1e-4 * 100.0 / 1e9 + 5e-13 * 300.0**2 * 0.01 / v) * 0.5
    np.testing.assert_allclose(volume[(mid > 1.0) & (mid < 39.0)], full, rtol=1e-12)


def test_zero_force_gives_zero_rate_even_with_current() -> None:
    assert wear_rate_m2(np.array([0.0, -5.0]), 80.0, 500.0, WearParams()).tolist() == [0.0, 0.0]


# ------------------------------------------------------------------------------------------------ the section
def test_segment_area_closed_forms_and_inverse() -> None:
    """A_w(R) = pi R^2 / 2, A_w(d) = pi R^2, A_w(h) -> (4/3) sqrt(2 R) h^1.5 for small h; depth inverts area."""
    d = 0.0132
    r = d / 2
    assert segment_area_m2(np.array(r), d) == pytest.approx(math.pi * r * r / 2, rel=1e-12)
    assert segment_area_m2(np.array(d), d) == pytest.approx(math.pi * r * r, rel=1e-12)
    h = 1e-6
    assert segment_area_m2(np.array(h), d) == pytest.approx(4 / 3 * math.sqrt(2 * r) * h**1.5, rel=1e-3)
    depths = np.array([0.0, 1e-5, 3e-4, 2.64e-3, r, 0.011])
    np.testing.assert_allclose(segment_depth_m(segment_area_m2(depths, d), d), depths, rtol=0, atol=1e-13)


def test_worn_section_factors() -> None:
    """New: every factor 1. Worn to the centre (a half disc): area factor 1 - (pi R^2 / 2) / A_0, bending factor
    (pi / 8 - 8 / (9 pi)) R^4 / (pi R^4 / 4), the half disc's second moment about its centroid."""
    d, a0 = 0.0132, 120e-6
    r = d / 2
    new = worn_section(np.array([0.0]), d, a0)
    assert (new.area_factor[0], new.bending_factor[0], new.torsion_factor[0]) == pytest.approx((1.0, 1.0, 1.0))
    half = worn_section(np.array([r]), d, a0)
    assert half.area_factor[0] == pytest.approx(1 - math.pi * r * r / 2 / a0, rel=1e-12)
    assert half.bending_factor[0] == pytest.approx((math.pi / 8 - 8 / (9 * math.pi)) / (math.pi / 4), rel=1e-10)


def test_section_update_keeps_the_wire_volume_less_the_worn_volume() -> None:
    """The worn line's contact wire: sum over elements of A_0 (EA / EA_new) L equals A_0 sum L less the worn
    volume, and its mass the new mass less rho_A / A_0 times the worn volume, to rounding."""
    from catsim_core.ocl.layout import node_numbers, stations, wire_elements, worn_elements
    from catsim_core.wear_traffic import wear_grids

    sc = _scenario()
    grid = wear_grids(sc)[0]
    rng = np.random.default_rng(4)
    volume = grid.volume_m3(rng.uniform(0.0, 3e-3, len(grid.x_m)))
    residual = 1e3 * (grid.diameter_m - grid.depth_m(volume))
    worn_sc = _scenario(f"line.worn_wire.x_m={grid.x_m.tolist()}", f"line.worn_wire.residual_height_mm={residual.tolist()}")
    line = worn_sc.main_line
    st = stations(line, sc.solver.element_length_m)
    nodes = node_numbers(st)
    new = wire_elements(line, st, nodes)
    worn = worn_elements(line, st, new)
    n = len(st.x_m) - 1
    length = np.diff(st.x_m)
    a0 = grid.section_area_m2
    before = a0 * length.sum()
    after = float(np.sum(a0 * worn.ea_N[:n] / new.ea_N[:n] * length))
    assert after == pytest.approx(before - volume.sum(), rel=1e-12)
    mass = float(np.sum(worn.mass_per_length_kg_m[:n] * length))
    rho_a = new.mass_per_length_kg_m[0]
    assert mass == pytest.approx(rho_a * (length.sum() - volume.sum() / a0), rel=1e-12)
    assert np.array_equal(worn.ea_N[n:], new.ea_N[n:])  # the messenger and the droppers are not worn


# ------------------------------------------------------------------------------------------------ dynamics
def test_a_worn_spot_raises_the_contact_force_where_the_running_surface_comes_down() -> None:
    """A 10 m stretch worn to the 20 % limit (2.64 mm) at 140..150 m: the panhead, lifted into it, is pressed
    down where the wire's running surface comes back to the new one's, so the filtered contact force over
    150..152 m is higher than on the new line's same stretch."""
    from catsim_core.simulation import simulate
    from catsim_core.statistics import lowpass_zero_phase

    x = [0.0, 138.0, 140.0, 150.0, 152.0, 240.0]
    h = [13.2, 13.2, 10.56, 10.56, 13.2, 13.2]
    forces = []
    for extra in ([], [f"line.worn_wire.x_m={x}", f"line.worn_wire.residual_height_mm={h}"]):
        r = simulate(_scenario(*extra))
        f = lowpass_zero_phase(r.history.contact_force_N[:, 0], 1e-3, 20.0)
        at = (r.history.position_m[:, 0] >= 150.0) & (r.history.position_m[:, 0] <= 152.0)
        forces.append(float(f[at].mean()))
    new, worn = forces
    assert worn > new + 10.0, forces


# ------------------------------------------------------------------------------------------------ inputs
@pytest.mark.parametrize(("override", "key"), [
    ("wear.hardness_MPa=-5", "wear.hardness_MPa"),
    ("wear.limit_percent=100", "wear.limit_percent"),
    ("wear.update_every_passages=0", "wear.update_every_passages"),
    ("wear.wear_coeficient=1e-4", "wear.wear_coeficient"),
    ("wear.traffic=[{speed_km_h = 250.0, share = 0.5}, {speed_km_h = 300.0, share = 0.4}]", "wear.traffic[].share"),
    ("wear.traffic=[{speed_km_h = 250.0, share = 1.0, pantograph = \"DSA\"}]", "wear.traffic[0].pantograph"),
    ("line.worn_wire.residual_height_mm=[13.0, 14.0]", "line.worn_wire.residual_height_mm[1]"),
])
def test_bad_wear_values_give_one_error_naming_the_key(override: str, key: str) -> None:
    extra = ["line.worn_wire.x_m=[0.0, 10.0]"] if override.startswith("line.worn_wire") else []
    with pytest.raises(ParameterError) as err:
        _scenario(*extra, override)
    assert err.value.key == key
    assert str(err.value).startswith(("unknown key " + key, key)) and "\n" not in str(err.value)


def test_a_worn_wire_file_is_read_into_the_scenario(tmp_path) -> None:
    """``[line.worn_wire] file`` is read relative to the scenario, into arrays that scenario_table (what
    build_fmu stages into an FMU) carries without the file."""
    (tmp_path / "wear.csv").write_text("x_m,wear_mm,residual_height_mm\n0,0,13.2\n100,1.0,12.2\n240,0,13.2\n")
    (tmp_path / "worn.toml").write_text(f'base = "{EN50318.as_posix()}"\n[line.worn_wire]\nfile = "wear.csv"\n'
                                        .replace(f'"{EN50318.as_posix()}"', '"en50318_2002"'))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(tmp_path / "worn.toml")
    assert sc.main_line.worn_wire is not None
    assert sc.main_line.worn_wire.residual_height_mm == (13.2, 12.2, 13.2)
    staged = scenario_table(tmp_path / "worn.toml")["line"]["worn_wire"]
    assert staged == {"x_m": [0.0, 100.0, 240.0], "residual_height_mm": [13.2, 12.2, 13.2]}


@pytest.mark.parametrize(("text", "expected"), [
    ("x_m,height_mm\n0,13\n", "no column 'residual_height_mm'"),
    ("x_m,residual_height_mm\n0,13.2\n10,abc\n", "row 3, column residual_height_mm: 'abc'"),
    ("x_m,residual_height_mm\n0,13.2\n10,nan\n", "row 3"),
])
def test_a_bad_worn_wire_file_gives_one_line_naming_file_and_row(tmp_path, text: str, expected: str) -> None:
    (tmp_path / "w.csv").write_text(text)
    (tmp_path / "s.toml").write_text('base = "en50318_2002"\n[line.worn_wire]\nfile = "w.csv"\n')
    with pytest.raises(ParameterError) as err:
        load_scenario(tmp_path / "s.toml")
    assert "line.worn_wire.file = 'w.csv'" in str(err.value) and expected in str(err.value)


# ------------------------------------------------------------------------------------------------ catsim wear
def test_passages_to_the_limit_within_a_cycle_and_beyond() -> None:
    from catsim_core.wear_traffic import _first_limit

    need = np.array([10.0, 6.0, 1.0])
    rate = np.array([1.0, 2.0, 0.0])
    assert _first_limit(need, rate, np.array([True, True, True])) == (3.0, 1)
    assert _first_limit(need, rate, np.array([True, False, False])) == (10.0, 0)
    assert _first_limit(need, rate, np.array([False, False, True])) == (math.inf, -1)


def test_catsim_wear_writes_the_wear_files(tmp_path, capsys) -> None:
    """Two update cycles of one passage each on a three-span line, serially: wear.csv's columns agree with each
    other and with wear.json, the second cycle ran on the worn wire, and the limit is extrapolated."""
    from catsim_core.cli import main

    out = tmp_path / "out"
    args = ["wear", str(EN50318), "--passages", "2", "--out", str(out), "--serial", "--no-plots",
            "--set", "line.n_spans=3", "--set", "operation.end_m=150", "--set", "output.statistics_start_m=60",
            "--set", "output.statistics_end_m=120", "--set", "wear.update_every_passages=1"]
    assert main(args) == 0
    report = json.loads((out / "wear.json").read_text())
    data = np.genfromtxt(out / "wear.csv", delimiter=",", names=True)
    assert data.dtype.names == ("x_m", "wear_per_passage_mm", "wear_mm", "residual_height_mm", "residual_percent")
    np.testing.assert_allclose(data["residual_height_mm"], 13.2 - data["wear_mm"], atol=1e-8)
    np.testing.assert_allclose(data["residual_percent"], 100 * data["residual_height_mm"] / 13.2, atol=1e-8)
    inside = (data["x_m"] >= 60.0) & (data["x_m"] <= 120.0)
    assert report["max_wear_mm"] == pytest.approx(data["wear_mm"][inside].max(), abs=1e-8)
    assert report["passages"] == 2 and len(report["cycles"]) == 2
    assert report["passages_to_limit_basis"].startswith("extrapolated") and report["passages_to_limit"] > 2
    worn_case = next((out / "cycles" / "001" / "cases").iterdir())
    summary = json.loads((worn_case / "summary.json").read_text())
    assert "worn_wire" in summary["inputs"]["line"]
    assert set(report) >= {"passages", "law", "limit_percent", "max_wear_mm", "first_limit_x_m", "passages_to_limit"}
    # again with one cycle into the same folder: the second cycle's folder of the first run would read as this
    # run's; it goes once the new results are written (the first cycle's cases are found cached)
    capsys.readouterr()
    args[args.index("--passages") + 1] = "1"
    assert main(args) == 0
    assert sorted(p.name for p in (out / "cycles").iterdir()) == ["000"]
    assert "removed 1 cycle folder(s) of an earlier run" in capsys.readouterr().out
    assert len(json.loads((out / "wear.json").read_text())["cycles"]) == 1


def test_catsim_wear_refuses_a_bad_key_in_one_line(tmp_path, capsys) -> None:
    from catsim_core.cli import main

    code = main(["wear", str(EN50318), "--passages", "5", "--out", str(tmp_path / "o"), "--serial",
                 "--set", "wear.limit_percent=0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("catsim: error: wear.limit_percent = 0")


def test_a_wire_worn_through_its_section_stops_the_run_with_its_report(tmp_path, capsys) -> None:
    """Ten million passages in two cycles of five: the first wears the 120 mm^2 wire's flat past its nominal
    section. Before, the second cycle's model had no mass and no EA there and failed with 'matrix is not
    positive definite', writing no report; now the run stops after the first cycle, writes its report and says
    where and when (exit 2)."""
    from catsim_core.cli import main

    out = tmp_path / "out"
    args = ["wear", str(EN50318), "--passages", "10000000", "--out", str(out), "--serial", "--no-plots",
            "--set", "line.n_spans=3", "--set", "operation.end_m=150", "--set", "output.statistics_start_m=60",
            "--set", "output.statistics_end_m=120", "--set", "wear.update_every_passages=5000000"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("catsim: error: the contact wire is worn through its nominal section (120 mm^2) at ")
    assert "within passages 1 to 5000000: the run stops after them (asked for 10000000)" in err[-1]
    report = json.loads((out / "wear.json").read_text())
    assert report["passages"] == 5000000 and len(report["cycles"]) == 1 and report["stopped"] == err[-1][15:]
    assert report["max_stress_at_tension_MPa"] is None
    assert (out / "wear.csv").is_file()


def test_a_residual_height_whose_flat_reaches_the_section_is_refused() -> None:
    """The EN 50318 contact wire (13.2 mm, 120 mm^2 nominal, 136.8 mm^2 as a full disc) worn to 2.2 mm kept a
    negative section (the run failed with 'matrix is not positive definite'); the limit is the height where the
    flat's area is 120 mm^2, ``H - h`` with ``segment_area_m2(h) = A_0``."""
    h = float(segment_depth_m(np.array([120e-6]), 13.2e-3)[0])
    lowest = 13.2 - 1e3 * h
    assert segment_area_m2(np.array([h]), 13.2e-3)[0] == pytest.approx(120e-6, rel=1e-12)
    with pytest.raises(ParameterError, match=rf"line.worn_wire.residual_height_mm\[0\] = 2.2 mm is not allowed: > "
                                             rf"{lowest:.3f} mm, where the flat's area reaches the nominal section"):
        _scenario("line.worn_wire.x_m=[100.0, 120.0]", "line.worn_wire.residual_height_mm=[2.2, 2.2]")
    _scenario("line.worn_wire.x_m=[100.0, 120.0]", f"line.worn_wire.residual_height_mm=[{lowest + 0.01}, 5.0]")


def test_at_an_overlap_both_wires_wear_and_share_the_current(tmp_path, capsys) -> None:
    """The overlap's middle span (O2-O3, 180-240 m), where the pantograph carries both contact wires: one passage
    of ``catsim wear`` wears each wire by its own contact force, ``sum over bins = int k F_j / H + k_e I_j^2 R_c /
    V ds`` with the pantograph's current shared in proportion to the forces, ``I_j = I F_j / (F_out + F_in)``
    (a wire alone takes all of it: the electrical term is not counted twice). Before, only the first OCL wore."""
    from catsim_core.cli import main
    from catsim_core.simulation import simulate

    overlap = bundled_scenario("overlap_section")
    sets = ["operation.start_m=170", "operation.end_m=250", "output.statistics_start_m=180",
            "output.statistics_end_m=240"]
    out = tmp_path / "out"
    args = ["wear", str(overlap), "--passages", "1", "--out", str(out), "--serial", "--no-plots"]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    printed = capsys.readouterr().out
    assert "OCL 'out': largest wear" in printed and "OCL 'in': largest wear" in printed
    report = json.loads((out / "wear.json").read_text())
    assert [ln["line"] for ln in report["lines"]] == ["out", "in"] and report["first_limit_line"] in ("out", "in")
    head = next(ln for ln in report["lines"] if ln["line"] == report["first_limit_line"])
    assert report["max_wear_mm"] == head["max_wear_mm"] > 0.0  # the top-level figures are of one line
    assert report["new_wire"] == head["new_wire"] and report["touched_not_worn"] == []
    case = next((out / "cycles" / "000" / "cases").iterdir())
    data = np.loadtxt(case / "passage_wear.csv", delimiter=",", skiprows=1)
    worn = {int(j): data[data[:, 0] == j, 3].sum() for j in (0, 1)}
    # the same passage run directly: each wire's contact force along the contact point's path
    sc = _quiet_load(overlap, sets)
    hist = simulate(sc).history
    w, v = WearParams(), sc.operation.speed_m_s
    s = hist.position_m[:, 0]
    force = np.maximum(hist.line_contact_force_N[:, 0, :2], 0.0)
    total = force.sum(axis=1, keepdims=True)
    current = np.where(total > 0.0, w.current_A * force / np.where(total > 0.0, total, 1.0), 0.0)
    for j in (0, 1):
        rate = np.where(force[:, j] > 0.0, w.wear_coefficient * force[:, j] / w.hardness_Pa
                        + w.electrical_wear_m3_J * current[:, j] ** 2 * w.contact_resistance_ohm / v, 0.0)
        assert worn[j] == pytest.approx(np.trapezoid(rate, s), rel=1e-9)
    both = (force > 0.0).all(axis=1)
    assert both.mean() > 0.5  # the middle span: mostly on both wires
    # had each wire taken the whole current while both touch, the electrical wear there would be higher
    naive = sum(np.trapezoid(np.where(force[:, j] > 0.0, w.electrical_wear_m3_J * w.current_A ** 2
                                      * w.contact_resistance_ohm / v, 0.0), s) for j in (0, 1))
    shared = sum(np.trapezoid(np.where(force[:, j] > 0.0, w.electrical_wear_m3_J * current[:, j] ** 2
                                       * w.contact_resistance_ohm / v, 0.0), s) for j in (0, 1))
    assert shared < 0.75 * naive
    assert (out / "wear.csv").is_file() and (out / "wear_in.csv").is_file()


def _quiet_load(path, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario(path, overrides=overrides)


def test_on_a_crossing_the_run_tracks_wire_wears_and_the_other_is_named(tmp_path, capsys) -> None:
    """The crossing case: the pantograph runs on the side line's track and touches the main line's wire near the
    crossing. The side line's bins are its built stations, with the crossing clamp's extra one (the layout's
    own stations lacked it, and the first passage failed with 'its bins ... are not those of the wire's
    mesh'); the main wire is not worn (its contact runs along another track) and the run says so in one
    warning line and in wear.json."""
    from catsim_core.cli import main

    out = tmp_path / "out"
    code = main(["wear", str(bundled_scenario("koyama2021_crossing")), "--passages", "1", "--out", str(out),
                 "--serial", "--no-plots"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    report = json.loads((out / "wear.json").read_text())
    assert [ln["line"] for ln in report["lines"]] == ["side"] and report["touched_not_worn"] == ["main"]
    warned = [ln for ln in captured.err.splitlines() if ln.startswith("catsim: warning: the pantographs touched")]
    assert len(warned) == 1 and "OCL 'main', which is not on their track" in warned[0], captured.err
    assert report["max_wear_mm"] > 0.0


def test_a_rerun_into_the_folder_replaces_the_earlier_runs_own_files_only(tmp_path, capsys) -> None:
    """The overlap worn (wear.csv and wear_in.csv, with plots), then the crossing worn into the same folder: the
    overlap's wear_in.csv and wear_in.png went on reading as this run's. wear.json now lists the files a run
    wrote, and a later run removes those it does not write again; a user's own wear_notes.csv stays. --serial
    with --workers is refused (the workers were ignored)."""
    from catsim_core.cli import main

    out = tmp_path / "out"
    (out).mkdir()
    (out / "wear_notes.csv").write_text("mine\n")
    short = ["--set", "operation.start_m=170", "--set", "operation.end_m=250", "--set", "output.statistics_start_m=180",
             "--set", "output.statistics_end_m=240"]
    assert main(["wear", str(bundled_scenario("overlap_section")), "--passages", "1", "--out", str(out), "--serial",
                 *short]) == 0
    first = json.loads((out / "wear.json").read_text())["files"]
    assert {"wear.csv", "wear_in.csv"} <= set(first) and (out / "wear_in.csv").is_file()
    assert main(["wear", str(bundled_scenario("koyama2021_crossing")), "--passages", "1", "--out", str(out),
                 "--serial", "--no-plots"]) == 0
    assert not (out / "wear_in.csv").exists() and not (out / "wear_in.png").exists() and not (out / "wear.png").exists()
    assert (out / "wear_notes.csv").read_text() == "mine\n"
    assert json.loads((out / "wear.json").read_text())["files"] == ["wear.csv"]
    capsys.readouterr()
    assert main(["wear", str(EN50318), "--passages", "1", "--out", str(out), "--serial", "--workers", "2"]) == 2
    assert "--serial runs the passages in this process; --workers would start local workers" in capsys.readouterr().err
