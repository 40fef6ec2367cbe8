"""The static state against the design (catsim_core.static_state): tensions, heights, blow-off, working width."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from catsim_core.model import build_model
from catsim_core.scenario import SpeedWarning, bundled_scenario, load_scenario
from catsim_core.static_state import WorkingWidthWarning, evaluate_static_state, warn_static_state

EN = bundled_scenario("en50318_2002")


INSTALLED = 'line.contact_wire_rest_shape="installed"'
"""The design polyline free of bending: the static state is then the form-finding's to the solver's tolerance
(a straight wire's rounding of the corners, up to 0.27 mm vertically and 0.54 mm laterally, is
tests/test_physics_rest_shape.py's)."""


def _state(path=EN, overrides=()):
    scenario = load_scenario(path, list(overrides))
    return evaluate_static_state(scenario, build_model(scenario))


def test_without_temperature_change_or_wind_the_static_state_is_the_design() -> None:
    state = _state(overrides=[INSTALLED])
    assert [(w.wire, w.installation_tension_N) for w in state.wires] == [("contact_wire", 20000.0),
                                                                         ("messenger", 16000.0)]
    for w in state.wires:
        assert w.tension_N == pytest.approx(w.installation_tension_N, rel=1e-7)
        assert np.abs(w.height_change_m).max() < 1e-7
        assert np.abs(w.lateral_displacement_m).max() < 1e-7
        s = w.summary()
        assert s["support_x_m"] == pytest.approx(60.0 * np.arange(11))
        assert s["midspan_x_m"] == pytest.approx(30.0 + 60.0 * np.arange(10))


def test_en50318_line_keeps_the_wire_inside_the_working_width_and_does_not_warn() -> None:
    """Stagger +/-0.2 m against the 0.6 m half width of the 1.2 m collector strip."""
    state = _state(overrides=[INSTALLED])
    (check,) = state.working_width
    assert check.allowed_half_width_m == 0.6
    assert np.nanmax(np.abs(check.lateral_offset_m)) == pytest.approx(0.2, abs=1e-9)
    assert check.excursions == ()
    assert state.warnings() == []
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorkingWidthWarning)
        warn_static_state(state)


def test_a_stagger_beyond_the_working_width_warns_at_every_support_of_the_run() -> None:
    """+/-0.7 m at the supports: the wire is outside the 0.6 m half width around each support the
    pantograph passes (the run is 30 to 570 m, so the supports at 60 .. 540 m), by 0.1 m at most."""
    stagger = [0.7 * (-1) ** k for k in range(11)]
    state = _state(overrides=[f"line.stagger_at_supports_m={stagger}", INSTALLED])
    (check,) = state.working_width
    e = check.excursions
    assert [x.position_m for x in e] == pytest.approx(60.0 * np.arange(1, 10), abs=1e-6)
    assert [x.lateral_offset_m for x in e] == pytest.approx(stagger[1:10], abs=1e-6)
    # straight chords from +0.7 to -0.7 m over 60 m: outside within 60 * 0.1 / 1.4 m either side of a support
    # (to the nearest of the 0.25 m grid points)
    assert [x.end_m - x.start_m for x in e] == pytest.approx(np.full(9, 2 * 60.0 * 0.1 / 1.4), abs=0.5)
    with pytest.warns(WorkingWidthWarning) as caught:
        warn_static_state(state)
    (message,) = [str(w.message) for w in caught]
    assert message.startswith("EN 50318 two-mass: in the static state the contact wire of line "
                              "'EN_50318_2002_reference_catenary' is ")
    assert "from the pantograph's centreline at " in message
    assert "outside the panhead's working half width 0.600 m" in message
    assert message.endswith("; 8 more stretches outside")


def test_a_strong_cross_wind_blows_the_wire_out_of_the_working_width_at_mid_span() -> None:
    state = _state(overrides=["environment.cross_wind_speed_m_s=60"])
    (check,) = state.working_width
    assert check.excursions, "60 m/s blows the wire about 0.6 m off"
    for e in check.excursions:
        assert e.lateral_offset_m > 0.6  # blown to +Y, the wind's direction
        assert 30.0 <= e.start_m <= e.position_m <= e.end_m <= 570.0
    with pytest.warns(WorkingWidthWarning, match=r"is \+0\.6\d\d m from the pantograph's centreline"):
        warn_static_state(state)


def test_a_trailing_pantograph_is_checked_over_its_own_run() -> None:
    """The trailing pantograph 200 m behind runs from -170 .. 370 m: 0 .. 370 m of it is over the line."""
    two_mass = "masses_kg = [7.2, 15.0], stiffnesses_N_m = [4200.0, 50.0], dampings_Ns_m = [10.0, 90.0], " \
               "static_uplift_N = 120.0"
    pans = f'[{{name = "lead", {two_mass}}}, {{name = "trail", offset_m = 200.0, collector_width_m = 0.3, {two_mass}}}]'
    state = _state(overrides=[f"pantographs={pans}", "operation.start_m=200"])
    lead, trail = state.working_width
    assert lead.position_m[0] == 200.0 and lead.position_m[-1] == 570.0
    assert np.isfinite(trail.lateral_offset_m[trail.position_m >= 0.0]).all()
    assert trail.position_m.min() >= 0.0 and trail.position_m.max() == pytest.approx(370.0)
    # the 0.3 m strip of the trailing one (half width 0.15 m) loses the 0.2 m stagger at 0, 60, ... 360 m
    assert [e.position_m for e in trail.excursions] == pytest.approx(60.0 * np.arange(7), abs=1e-6)
    assert lead.excursions == ()


def test_a_train_at_or_above_the_static_wave_speed_is_refused_and_one_above_70_percent_after_the_loader_warns():
    """60 K warmer between fixed ends: 6.8 kN left, a static wave speed of 255 km/h. At 300 km/h (118 %) the run
    came out with 67 % contact loss after only a warning; it is refused like a speed above the nominal wave speed.
    At 320 km/h and +40 K the loader warns of 73 % of the nominal wave speed, and the static 99 % was not warned
    of at all (the static warning waited for a nominal ratio below 70 %); now it is."""
    from catsim_core.params import ParameterError

    hot = _state(overrides=["operation.end_m=380", "environment.temperature_change_K=60"])
    c_km_h = 3.6 * np.sqrt(hot.wires[0].tension_N.mean() / 1.35)
    assert 300 > c_km_h
    with pytest.raises(ParameterError, match=rf"operation.speed_km_h = 300.0 km/h is not allowed: below the wave "
                                             rf"speed of the contact wire of line .* at its static tension, "
                                             rf"{c_km_h:.0f} km/h"):
        hot.check_speed()
    with pytest.warns(SpeedWarning, match="is 73 % of the contact wire's wave speed"):  # the loader's, nominal
        warm = _state(overrides=["operation.end_m=380", "operation.speed_km_h=320",
                                 "environment.temperature_change_K=40"])
    warm.check_speed()
    (speed,) = [m for c, m in warm.warnings() if c is SpeedWarning]
    c_km_h = 3.6 * np.sqrt(warm.wires[0].tension_N.mean() / 1.35)
    assert f"320 km/h is {100 * 320 / c_km_h:.0f} % of the wave speed" in speed and 0.7 * c_km_h < 320 < c_km_h
    # the loader's 73 % alone, without a second line for the static tension a sag lowers by a few newtons
    with pytest.warns(SpeedWarning, match="is 73 % of the contact wire's wave speed"):
        assert _state(overrides=["operation.end_m=380", "operation.speed_km_h=320"]).warnings() == []


def test_at_the_crossing_the_nearest_wire_counts_and_the_side_wire_leaving_to_its_anchor_does_not_warn() -> None:
    """Koyama et al. (2021) crossing: the side wire runs out to its anchor 2.2 m right of the main track
    while the panhead takes the main wire; the nearest wire stays within the 0.55 m half width of the
    Shinkansen-type panhead (1.1 m strips), at most about 0.43 m off where the wires cross."""
    state = _state(bundled_scenario("koyama2021_crossing"))
    (check,) = state.working_width
    assert check.track == "side" and check.allowed_half_width_m == pytest.approx(0.55)
    assert check.excursions == ()
    s = check.summary()
    assert s["largest_lateral_offset_line"] == "main"
    assert s["largest_lateral_offset_at_m"] == pytest.approx(120.0, abs=1.0)
    # on the turnout route first the side wire is nearest, beyond the crossing the main one
    names = np.array(check.line_names)[check.line]
    assert set(names[check.position_m < 110.0]) == {"side"} and set(names[check.position_m > 125.0]) == {"main"}
    assert {(w.line, w.wire) for w in state.wires} == {(ln, wire) for ln in ("main", "side")
                                                         for wire in ("contact_wire", "messenger")}


def test_a_warm_line_with_fixed_ends_warns_that_300_km_h_is_85_percent_of_its_static_wave_speed() -> None:
    """The nominal 20 kN gives 438 km/h (68 %): no warning when loading. 30 K warmer between fixed ends the
    contact wire carries 13.1 kN, whose wave speed sqrt(T / rho_A) is 354 km/h."""
    state = _state(overrides=["environment.temperature_change_K=30"])
    (speed,) = [m for c, m in state.warnings() if c is SpeedWarning]
    T = state.wires[0].tension_N.mean()
    c_km_h = 3.6 * np.sqrt(T / 1.35)
    assert f"is {100 * 300 / c_km_h:.0f} % of the wave speed of the contact wire of line " in speed
    assert f"{c_km_h:.0f} km/h" in speed and "is 85 %" in speed
    with pytest.warns(SpeedWarning, match="at its static tension"):
        warn_static_state(state)
    assert _state(overrides=["environment.temperature_change_K=-30"]).warnings() == []
