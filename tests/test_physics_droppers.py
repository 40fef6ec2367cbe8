"""Dropper clamps that go slack, and the form-finding of the EN 50318 line.

Form-finding sets the contact wire at its design heights, ``h - 4 p s (L - s) / L^2`` at the droppers
(support height h, pre-sag p, span L, s from the span's first support), and makes that design state an
equilibrium under gravity. The vertical balance of the contact wire over one central span then reads
``sum F_dropper + R_arm = (rho_A L_w + n_d m_clamp + m_arm + m_d / 2) g``: the droppers and the steady
arm carry the span's wire (chord length ``L_w``, 9e-5 longer than L with the stagger), the clamps, the
arm and the lower halves of the droppers, whose mass is lumped half on each end. Of these the wire,
``rho_A g L``, is all but 0.5 %.

Dropper clamps are tension-only: pushed up hard enough, the contact wire lifts the dropper, its clamp
would push on the messenger, and the static solve releases it (``slack``): no vertical clamp force.
"""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core.fem.model import (
    DOF_PER_NODE,
    SpringSet,
    beam_axial_forces,
    beam_operators,
    element_forces,
    spring_clamp_forces,
    spring_forces,
)
from catsim_core.ocl.layout import OclModel, build_line
from catsim_core.scenario import Scenario, bundled_scenario, load_scenario
from catsim_core.solver.statics import StaticSolution, static_equilibrium

UZ = 2
Line = tuple[Scenario, OclModel, StaticSolution]
CENTRAL_SPAN = 4  # the fifth of ten spans, inside the EN 50318 evaluation window


@pytest.fixture(scope="module")
def line() -> Line:
    # the design polyline free of bending, so that the design is the static state (a straight contact wire's
    # rounding of the corners is tests/test_physics_rest_shape.py's)
    scenario = load_scenario(bundled_scenario("en50318_2002"), ['line.contact_wire_rest_shape="installed"'])
    ocl = build_line(scenario.line, scenario.environment, scenario.solver.element_length_m)
    # default tolerance 1e-4 N: the round-off floor of the residual on a 600 m line is about 2e-5 N
    # (positions near x = 600 m carry 1e-13 m of rounding, times EA / L0 = 5.6e7 N/m)
    static = static_equilibrium(ocl.structure, beam_operators(ocl.structure))
    return scenario, ocl, static


def _droppers_of_span(scenario: Scenario, ocl: OclModel, span: int) -> np.ndarray:
    L = scenario.line.span_length_m
    x = ocl.station_x_m[ocl.dropper_station]
    return np.flatnonzero((x > span * L) & (x < (span + 1) * L))


# ------------------------------------------------------------------------------------------------------
# Form-finding
# ------------------------------------------------------------------------------------------------------
def test_design_state_is_in_equilibrium(line: Line) -> None:
    _, ocl, static = line
    st = ocl.structure
    residual = element_forces(st, beam_operators(st), np.zeros(st.n_dof)) + st.external_load_N
    assert np.abs(residual[st.free_dofs()]).max() < 1e-3  # N, against dropper forces of 60-70 N
    assert static.residual_N < 1e-4
    assert not static.slack.any()
    # the static solve hardly moves the line from its design positions
    assert np.abs(static.u.reshape(-1, DOF_PER_NODE)[:, :3]).max() < 1e-6


def test_static_contact_wire_height_at_droppers_is_the_design_presag(line: Line) -> None:
    scenario, ocl, static = line
    h, p, L = scenario.line.contact_wire_height_m, scenario.line.presag_m, scenario.line.span_length_m
    nodes = ocl.contact_nodes[ocl.dropper_station]
    z = ocl.structure.positions_m[nodes, 2] + static.u[DOF_PER_NODE * nodes + UZ]
    s = ocl.station_x_m[ocl.dropper_station] % L
    assert z == pytest.approx(h - 4 * p * s * (L - s) / L**2, abs=1e-3)
    # at the supports the contact wire is at the support height
    supports = ocl.contact_nodes[ocl.support_station]
    assert ocl.structure.positions_m[supports, 2] + static.u[DOF_PER_NODE * supports + UZ] == pytest.approx(
        h, abs=1e-3)


def test_droppers_and_steady_arm_carry_the_weight_of_a_central_span(line: Line) -> None:
    scenario, ocl, static = line
    st = ocl.structure
    g = scenario.environment.gravity_m_s2
    L = scenario.line.span_length_m
    rho_A = scenario.line.contact_wire.resolved().mass_per_length_kg_m
    drops = _droppers_of_span(scenario, ocl, CENTRAL_SPAN)
    # vertical pull of each dropper on the contact wire: axial force times the chord's vertical cosine
    x = st.positions_m + static.u.reshape(-1, DOF_PER_NODE)[:, :3]
    beams = np.flatnonzero(st.beams.group == st.group_names.index("dropper"))[drops]
    chord = x[st.beams.nodes[beams, 1]] - x[st.beams.nodes[beams, 0]]
    dropper_pull = beam_axial_forces(st, static.u)[beams] * chord[:, 2] / np.linalg.norm(chord, axis=1)
    # steady arm reactions at the span's two supports; each carries half of either neighbouring span
    n_d, n_sup = len(ocl.dropper_station), len(ocl.support_station)
    arms = n_d + np.array([CENTRAL_SPAN, CENTRAL_SPAN + 1])
    springs = st.springs
    arm_reaction = springs.preload_N[arms, UZ] - springs.stiffness_N_m[arms, UZ] * static.u[
        DOF_PER_NODE * springs.node_a[arms] + UZ]
    assert n_sup == scenario.line.n_spans + 1
    carried = dropper_pull.sum() + arm_reaction.mean()
    # masses the contact wire holds in one span
    cw_nodes = ocl.contact_nodes
    first, last = ocl.support_station[CENTRAL_SPAN], ocl.support_station[CENTRAL_SPAN + 1]
    wire_length = np.sum(np.linalg.norm(np.diff(st.positions_m[cw_nodes[first:last + 1]], axis=0), axis=1))
    dropper_mass = st.beams.mass_per_length_kg_m[beams] * np.linalg.norm(
        np.diff(st.positions_m[st.beams.nodes[beams]], axis=1)[:, 0], axis=1)
    m_clamp = scenario.line.dropper.contact_clamp_mass_kg
    m_arm = scenario.line.steady_arm.mass_kg
    assert carried == pytest.approx(rho_A * g * L, rel=1e-2)
    assert carried == pytest.approx(
        (rho_A * wire_length + len(drops) * m_clamp + m_arm + dropper_mass.sum() / 2) * g, rel=1e-5)


# ------------------------------------------------------------------------------------------------------
# Slack droppers
# ------------------------------------------------------------------------------------------------------
def test_large_uplift_at_a_dropper_makes_its_clamp_slack(line: Line) -> None:
    scenario, ocl, static = line
    st = ocl.structure
    ops = beam_operators(st)
    drops = _droppers_of_span(scenario, ocl, CENTRAL_SPAN)
    j = drops[len(drops) // 2]  # mid-span dropper
    node = ocl.contact_nodes[ocl.dropper_station[j]]
    force = 400.0  # N upwards, far above the dropper's 71 N
    load = np.zeros(st.n_dof)
    load[DOF_PER_NODE * node + UZ] = force
    sol = static_equilibrium(st, ops, load_N=load, u0=static.u)

    clamp = ocl.dropper_clamps[j]
    assert sol.slack[clamp]
    assert sol.slack.sum() == 1  # its neighbours still pull
    # as a linear spring the clamp would now push on the messenger ...
    assert spring_clamp_forces(st.springs, sol.u)[clamp] < 0.0
    # ... but with the slack mask it carries no vertical force at all
    one = SpringSet(st.springs.node_a[[clamp]], st.springs.node_b[[clamp]], st.springs.stiffness_N_m[[clamp]],
                    st.springs.preload_N[[clamp]], st.springs.slack_z[[clamp]])
    f_clamp = spring_forces(one, sol.u, st.n_dof, slack=np.array([True]))
    top, messenger = st.springs.node_a[clamp], st.springs.node_b[clamp]
    assert f_clamp[DOF_PER_NODE * top + UZ] == 0.0
    assert f_clamp[DOF_PER_NODE * messenger + UZ] == 0.0
    # and the equilibrium found holds with that clamp released
    residual = element_forces(st, ops, sol.u, sol.slack) + st.external_load_N + load
    assert np.abs(residual[st.free_dofs()]).max() < 1e-4
    # the taut clamps all pull (non-negative force on the dropper top)
    taut = st.springs.slack_z & ~sol.slack
    assert np.all(spring_clamp_forces(st.springs, sol.u)[taut] >= 0.0)


def test_slack_dropper_lets_the_contact_wire_rise_further_than_a_linear_clamp(line: Line) -> None:
    """With a tension-only clamp the wire is lifted against the string stiffness of the two wires alone;
    a clamp that could push would hold it at the messenger's uplift."""
    scenario, ocl, static = line
    st = ocl.structure
    ops = beam_operators(st)
    j = _droppers_of_span(scenario, ocl, CENTRAL_SPAN)[4]
    node = ocl.contact_nodes[ocl.dropper_station[j]]
    uz = DOF_PER_NODE * node + UZ
    load = np.zeros(st.n_dof)
    load[uz] = 400.0
    sol = static_equilibrium(st, ops, load_N=load, u0=static.u)
    bilateral = SpringSet(st.springs.node_a, st.springs.node_b, st.springs.stiffness_N_m, st.springs.preload_N,
                          np.zeros_like(st.springs.slack_z))
    st_bilateral = type(st)(st.positions_m, st.beams, bilateral, st.point_mass, st.fixed_dofs, st.external_load_N,
                            st.group_names)
    sol_bilateral = static_equilibrium(st_bilateral, ops, load_N=load, u0=static.u)
    assert not sol_bilateral.slack.any()
    assert sol.u[uz] - static.u[uz] > sol_bilateral.u[uz] - static.u[uz]


def test_a_dropper_slack_in_the_static_state_pulls_by_k_times_its_stretch_beyond_its_play() -> None:
    # At -30 K the fixed-end EN line rises near the supports and the static solve finds droppers there
    # slack: their clamps would push by F_w < 0. Such a dropper starts slack; stretched by d it pulls
    # k (d - play) with play = -F_w / k, and nothing before.
    from catsim_core.model import build_model
    from catsim_core.solver.linearized import LinearizedStepper

    model = build_model(load_scenario(bundled_scenario("en50318_2002_minus30K"),
                                      ["operation.start_m=240", "operation.end_m=260",
                                       "output.statistics_start_m=245", "output.statistics_end_m=255"]))
    line = model.line
    slack_static = line.clamp_play_m > 0.0
    assert slack_static.sum() >= 2  # the scenario has such droppers (18 next to the supports)
    k = line.clamp_stiffness_N_m
    st = LinearizedStepper(model.system).initial_state()
    np.testing.assert_array_equal(st.slack[slack_static], True)
    j = int(np.flatnonzero(slack_static)[0])
    for stretch_over_play, expected in ((0.5, 0.0), (1.0, 0.0), (1.5, 0.5)):
        u = np.zeros(model.n)
        u[line.clamp_messenger[j]] = stretch_over_play * line.clamp_play_m[j]  # messenger up: stretch
        tension = line.clamp_tension_N(u)[j]
        assert tension == pytest.approx(expected * k[j] * line.clamp_play_m[j], rel=1e-12, abs=1e-9)
    # the static tension of a taut dropper is unchanged: k (stretch) on top of it
    i = int(np.flatnonzero(~slack_static)[0])
    assert line.clamp_tension_N(np.zeros(model.n))[i] == pytest.approx(line.clamp_static_N[i], rel=1e-12)
