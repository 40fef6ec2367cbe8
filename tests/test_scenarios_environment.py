"""The shipped environment scenarios: the EN 50318 line at +/-30 K and in a 25 m/s cross wind (each a small
file on the reference, ``base = "en50318_2002"``), and the curve R 2000 m at 200 km/h.

Static checks compare the static state (catsim_core.static_state) with closed forms; the dynamic checks are
short passages (``operation.end_m`` overrides) whose figures must be plausible: the mean contact force is the
mean applied uplift when the pantograph does not lose contact (momentum balance), the line stays at rest
ahead of the pantograph, the uplift at the supports stays within the EN 50318 range's order.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from catsim_core import wires
from catsim_core.model import build_model
from catsim_core.params import ParameterError
from catsim_core.scenario import SpeedWarning, bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.static_state import WorkingWidthWarning, evaluate_static_state

EN = "en50318_2002"
DERIVED = {"en50318_2002_plus30K": {"temperature_change_K": 30.0},
           "en50318_2002_minus30K": {"temperature_change_K": -30.0},
           "en50318_2002_crosswind25": {"cross_wind_speed_m_s": 25.0}}
CURVE = "curve_r2000_200kmh"


def _state(name: str, overrides=()):
    scenario = load_scenario(bundled_scenario(name), list(overrides))
    return evaluate_static_state(scenario, build_model(scenario))


def _wire(state, wire: str):
    (w,) = [w for w in state.wires if w.wire == wire]
    return w


# -- the base mechanism -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(DERIVED))
def test_derived_scenario_is_the_reference_with_only_its_environment_changed(name: str) -> None:
    base = load_scenario(bundled_scenario(EN))
    derived = load_scenario(bundled_scenario(name))
    expected = replace(base, environment=replace(base.environment, **DERIVED[name]),
                       description=derived.description)
    assert derived == expected
    assert derived.description != base.description


def test_base_file_relative_to_the_scenario_tables_merge_and_arrays_replace(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.toml").write_text(
        'base = "en50318_2002"\n[line]\nn_spans = 4\n[line.contact_wire]\ntension_N = 25000.0\n'
        '[operation]\nend_m = 200.0\n[output]\nstatistics_start_m = 100.0\nstatistics_end_m = 160.0\n')
    (tmp_path / "derived.toml").write_text(
        'base = "sub/mine.toml"\n[line.dropper]\npositions_m = [10.0, 30.0, 50.0]\n')
    sc = load_scenario(tmp_path / "derived.toml", ["line.n_spans=5"])  # overrides come last
    ref = load_scenario(bundled_scenario(EN))
    assert sc.line.n_spans == 5
    assert sc.line.contact_wire.tension_N == 25000.0
    assert sc.line.contact_wire.type == ref.line.contact_wire.type  # the rest of the table is the base's
    assert sc.line.dropper.positions_m == (10.0, 30.0, 50.0)  # an array replaces the base's
    assert sc.line.dropper.clamp_stiffness_N_m == ref.line.dropper.clamp_stiffness_N_m
    assert sc.pantographs == ref.pantographs


def test_a_cycle_of_bases_and_a_bad_base_are_one_clear_error(tmp_path) -> None:
    (tmp_path / "a.toml").write_text('base = "b.toml"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\n')
    with pytest.raises(ParameterError, match=r"base = 'a.toml': scenario files name each other as base in a "
                                             r"cycle \(a.toml -> b.toml -> a.toml\)"):
        load_scenario(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text("base = 3\n")
    with pytest.raises(ParameterError, match="base = 3 has the wrong type: must be the name of a shipped scenario"):
        load_scenario(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text('base = "en50318_2003"\n')
    with pytest.raises(ParameterError, match="base = 'en50318_2003': no bundled scenario 'en50318_2003'; known: "
                                             ".*en50318_2002"):
        load_scenario(tmp_path / "d.toml")
    (tmp_path / "e.toml").write_text('base = "missing.toml"\n')
    with pytest.raises(ParameterError, match="base = 'missing.toml': scenario file not found: .*missing.toml"):
        load_scenario(tmp_path / "e.toml")


# -- temperature ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, dT", [("en50318_2002_plus30K", 30.0), ("en50318_2002_minus30K", -30.0)])
def test_fixed_terminations_change_the_contact_wire_tension_by_minus_ea_alpha_dt(name: str, dT: float) -> None:
    """Within 3 % of the tension, as tests/test_physics_thermal.py on the same line: the sag takes up a
    little of the length change. The messenger, hanging in a far deeper sag, changes less than its
    ``EA alpha dT``; the contact wire sinks at mid-span when warm and rises when cold."""
    sc = load_scenario(bundled_scenario(name))
    state = _state(name)
    cw = _wire(state, "contact_wire")
    p = sc.line.contact_wire.resolved()
    T0, EA, alpha = sc.line.contact_wire.tension_N, p.ea_N, p.thermal_expansion_1_K
    summary = cw.summary()
    assert summary["installation_tension_N"] == T0
    assert summary["static_tension_mean_N"] == pytest.approx(T0 - EA * alpha * dT, rel=0.03)
    assert summary["tension_change_N"] == pytest.approx(summary["static_tension_mean_N"] - T0)
    ms = _wire(state, "messenger").summary()
    pm = sc.line.messenger.resolved()
    assert 0.0 < ms["tension_change_N"] / (-pm.ea_N * pm.thermal_expansion_1_K * dT) < 1.0
    mid = np.array(summary["height_change_at_midspans_m"])
    assert np.all(np.sign(mid) == -np.sign(dT)) and np.abs(mid).min() > 0.05
    # the soft steady arms (300 N/m) let the contact wire follow at the supports, by less than at mid-span;
    # the messenger supports (5e4 N/m) hold the messenger within a millimetre
    support = np.array(summary["height_change_at_supports_m"])[1:-1]
    assert np.all(np.sign(support) == -np.sign(dT)) and np.abs(support).max() < np.abs(mid).min()
    assert np.abs(ms["height_change_at_supports_m"]).max() < 1e-3


# -- wind ----------------------------------------------------------------------------------------------------


def test_cross_wind_blows_the_contact_wire_off_between_the_two_wires_own_q_l2_over_8_t() -> None:
    """Bounds on the mid-span blow-off. Each wire alone would take ``y_i = q_i x (L - x) / (2 T_i)``; the
    droppers tie them by a positive lateral stiffness k. With ``e = y_m - y_c``, ``-e'' + k (1/T_m + 1/T_c) e
    = q_m / T_m - q_c / T_c``, so by the maximum principle e has the sign of ``q_m/T_m - q_c/T_c`` (> 0
    here); then ``-T_c y_c'' = q_c + k e >= q_c`` and ``-T_m y_m'' = q_m - k e <= q_m`` give
    ``q_c L^2 / (8 T_c) <= y_c <= y_m <= q_m L^2 / (8 T_m)`` at mid-span. The wind on the droppers and the
    supports' lateral give (1e6 N/m against 300 N) add below a millimetre."""
    sc = load_scenario(bundled_scenario("en50318_2002_crosswind25"))
    state = _state("en50318_2002_crosswind25")
    env, L = sc.environment, sc.line.span_length_m
    rho, v, Cd = env.air_density_kg_m3, env.cross_wind_speed_m_s, env.wire_drag_coefficient
    bounds = []
    for wire in ("contact_wire", "messenger"):
        d = wires.wire_type(getattr(sc.line, wire).type).diameter_m
        q = rho * v**2 * Cd * d / 2
        T = _wire(state, wire).tension_N.mean()
        bounds.append(q * L**2 / (8 * T))
    lower, upper = bounds  # 0.113 m and 0.149 m
    y_c = np.array(_wire(state, "contact_wire").summary()["lateral_displacement_at_midspans_m"])
    y_m = np.array(_wire(state, "messenger").summary()["lateral_displacement_at_midspans_m"])
    assert np.all(lower - 1e-3 <= y_c) and np.all(y_c <= y_m) and np.all(y_m <= upper + 1e-3)
    summary = _wire(state, "contact_wire").summary()
    # the largest blow-off is at a mid-span, or (a straight wire rounding the droppers' corners in plan by
    # micrometres) within an element of one
    assert summary["lateral_displacement_max_m"] == pytest.approx(y_c.max(), abs=1e-5)
    assert np.min(np.abs(np.array(summary["midspan_x_m"]) - summary["lateral_displacement_max_at_m"])) <= (
        sc.solver.element_length_m + 1e-9)
    # the stagger 0.2 m plus the blow-off near the supports stays inside the 0.6 m half width
    (check,) = state.working_width
    assert check.excursions == () and np.nanmax(np.abs(check.lateral_offset_m)) < 0.25


# -- the curve -----------------------------------------------------------------------------------------------


def test_curve_stagger_is_plus_minus_0_2_m_from_the_canted_pantograph_and_the_chords_reach_0_22_m() -> None:
    """At every support in the run the wire is +/-0.2 m from the pantograph's centreline (the layout
    put it there through d = a cos(phi) + H sin(phi)); on the circle the chord from +0.2 to -0.2 m reaches
    max_x (0.2 - 0.4 x/L + 4 v' x (L - x)/L^2) inside. Seen from the pantograph, ``a = d cos(phi) -
    h sin(phi)``, the chord's versine L^2 / (8 R) counts with cos(phi), and the pre-sag p, which lowers the
    wire, moves it inwards by p sin(phi): v' = L^2 / (8 R) cos(phi) + p sin(phi)."""
    sc = load_scenario(bundled_scenario(CURVE))
    model = build_model(sc)
    state = evaluate_static_state(sc, model)
    (check,) = state.working_width
    assert check.excursions == ()
    support_x = model.contact_x_m[model.ocl.support_station]
    inside = (support_x >= sc.operation.start_m) & (support_x <= sc.operation.end_m)
    at = np.searchsorted(check.position_m, support_x[inside])
    assert check.position_m[at] == pytest.approx(support_x[inside], abs=1e-6)
    assert check.lateral_offset_m[at] == pytest.approx(0.2 * (-1.0) ** np.arange(2, 2 + inside.sum()), abs=1e-3)
    R, L, presag, sin_phi = 2000.0, sc.line.span_length_m, sc.line.presag_m, 0.15 / 1.5
    v = L**2 / (8 * R) * math.sqrt(1.0 - sin_phi**2) + presag * sin_phi
    x = np.linspace(0.0, L, 10001)
    peak = np.max(0.2 - 0.4 * x / L + 4 * v * x * (L - x) / L**2)
    circle = check.position_m > 300.0
    assert np.nanmax(check.lateral_offset_m[circle]) == pytest.approx(peak, abs=1e-3)
    assert np.nanmin(check.lateral_offset_m[circle]) == pytest.approx(-0.2, abs=1e-3)


def test_curve_steady_arms_all_pull_outwards_on_the_circle() -> None:
    """Inward pull of the curve T L / R = 500 N against at most 320 N of zig-zag: every arm on the circle
    pulls the contact wire outwards (to the right of this left-hand curve) by about 180 N or 820 N."""
    sc = load_scenario(bundled_scenario(CURVE))
    model = build_model(sc)
    ocl = model.ocl
    n_d, n_sup = len(ocl.dropper_clamps), len(ocl.support_station)
    arm = ocl.structure.springs.preload_N[n_d:n_d + n_sup]
    x = ocl.station_x_m[ocl.support_station]
    left = model.track.frame(x, cant=False)[:, :, 1]
    pull = np.einsum("ij,ij->i", arm, left)[(x > 300.0) & (x < x[-1])]  # the anchor holds one span only
    T, L, R = sc.line.contact_wire.tension_N, sc.line.span_length_m, 2000.0
    zigzag = T * 4 * 0.2 / L
    assert np.all(pull < 0.0)
    assert sorted({round(p, -1) for p in pull}) == pytest.approx([-(T * L / R + zigzag), -(T * L / R - zigzag)],
                                                                 abs=40.0)


def test_curve_without_the_cant_shift_leaves_the_working_width_and_in_25_m_s_wind_stays_in() -> None:
    """Stagger +/-0.2 m from the vertical over the track centre instead of from the canted pantograph's
    centreline: on the circle the pantograph leans 5.3 m x 0.1 = 0.53 m inwards, the wire is 0.73 m outside
    its centreline. The designed line in a 25 m/s wind stays within 0.4 m (header of the scenario)."""
    n = 15
    plain = [0.2 * (-1) ** k for k in range(n)]
    state = _state(CURVE, [f"line.stagger_at_supports_m={plain}", f"line.height_at_supports_m={[5.3] * n}"])
    (check,) = state.working_width
    assert check.excursions
    worst = max(check.excursions, key=lambda e: abs(e.lateral_offset_m))
    assert worst.lateral_offset_m == pytest.approx(-0.2 - 5.3 * 0.1, abs=0.01)
    with pytest.warns(WorkingWidthWarning, match="'EN_50318_catenary_on_R_2000_m' is -0.7"):
        warnings.warn(state.warnings()[0][1], state.warnings()[0][0], stacklevel=1)
    windy = _state(CURVE, ["environment.cross_wind_speed_m_s=25"])
    (check,) = windy.working_width
    assert check.excursions == () and np.nanmax(np.abs(check.lateral_offset_m)) < 0.4


# -- short passages ------------------------------------------------------------------------------------------

SHORT_EN = ["operation.end_m=150", "output.statistics_start_m=90", "output.statistics_end_m=150"]
SHORT_CURVE = ["operation.start_m=300", "operation.end_m=450", "output.statistics_start_m=350",
               "output.statistics_end_m=450"]


def _short_run(name: str, overrides: list[str]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SpeedWarning)  # the warm line is slow (see above)
        warnings.simplefilter("error", WorkingWidthWarning)
        return simulate(load_scenario(bundled_scenario(name), overrides))


@pytest.mark.parametrize("name, overrides, mean_uplift_N", [
    ("en50318_2002_minus30K", SHORT_EN, 120.0),
    ("en50318_2002_crosswind25", SHORT_EN, 120.0),
    ("en50318_2002_plus30K", [*SHORT_EN, "operation.speed_km_h=230"], 120.0),  # 65 % of its static wave speed
    (CURVE, SHORT_CURVE, 70.0 + 0.00097 * 200.0**2),
])
def test_short_passage_gives_plausible_figures(name: str, overrides: list[str], mean_uplift_N: float) -> None:
    result = _short_run(name, overrides)
    (stats,) = result.statistics
    f = stats.contact_force
    assert f.mean_N == pytest.approx(mean_uplift_N, rel=0.1)
    assert 5.0 < f.std_N < 0.6 * f.mean_N
    assert f.max_N < 3.5 * mean_uplift_N
    assert 10.0 < stats.max_uplift_at_support_mm < 150.0
    # far ahead of the pantograph the line stays at rest: the static state is the steppers' equilibrium
    # (a dropper slack there, near the supports of the cold line, carries nothing in it)
    h = result.history
    x = result.support_x_m
    ahead = np.flatnonzero(x > result.scenario.operation.end_m + 150.0)
    early = h.t_s < 0.5
    for k in ahead:
        assert np.abs(h.support_uplift_m[early, k]).max() < 1e-3


def test_warm_line_with_fixed_ends_collects_far_worse_at_300_km_h_than_the_reference() -> None:
    """At 85 % of its static wave speed the warm line loses contact often; the reference (68 %) hardly."""
    warm = _short_run("en50318_2002_plus30K", SHORT_EN).statistics[0].contact_force
    ref = _short_run(EN, SHORT_EN).statistics[0].contact_force
    assert warm.contact_loss_percent > 10.0 > 5 * ref.contact_loss_percent
    assert warm.std_N > 1.5 * ref.std_N


def test_a_stitch_wire_a_warm_day_leaves_slack_is_named_as_the_reason() -> None:
    """The stitched line (fixed ends) 50 K warm: the stitch wire's ``EA alpha dT`` = 3.6e6 * 17e-6 * 50 = 3060 N is
    more than its 2800 N (its ends are its clamps on the messenger, fixed with it). The message named the
    messenger's 10200 N of 16000 N, though the plain line keeps its equilibrium at +60 K. With a compensated
    start the messenger expands freely and takes the clamps with it: the same case then has an equilibrium."""
    from catsim_core.solver.statics import StaticConvergenceError

    with pytest.raises(StaticConvergenceError) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_model(load_scenario(bundled_scenario("en50318_stitched"),
                                  ["environment.temperature_change_K=50", "operation.speed_km_h=150"]))
    text = str(err.value)
    assert "takes 3060 N of line.stitch_wire's 2800 N tension between its clamps on the messenger" in text
    assert "(EA alpha dT, 109 %)" in text and "messenger's" not in text
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build_model(load_scenario(bundled_scenario("en50318_stitched"),
                                  ["environment.temperature_change_K=50", "operation.speed_km_h=150",
                                   'line.termination_start="compensated"']))


def test_no_weight_is_refused_and_a_line_tables_key_is_its_own() -> None:
    """``environment.gravity_m_s2 = 0`` ran with the wire 0.49 m above its design (no sag to form): now refused.
    A ``[line]`` scenario's messages name ``line.track``, not ``lines[0].track``."""
    with pytest.raises(ParameterError, match=r"^environment\.gravity_m_s2 = 0 m/s\^2 is out of range: must be > 0"):
        load_scenario(bundled_scenario("en50318_2002"), ["environment.gravity_m_s2=0"])
    with pytest.raises(ParameterError, match=r"^line\.track = \"nope\""):
        load_scenario(bundled_scenario("curve_r2000_200kmh"), ["line.track=nope"])
