"""A line from measured geometry (catsim_core/ocl/measured.py): the file's checks, the fit, its warnings, its report."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from catsim_core.fem.model import DOF_PER_NODE
from catsim_core.model import build_model
from catsim_core.ocl.measured import MeasuredGeometryWarning
from catsim_core.params import ParameterError
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.static_state import evaluate_static_state

SHORT = ["line.n_spans=4", "operation.start_m=30.0", "operation.end_m=40.0", "output.statistics_start_m=30.0",
         "output.statistics_end_m=40.0", 'line.contact_wire_rest_shape="installed"']
"""The EN 50318 line cut to 4 spans (240 m) and a 10 m run: the tests need its static state only, and take it
with the design polyline free of bending, so that it is the form-finding's (a straight wire rounds the corners
by up to 0.27 mm vertically and 0.54 mm laterally: tests/test_physics_rest_shape.py)."""
HEADER = "x_m,contact_wire_height_m,stagger_m,messenger_height_m"


def _static_wires(model):
    """Static contact wire and messenger node positions (m) of the main line, (n_st, 3) each."""
    xyz = model.network.structure.positions_m + model.static.u.reshape(-1, DOF_PER_NODE)[:, :3]
    return xyz[model.ocl.contact_nodes], xyz[model.ocl.messenger_nodes]


@pytest.fixture(scope="module")
def design():
    """The 4-span EN 50318 line as designed: its model and its static wires."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT))
    return model, *_static_wires(model)


def _samples(x_st, contact, messenger, rng, n=900, gaps=(), noise_m=0.0):
    """Samples of the static wires at unequal, random positions (m), without those inside ``gaps``."""
    xs = np.sort(rng.uniform(0.0, x_st[-1], n))
    for a, b in gaps:
        xs = xs[(xs < a) | (xs > b)]
    return np.column_stack([xs, np.interp(xs, x_st, contact[:, 2]) + rng.normal(0.0, noise_m, len(xs)),
                            np.interp(xs, x_st, contact[:, 1]), np.interp(xs, x_st, messenger[:, 2])])


def _write(path: Path, rows: np.ndarray, header: str = HEADER) -> Path:
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.9f")
    return path


def _measured(path: Path, *extra: str):
    """The 4-span line form-found to the file ``path``, with the warnings it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = load_scenario(bundled_scenario("en50318_2002"), [*SHORT, f'line.measured.file="{path}"', *extra])
        model = build_model(sc)
    return sc, model, [w for w in caught if issubclass(w.category, MeasuredGeometryWarning)]


def test_a_line_built_from_its_own_static_profile_is_the_design_line(design, tmp_path):
    """The design line's static wires sampled at 900 random positions: the line form-found to them has the design's
    static heights within 0.1 mm, its staggers within 0.1 mm and its dropper lengths within 0.1 mm."""
    model, contact, messenger = design
    rows = _samples(model.contact_x_m, contact, messenger, np.random.default_rng(3))
    _, fitted, caught = _measured(_write(tmp_path / "own.csv", rows))
    c2, _ = _static_wires(fitted)
    assert np.max(np.abs(c2[:, 2] - contact[:, 2])) < 1e-4
    assert np.max(np.abs(c2[:, 1] - contact[:, 1])) < 1e-4
    assert np.max(np.abs(fitted.ocl.dropper_length_m - model.ocl.dropper_length_m)) < 1e-4
    assert len(fitted.ocl.measured.undetermined_droppers) == 0 and caught == []


def test_a_dropper_without_samples_keeps_its_design_length_and_is_listed(design, tmp_path):
    """No sample within 2 m of the dropper at 150 m (a 5 m gap): it keeps its design length (within 0.1 mm), is
    the one undetermined dropper, is warned about, and summary's measured_fit lists it."""
    model, contact, messenger = design
    rows = _samples(model.contact_x_m, contact, messenger, np.random.default_rng(4), gaps=[(147.5, 152.5)])
    sc, fitted, caught = _measured(_write(tmp_path / "gap.csv", rows))
    x_d = fitted.contact_x_m[fitted.ocl.dropper_station]
    k = int(np.argmin(np.abs(x_d - 150.0)))
    assert list(fitted.ocl.measured.undetermined_droppers) == [k]
    assert fitted.ocl.dropper_length_m[k] == pytest.approx(model.ocl.dropper_length_m[k], abs=1e-4)
    assert len(caught) == 1 and "150.00" in str(caught[0].message)
    fit = evaluate_static_state(sc, fitted).summary()["measured_fit"]
    assert [(d["dropper"], d["span"], d["x_m"]) for d in fit["undetermined_droppers"]] == [(k, 2, 150.0)]


def test_the_fitted_heights_match_a_noisy_measurement_within_its_noise(design, tmp_path):
    """Heights with 3 mm rms of noise: the static wire of the fitted line is off the samples by the noise (rms 3 mm
    within 10 %), and off the true wire by far less (rms below 1 mm: about 1000 samples on 40 attachments);
    summary's measured_fit has the rms, the max and one entry per span."""
    model, contact, messenger = design
    sigma = 0.003
    rows = _samples(model.contact_x_m, contact, messenger, np.random.default_rng(5), n=1000, noise_m=sigma)
    sc, fitted, _ = _measured(_write(tmp_path / "noisy.csv", rows))
    c2, _ = _static_wires(fitted)
    assert np.sqrt(np.mean((c2[:, 2] - contact[:, 2]) ** 2)) < sigma / 3
    fit = evaluate_static_state(sc, fitted).summary()["measured_fit"]
    assert fit["rms_mm"] == pytest.approx(1e3 * sigma, rel=0.1)
    assert fit["max_mm"] >= fit["rms_mm"] and [s["span"] for s in fit["per_span"]] == [0, 1, 2, 3]
    assert all(s["rms_mm"] == pytest.approx(1e3 * sigma, rel=0.25) for s in fit["per_span"])


def test_a_short_dropper_is_found_30_mm_short():
    """The EN 50318 line with its dropper at 270 m 30 mm short (make_en50318_measured.as_built, a static solve
    of the changed structure, not the fit), sampled without noise: the fit finds that dropper 30 mm shorter than
    designed (within 3 mm: the stretch of the dropper under its larger pull) and no other off by more than 3 mm."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_measured", Path(bundled_scenario("en50318_2002")).parent
                                                  / "make_en50318_measured.py")
    make = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(make)  # type: ignore[union-attr]
    x, contact, messenger = make.as_built(("dropper_short",))
    xs = np.arange(0.3, 600.0, 0.5)
    rows = np.column_stack([xs, np.interp(xs, x, contact[:, 2]), np.interp(xs, x, contact[:, 1]),
                            np.interp(xs, x, messenger[:, 2])])
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sc = load_scenario(bundled_scenario("en50318_2002"), [f'line.measured.file="{_write(Path(tmp) / "a.csv", rows)}"'])
        fitted = build_model(sc)
    change = fitted.ocl.dropper_length_m - fitted.ocl.measured.design_dropper_length_m
    k = int(np.argmin(np.abs(fitted.contact_x_m[fitted.ocl.dropper_station] - 270.0)))
    assert change[k] == pytest.approx(-0.030, abs=0.003)
    assert np.max(np.abs(np.delete(change, k))) < 0.003


def test_a_height_step_between_droppers_and_a_stagger_beyond_the_limit_are_warned(design, tmp_path):
    """A 20 mm step in the measured heights at 100 m (between the droppers at 96.5 and 103 m, which a taut wire
    cannot follow) and staggers of 0.45 m from 200 to 201 m (beyond the 0.4 m limit): one warning each, naming
    the position and the size."""
    model, contact, messenger = design
    rows = _samples(model.contact_x_m, contact, messenger, np.random.default_rng(6))
    rows[rows[:, 0] > 100.0, 1] += 0.020
    rows[(rows[:, 0] > 200.0) & (rows[:, 0] < 201.0), 2] = 0.45
    _, _, caught = _measured(_write(tmp_path / "step.csv", rows))
    texts = [str(w.message) for w in caught]
    heights = [t for t in texts if "contact wire height" in t]
    staggers = [t for t in texts if "stagger" in t]
    assert len(heights) >= 1 and len(staggers) == 1
    position = float(heights[0].split(" at ")[1].split(" m ")[0])
    assert abs(position - 100.0) < 3.0 and "mm" in heights[0]
    assert "+0.450 m" in staggers[0]


@pytest.mark.parametrize(("change", "expected"), [
    ("header", "missing column stagger_m"),
    ("unit", "column 'x' has no unit"),
    ("nan", "is not a finite number"),
    ("order", "is not greater than the row before"),
    ("off", "is off the line"),
])
def test_a_bad_file_is_one_error_naming_the_file_the_row_and_what_is_wrong(tmp_path, change, expected):
    """Missing column, a unit absent from the header, NaN, x not increasing, a point off the line: each one
    ParameterError (one line) naming the key, the file, the row (its line in the file) and what is wrong."""
    rows = ["# a comment", HEADER, "1.0,5.30,0.20,6.5", "2.0,5.29,0.19,6.5", "3.0,5.28,0.18,6.5"]
    if change == "header":
        rows[1] = "x_m,contact_wire_height_m,messenger_height_m"
        row = 2
    elif change == "unit":
        rows[1] = "x,contact_wire_height_m,stagger_m,messenger_height_m"
        row = 2
    elif change == "nan":
        rows[3] = "2.0,nan,0.19,6.5"
        row = 4
    elif change == "order":
        rows[4] = "1.5,5.28,0.18,6.5"
        row = 5
    else:
        rows[4] = "900.0,5.28,0.18,6.5"
        row = 5
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(rows) + "\n")
    scenario = tmp_path / "bad.toml"
    scenario.write_text('base = "en50318_2002"\n[line.measured]\nfile = "bad.csv"\n')
    with pytest.raises(ParameterError) as err:
        load_scenario(scenario)
    text = str(err.value)
    assert "\n" not in text and text.startswith("line.measured.file")
    assert f"{path}, row {row}" in text and expected in text and str(scenario) in text


def test_the_file_is_found_relative_to_the_scenario_that_names_it(design, tmp_path):
    """A scenario in another folder that starts from the one naming the file (base = "../a/line.toml") finds the
    file beside that one, and ``--set`` of a value leaves it so."""
    model, contact, messenger = design
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _write(tmp_path / "a" / "heights.csv", _samples(model.contact_x_m, contact, messenger, np.random.default_rng(7)))
    (tmp_path / "a" / "line.toml").write_text('base = "en50318_2002"\n[line.measured]\nfile = "heights.csv"\n')
    (tmp_path / "b" / "run.toml").write_text('base = "../a/line.toml"\n[operation]\nspeed_km_h = 250.0\n')
    sc = load_scenario(tmp_path / "b" / "run.toml", ["line.measured.height_tolerance_m=0.02"])
    assert Path(sc.main_line.measured.file) == (tmp_path / "a" / "heights.csv").resolve()


def test_a_mass_on_the_contact_wire_is_in_the_model_and_the_design_stays_in_balance():
    """[[line.contact_wire_masses]]: 2.5 kg at 333.25 m is a station with 2.5 kg more on its contact wire node, and
    form-finding carries its weight: the static wire stays on its design heights (within 0.01 mm)."""
    sc = load_scenario(bundled_scenario("en50318_2002"),
                       ["line.contact_wire_masses=[{x_m = 333.25, mass_kg = 2.5}]", SHORT[-1]])
    model = build_model(sc)
    plain = build_model(load_scenario(bundled_scenario("en50318_2002"), [SHORT[-1]]))
    k = int(np.argmin(np.abs(model.contact_x_m - 333.25)))
    assert model.contact_x_m[k] == pytest.approx(333.25)
    node = model.ocl.contact_nodes[k]
    assert model.network.structure.point_mass[node, 2] == pytest.approx(2.5)
    assert model.network.structure.point_mass.sum() == pytest.approx(plain.network.structure.point_mass.sum() + 7.5)
    c, _ = _static_wires(model)
    assert np.max(np.abs(c[:, 2] - model.ocl.design_contact_height_m)) < 1e-5


def test_catsim_run_writes_the_measured_fit(tmp_path):
    """``catsim run`` on the shipped measured scenario (a 10 m run): summary.json has static.measured_fit with its
    keys, the rms near the data set's 2 mm noise, the dropper at 150 m undetermined, and measured_fit.png."""
    from catsim_core import cli, plotting

    code = cli.main(["run", str(bundled_scenario("en50318_measured")), "--out", str(tmp_path),
                     "--set", "operation.end_m=40.0", "--set", "output.statistics_end_m=40.0",
                     "--set", "output.statistics_start_m=30.0"])
    assert code == 0
    fit = json.loads((tmp_path / "summary.json").read_text())["static"]["measured_fit"]
    assert {"rms_mm", "max_mm", "per_span", "undetermined_droppers"} <= set(fit)
    assert 1.5 < fit["rms_mm"] < 2.5 and len(fit["per_span"]) == 10
    assert [d["x_m"] for d in fit["undetermined_droppers"]] == [150.0]
    assert (tmp_path / "measured_fit.png").is_file() == plotting.plots_available()
