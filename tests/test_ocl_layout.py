"""The steps of the OCL layout (:mod:`catsim_core.ocl.layout`), each against its formula.

On the EN 50318 line (straight track, spans L = 60 m, stagger a = +/-0.2 m alternating, contact wire and
messenger tensions H_c = 20 kN and H_m = 16 kN):

- stations: between two marks (support, dropper, extra point) ``ceil(d / h)`` equal elements;
- node numbers: two nodes per station and one per dropper, each element within three node numbers;
- nodal weights: they add up to ``g (sum rho_A L_e + sum m_fitting)``;
- support preloads: a wire zigzagging in plan between supports pulls an interior support sideways with
  ``4 a H / sqrt(L^2 + 4 a^2)`` (the two chords' lateral components) and an end support along the track
  with ``H L / sqrt(L^2 + 4 a^2)``; all supports together carry the line's weight;
- balance weights: a compensated end's external load along X is that end pull, and its ux is free;
- terminations: a compensated wire more than about 5 degrees off the X axis is refused, naming its angle;
- rest lengths: a temperature change leaves the design form and scales every rest length by
  ``1 + alpha dT``;
- Rayleigh damping: ``zeta(w) = a0 / (2 w) + a1 w / 2`` equals the damping ratio at both frequencies.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from catsim_core.alignment import Alignment, straight_track
from catsim_core.ocl import layout
from catsim_core.params import ParameterError
from catsim_core.scenario import Scenario, bundled_scenario, load_scenario

X, Y, Z = 0, 1, 2


@pytest.fixture(scope="module")
def en50318() -> Scenario:
    return load_scenario(bundled_scenario("en50318_2002"))


@pytest.fixture(scope="module")
def en50318_line(en50318: Scenario) -> layout.OclModel:
    return layout.build_line(en50318.line, en50318.environment, en50318.solver.element_length_m)


def test_stations_put_the_fewest_equal_elements_between_supports_droppers_and_extra_points(en50318) -> None:
    line, h = en50318.line, 0.3  # 0.3 m: no dropper interval is a whole number of elements
    L, extra = line.span_length_m, 1.37 * line.span_length_m  # one extra station, inside the second span
    st = layout.stations(line, h, (extra,))
    marks = [0.0, *line.dropper.positions_m, L]
    per_span = int(np.sum(np.ceil(np.diff(marks) / h)))
    marks_2 = sorted([*marks, extra - L])
    assert len(st.x_m) == (line.n_spans - 1) * per_span + int(np.sum(np.ceil(np.diff(marks_2) / h))) + 1
    assert np.array_equal(st.x_m[st.support], L * np.arange(line.n_spans + 1))
    expected_droppers = (L * np.arange(line.n_spans)[:, None] + np.array(line.dropper.positions_m)).ravel()
    assert st.x_m[st.dropper] == pytest.approx(expected_droppers, abs=1e-12)
    assert np.any(np.isclose(st.x_m, extra, atol=1e-12, rtol=0.0))
    dx = np.diff(st.x_m)
    assert dx.max() <= h
    # equal elements between consecutive marks: each interval d split into ceil(d / h) parts
    first = dx[: int(np.ceil(marks[1] / h))]
    assert first == pytest.approx(marks[1] / np.ceil(marks[1] / h), rel=1e-12)
    assert st.fraction == pytest.approx(st.x_m / L - st.span, abs=1e-12)


def test_two_nodes_per_station_and_one_per_dropper_each_element_within_three_node_numbers(en50318) -> None:
    st = layout.stations(en50318.line, en50318.solver.element_length_m)
    nodes = layout.node_numbers(st)
    assert nodes.n_nodes == 2 * len(st.x_m) + len(st.dropper)
    every = np.concatenate([nodes.contact, nodes.messenger, nodes.dropper_top])
    assert np.array_equal(np.sort(every), np.arange(nodes.n_nodes))
    elements = layout.wire_elements(en50318.line, st, nodes)
    assert np.abs(np.diff(elements.nodes, axis=1)).max() <= 3


def test_nodal_weights_add_up_to_the_weight_of_wires_and_fittings() -> None:
    scenario = load_scenario(bundled_scenario("en50318_2002"), [
        "line.steady_arm.mass_kg=1.5", "line.messenger_support.mass_kg=2.5",
        "line.dropper.contact_clamp_mass_kg=0.2", "line.dropper.messenger_clamp_mass_kg=0.3"])
    line, g = scenario.line, scenario.environment.gravity_m_s2
    st = layout.stations(line, scenario.solver.element_length_m)
    nodes = layout.node_numbers(st)
    reg_c, reg_m = layout.registration_points(line, Alignment.from_params(straight_track(line.length_m + 1.0)))
    pos = layout.chord_positions(st, nodes, reg_c, reg_m)
    elements = layout.wire_elements(line, st, nodes)
    point_mass = layout.point_masses(line, st, nodes)
    weight = layout.nodal_weights(pos, elements, point_mass, g)
    length = np.linalg.norm(pos[elements.nodes[:, 1]] - pos[elements.nodes[:, 0]], axis=1)
    n_sup, n_d = line.n_spans + 1, len(st.dropper)
    fittings = (n_sup * (1.5 + 2.5) + n_d * (0.2 + 0.3))
    assert point_mass[:, Z].sum() == pytest.approx(fittings, rel=1e-12)
    assert weight.sum() == pytest.approx(g * (np.sum(elements.mass_per_length_kg_m * length) + fittings), rel=1e-12)


def test_supports_hold_the_zigzag_pull_of_each_wire_and_carry_the_whole_weight(en50318, en50318_line) -> None:
    line, ocl = en50318.line, en50318_line
    L, a = line.span_length_m, line.stagger_m
    n_d, n_sup = len(ocl.dropper_station), len(ocl.support_station)
    preload = ocl.structure.springs.preload_N
    side = np.where(np.arange(n_sup) % 2 == 0, 1.0, -1.0)  # the stagger's sign at each support
    chord = math.sqrt(L**2 + 4 * a**2)
    for first, tension_N in ((n_d, line.contact_wire.tension_N), (n_d + n_sup, line.messenger.tension_N)):
        support = preload[first:first + n_sup]
        pull = 4 * a * tension_N / chord  # 266.7 N on the contact wire
        assert support[1:-1, Y] == pytest.approx(side[1:-1] * pull, abs=1e-3)
        assert support[[0, -1], Y] == pytest.approx(side[[0, -1]] * pull / 2, abs=1e-3)
        assert support[[0, -1], X] == pytest.approx([-tension_N * L / chord, tension_N * L / chord], abs=1e-3)
        assert np.abs(support[1:-1, X]).max() < 1e-3
    # all of the weight, but for what form-finding leaves unbalanced at the free nodes (the last pass's
    # dropper weights are those of the pass before: under 1e-4 N a node, 8 mN of the line's 14.3 kN)
    weight = -ocl.structure.external_load_N[Z::6]
    assert preload[n_d:, Z].sum() == pytest.approx(weight.sum(), rel=1e-6)


def test_a_compensated_end_is_pulled_by_a_balance_weight_of_the_wire_s_end_pull(en50318) -> None:
    # the design polyline free of bending: a straight wire's load (its bending in the design) is on the end node too
    scenario = load_scenario(bundled_scenario("en50318_2002"), ['line.termination_start="compensated"',
                                                                'line.contact_wire_rest_shape="installed"'])
    line = scenario.line
    ocl = layout.build_line(line, scenario.environment, scenario.solver.element_length_m)
    st = ocl.structure
    L, a = line.span_length_m, line.stagger_m
    n_d, n_sup = len(ocl.dropper_station), len(ocl.support_station)
    for node, spring, tension_N in ((ocl.contact_nodes[0], n_d, line.contact_wire.tension_N),
                                    (ocl.messenger_nodes[0], n_d + n_sup, line.messenger.tension_N)):
        assert st.external_load_N[6 * node + X] == pytest.approx(-tension_N * L / math.sqrt(L**2 + 4 * a**2),
                                                                 abs=1e-3)
        assert st.springs.preload_N[spring, X] == 0.0
        assert 6 * node + X not in st.fixed_dofs
        assert {6 * node + k for k in (1, 2, 3)} <= set(st.fixed_dofs.tolist())
    far = ocl.contact_nodes[-1]
    assert {6 * far + k for k in (0, 1, 2, 3)} <= set(st.fixed_dofs.tolist())


@pytest.mark.parametrize(("slope", "degrees"), [(0.08, None), (0.2, "11.3")])
def test_a_compensated_wire_must_end_within_about_5_degrees_of_the_x_axis(en50318, slope, degrees) -> None:
    line = dataclasses.replace(en50318.line, termination_start="compensated")
    # one span without droppers: contact wire nodes 0 and 2, messenger nodes 1 and 3
    st = layout.Stations(np.array([0.0, 10.0]), np.array([0, 0]), np.array([0.0, 1.0]), np.zeros(0, int),
                         np.array([0, 1]))
    nodes = layout.node_numbers(st)
    pos = np.array([[0.0, 0.0, 5.0], [0.0, 0.0, 6.0], [10.0, 10.0 * slope, 5.0], [10.0, 10.0 * slope, 6.0]])
    if degrees is not None:
        with pytest.raises(ParameterError, match=rf"termination_start = 'compensated' of OCL '{line.name}': .* its "
                                                 rf"end span runs {degrees} degrees off X"):
            layout.terminations(line, pos, st, nodes)
        assert math.degrees(math.atan(slope)) == pytest.approx(float(degrees), abs=0.05)
        return
    ends = layout.terminations(line, pos, st, nodes)
    assert ends.tensioned_nodes.tolist() == [0, 1]
    assert ends.tensioned_springs.tolist() == [0, 2]  # the steady arm and messenger support of the start
    assert ends.fixed_dofs.tolist() == [1, 2, 3, 7, 8, 9, 12, 13, 14, 15, 18, 19, 20, 21]


def test_a_temperature_change_keeps_the_design_form_and_scales_the_rest_lengths_by_1_plus_alpha_dt(
        en50318_line) -> None:
    warm = load_scenario(bundled_scenario("en50318_2002_plus30K"))
    ocl = layout.build_line(warm.line, warm.environment, warm.solver.element_length_m)
    base = en50318_line.structure
    assert np.array_equal(ocl.structure.positions_m, base.positions_m)
    alpha = ocl.structure.beams.rest_length_m / base.beams.rest_length_m
    st = layout.stations(warm.line, warm.solver.element_length_m)
    elements = layout.wire_elements(warm.line, st, layout.node_numbers(st))
    assert alpha == pytest.approx(1.0 + elements.thermal_expansion_1_K * 30.0, rel=1e-14)


def test_rayleigh_damping_has_the_damping_ratio_at_both_frequencies_and_less_between() -> None:
    zeta, f = 0.005, (1.0, 20.0)
    a0, a1 = layout.rayleigh_coefficients(zeta, f)

    def ratio(f_Hz: float) -> float:
        w = 2 * math.pi * f_Hz
        return a0 / (2 * w) + a1 * w / 2

    assert [ratio(f[0]), ratio(f[1])] == pytest.approx([zeta, zeta], rel=1e-12)
    assert ratio(math.sqrt(f[0] * f[1])) < zeta


def _short_line(heading_deg: float, temperature_change_K: float):
    """The EN 50318 line cut to four spans on a straight track at ``heading_deg``, built (static state)."""
    import warnings
    from pathlib import Path

    from catsim_core.model import build_model
    from catsim_core.scenario import load_scenario_table

    table = {"base": str(bundled_scenario("en50318_2002")),
             "tracks": [{"name": "t", "heading_deg": heading_deg,
                         "horizontal": [{"kind": "straight", "length_m": 400.0}]}],
             "line": {"n_spans": 4}, "operation": {"start_m": 30.0, "end_m": 200.0},
             "output": {"statistics_start_m": 120.0, "statistics_end_m": 180.0},
             "environment": {"temperature_change_K": temperature_change_K}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_model(load_scenario_table(table, Path("short.toml")))


def test_a_line_turned_about_the_vertical_is_the_same_line() -> None:
    """The four-span line along X and along Y (heading 90 degrees), 40 K warm: its supports' springs act along
    and across the track and its ends hold the torsion about the wire's own axis, so the contact wire's static
    displacements are the first line's turned by 90 degrees, to rounding. Before, the steady arms held the
    wire along global Y: the line along Y was free sideways at its supports (0.268 m off at the first interior
    one) and held along itself, and its ends were held in vertical bending instead of torsion."""
    a, b = _short_line(0.0, 40.0), _short_line(90.0, 40.0)
    ua = a.static.u.reshape(-1, 6)[a.ocl.contact_nodes, :3]
    ub = b.static.u.reshape(-1, 6)[b.ocl.contact_nodes, :3]
    turned_back = np.stack([ub[:, 1], -ub[:, 0], ub[:, 2]], axis=1)  # (x, y) of the line along Y, turned by -90
    assert np.abs(ua).max() > 0.2  # the warm wire sags by 0.21 m at mid-span
    np.testing.assert_allclose(turned_back, ua, rtol=0, atol=1e-12)


def test_the_steady_arms_of_a_curve_hold_the_stagger_whatever_the_temperature() -> None:
    """On the R 2000 m curve (steady arms free along the track, stiff across it) a temperature change moves the
    contact wire along the track at the supports, not across it: the largest offset from the pantograph's
    centreline stays at the cold-free 0.2225 m within 1 mm at -40, +40 and +80 K. Before, the arms held the
    wire along global Y only, and the offset grew to 0.250 m at +40 K and 0.278 m at +80 K."""
    import warnings

    from catsim_core.model import build_model
    from catsim_core.static_state import evaluate_static_state

    curve = bundled_scenario("curve_r2000_200kmh")
    offsets = {}
    for dk in (0.0, -40.0, 40.0, 80.0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = load_scenario(curve, [f"environment.temperature_change_K={dk}"])
            state = evaluate_static_state(sc, build_model(sc))
        offsets[dk] = max(abs(w["largest_lateral_offset_m"]) for w in state.summary()["working_width"])
    assert offsets[0.0] == pytest.approx(0.2225, abs=5e-4)
    for dk in (-40.0, 40.0, 80.0):
        assert abs(offsets[dk] - offsets[0.0]) < 1e-3, (dk, offsets)


def test_a_spring_with_its_own_axes_is_stiff_across_and_free_along_its_running_axis() -> None:
    """A ground spring turned 30 degrees about Z, stiffness (0, k_l, k_v) along its running, lateral and
    vertical axes: a displacement along the running axis costs nothing, one along the lateral axis gives
    ``-k_l`` along it, and the assembled matrix is the force's gradient, ``A^T diag(k) A``."""
    from catsim_core.fem.model import SpringSet, spring_forces, spring_stiffness

    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    axes = np.array([[[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]])
    k_l, k_v = 2.0e5, 3.0e4
    springs = SpringSet(np.array([0]), np.array([-1]), np.array([[0.0, k_l, k_v]]), np.zeros((1, 3)),
                        np.zeros(1, bool), axes)
    along, across = np.zeros(6), np.zeros(6)
    along[:3], across[:3] = axes[0, 0], axes[0, 1]
    assert np.abs(spring_forces(springs, 1e-3 * along, 6)).max() < 1e-12
    np.testing.assert_allclose(spring_forces(springs, 1e-3 * across, 6)[:3], -k_l * 1e-3 * axes[0, 1], rtol=1e-12)
    k = spring_stiffness(springs, 6).toarray()[:3, :3]
    np.testing.assert_allclose(k, axes[0].T @ np.diag([0.0, k_l, k_v]) @ axes[0], rtol=1e-12, atol=1e-9)
