"""A contact wire straight when free of bending rounds a held corner over ``sqrt(EI / T)``.

A tensioned beam (tension ``T``, bending stiffness ``EI``) under a point force ``F`` at ``x = 0`` has, with
``l = sqrt(EI / T)``, the deflection ``w(x) = -(F / 2T) (|x| + l exp(-|x| / l))``: far from the force the
string's corner ``-(F / 2T) |x|``, at it a rounding that lowers the apex by ``F l / (2 T)``, with the slope
``-(F / 2T) sign(x) (1 - exp(-|x| / l))`` continuous across it. The design polyline with the corner (slopes
``+-F / 2T``, the force balancing the tension) is in equilibrium without bending; made of a straight wire
(:func:`catsim_core.wire_shape.straightening_load`), the static solve must find the rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from catsim_core.fem.model import DOF_PER_NODE, BeamSet, SpringSet, Structure, beam_axial_forces, beam_operators
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.statics import static_equilibrium
from catsim_core.wire_shape import beam_bends, rest_rotations, straightening_load

TENSION_N = 20000.0
EA_N = 1.4e7
EI_NM2 = 195.0  # a 120 mm^2 copper contact wire, bending in the vertical plane (about the element's e2)
EI_LATERAL_NM2 = 120.0  # another value in plan (about e3), so that a swap of the two planes shows
CORNER_RAD = 0.01  # about a steady arm's
HALF_LENGTH_M = 3.0
N_HALF = 300  # h = 0.01 m, a tenth of the rounding length


def _corner_wire(axis: int) -> tuple[Structure, np.ndarray, float]:
    """The design polyline ``x_axis = -tan(CORNER / 2) |x|`` (axis 2: in the vertical plane, 1: in plan) with the
    force that holds its apex."""
    x = np.linspace(-HALF_LENGTH_M, HALF_LENGTH_M, 2 * N_HALF + 1)
    n_nodes = len(x)
    pos = np.zeros((n_nodes, 3))
    pos[:, 0] = x
    pos[:, axis] = -math.tan(CORNER_RAD / 2.0) * np.abs(x)
    nodes = np.stack([np.arange(n_nodes - 1), np.arange(1, n_nodes)], axis=1)
    chord = np.linalg.norm(pos[1:] - pos[:-1], axis=1)
    ones = np.ones(n_nodes - 1)
    beams = BeamSet(nodes=nodes, rest_length_m=chord / (1.0 + TENSION_N / EA_N), ea_N=EA_N * ones,
                    ei_2_Nm2=EI_NM2 * ones, ei_3_Nm2=EI_LATERAL_NM2 * ones, gj_Nm2=EI_NM2 * ones,
                    mass_per_length_kg_m=ones, polar_radius_sq_m2=2e-5 * ones, group=np.zeros(n_nodes - 1, int))
    apex = N_HALF
    force_N = 2.0 * TENSION_N * math.sin(CORNER_RAD / 2.0)  # the chords' pull, up at the apex
    load = np.zeros(DOF_PER_NODE * n_nodes)
    load[DOF_PER_NODE * apex + axis] = force_N
    fixed = [DOF_PER_NODE * end + k for end in (0, n_nodes - 1) for k in range(4)]
    return (Structure(pos, beams, SpringSet.empty(), np.zeros((n_nodes, DOF_PER_NODE)), np.array(fixed), load,
                      ("contact_wire",)), pos, force_N)


def _straight(structure: Structure) -> Structure:
    b = structure.beams
    f0 = straightening_load(b.nodes, structure.positions_m[b.nodes], b.ei_2_Nm2, b.ei_3_Nm2, b.gj_Nm2,
                            structure.n_dof)
    return Structure(structure.positions_m, b, structure.springs, structure.point_mass, structure.fixed_dofs,
                     structure.external_load_N + f0, structure.group_names)


@pytest.mark.parametrize(("axis", "ei_Nm2"), [(2, EI_NM2), (1, EI_LATERAL_NM2)], ids=["vertical", "in_plan"])
def test_straight_wire_rounds_a_corner_over_sqrt_ei_over_t(axis: int, ei_Nm2: float):
    design, pos, force_N = _corner_wire(axis)
    x = pos[:, 0]
    assert np.abs(static_equilibrium(design, beam_operators(design)).u).max() < 1e-9  # the polyline is in balance
    wire = _straight(design)
    ops = beam_operators(wire)
    u_flat = static_equilibrium(wire, ops).u
    u = u_flat.reshape(-1, DOF_PER_NODE)
    # the rounding shortens the wire: its tension drops by a few N, which turns the far field's straight
    # lines about the fixed ends; the closed form is for the tension the wire has
    tension_N = float(beam_axial_forces(wire, u_flat)[N_HALF]) * math.cos(CORNER_RAD / 2.0)  # horizontal part
    rounding_m = math.sqrt(ei_Nm2 / tension_N)
    h_m = x[1] - x[0]

    def far_field(k: np.ndarray) -> np.ndarray:
        """The right-hand far field's straight line, from the nodes 1 m and 2 m off the apex, at nodes k."""
        i1, i2 = N_HALF + round(1.0 / h_m), N_HALF + round(2.0 / h_m)
        return u[i1, axis] + (u[i2, axis] - u[i1, axis]) * (np.abs(x[k]) - x[i1]) / (x[i2] - x[i1])

    apex = N_HALF
    right = np.arange(apex, apex + round(3.0 * rounding_m / h_m) + 1)
    rounding = u[right, axis] - far_field(right)
    expected = -force_N / (2.0 * tension_N) * rounding_m * np.exp(-x[right] / rounding_m)
    assert rounding[0] == pytest.approx(-force_N * rounding_m / (2.0 * tension_N), rel=0.005)
    assert np.abs(rounding - expected).max() < 0.005 * abs(expected[0])
    # the beam's static cubic is smooth: at the apex the slope is 0, and one rounding length away it is
    # (F / 2T)(1 - 1/e) below the corner's
    nodes = wire.beams.nodes
    bends = beam_bends(rest_rotations(nodes, pos[nodes]), ops.frames[:, 0], ops.length_m,
                       u[nodes].reshape(-1, 12))
    chord = pos[nodes[:, 1]] + u[nodes[:, 1], :3] - pos[nodes[:, 0]] - u[nodes[:, 0], :3]
    slope_b = (chord[:, axis] + bends[:, 1, axis]) / (chord[:, 0] + bends[:, 1, 0])
    slope_a = (chord[:, axis] + bends[:, 0, axis]) / (chord[:, 0] + bends[:, 0, 0])
    # its curvature at the apex, w'' = F / (2 T l), from the cubic's second derivative at the element's end
    # (the offset h10 b + h11 c has d2/ds2 = 2 b + 4 c at s = 1)
    curvature = (2.0 * bends[apex - 1, 0, axis] + 4.0 * bends[apex - 1, 1, axis]) / h_m**2
    assert -curvature == pytest.approx(force_N / (2.0 * tension_N * rounding_m), rel=0.02)
    assert slope_b[apex - 1] == pytest.approx(0.0, abs=1e-6)
    assert slope_a[apex] == pytest.approx(0.0, abs=1e-6)
    k = apex + round(rounding_m / (x[1] - x[0]))
    far_slope = -math.tan(CORNER_RAD / 2.0) + (far_field(np.array([k + 1])) - far_field(np.array([k])))[0] / h_m
    assert slope_a[k] == pytest.approx(far_slope * (1.0 - math.exp(-x[k] / rounding_m)), rel=0.01)
    # one tangent at every joint, to first order in the rotations: the elements on either side of the apex
    # differ by their chords' turn squared times the slope, about 1e-7
    assert np.abs(slope_b[:-1] - slope_a[1:]).max() < (CORNER_RAD / 2.0) ** 2 * CORNER_RAD


def test_straightening_load_is_in_balance_on_the_en50318_contact_wire():
    model = build_model(load_scenario(bundled_scenario("en50318_2002")))
    st = model.network.structure
    installed = build_model(load_scenario(bundled_scenario("en50318_2002"),
                                          ['line.contact_wire_rest_shape="installed"']))
    f0 = (st.external_load_N - installed.network.structure.external_load_N).reshape(-1, DOF_PER_NODE)
    assert np.abs(f0[:, :3]).max() > 1.0  # it is there: about EI / h^2 times the corners
    x = st.positions_m
    assert np.abs(f0[:, :3].sum(axis=0)).max() < 1e-9 * np.abs(f0[:, :3]).sum()
    moment = np.cross(x, f0[:, :3]).sum(axis=0) + f0[:, 3:].sum(axis=0)
    assert np.abs(moment).max() < 1e-9 * np.abs(x[:, None] * f0[:, :3]).sum()


def test_en50318_contact_wire_stays_within_a_rounding_of_its_design():
    """On the EN 50318 line a straight contact wire moves off the design polyline by no more than its
    sharpest corner's rounding, ``d_max l / 2`` with ``l = sqrt(EI / T)`` (0.82 mm: the stagger and the steady
    arm turn it by 0.0166 rad), and keeps its tension (the rounding shortens it by next to nothing)."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002")))
    st, ocl = model.network.structure, model.ocl
    beams = ocl.contact_beams
    x = st.positions_m[st.beams.nodes[beams]]
    e = (x[:, 1] - x[:, 0]) / np.linalg.norm(x[:, 1] - x[:, 0], axis=1)[:, None]
    corner = float(np.arccos(np.clip(np.sum(e[:-1] * e[1:], axis=1), -1.0, 1.0)).max())
    tension_N = 20000.0
    rounding_m = math.sqrt(float(st.beams.ei_2_Nm2[beams][0]) / tension_N)
    u = model.static.u.reshape(-1, DOF_PER_NODE)[ocl.contact_nodes, :3]
    assert corner == pytest.approx(0.0166, abs=1e-4)
    assert 0.25 * corner * rounding_m / 2.0 < np.abs(u).max() <= corner * rounding_m / 2.0
    assert beam_axial_forces(st, model.static.u)[beams] == pytest.approx(tension_N, rel=1e-4)


def _largest_vertical_curvature(h_m: float, rest_shape: str) -> tuple[float, float, float]:
    """The EN 50318 static contact wire's largest vertical curvature on the contact's cubic (1/m), from the
    cubic's second derivative at the element ends (``-4 b_a - 2 b_b`` and ``2 b_a + 4 b_b`` over ``h^2``), and
    the largest vertical turn of the design chords at a support (rad), and the contact wire's EI (N m^2)."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), [
        f"solver.element_length_m={h_m}", f'line.contact_wire_rest_shape="{rest_shape}"']))
    shape = model.system.line.wire_shape
    b, length = shape.bend_m[:, :, 2], shape.length_m
    curvature = np.maximum(np.abs(-4.0 * b[:, 0] - 2.0 * b[:, 1]), np.abs(2.0 * b[:, 0] + 4.0 * b[:, 1])) / length**2
    x = model.network.structure.positions_m[model.ocl.contact_nodes]
    slope = np.diff(x[:, 2]) / np.diff(x[:, 0])
    supports = model.ocl.support_station[1:-1]
    corner = float(np.abs(slope[supports - 1] - slope[supports]).max())
    return float(curvature.max()), corner, float(model.network.structure.beams.ei_2_Nm2[model.ocl.contact_beams[0]])


def test_en50318_static_curvature_converges_to_the_steady_arms_closed_form():
    """With the straight wire the largest static curvature (at a steady arm) converges as h is halved, to
    ``d / (2 l)`` of the corner ``d`` the steady arm makes (0.0099 rad, l = sqrt(EI / T)); with the installed
    polyline it doubles with every halving (the cubic rounds the corner over the two elements beside it)."""
    straight = [_largest_vertical_curvature(h, "straight") for h in (0.25, 0.125, 0.0625)]
    _, corner, ei_Nm2 = straight[0]
    assert corner == pytest.approx(0.0099, abs=1e-4)
    closed_form = corner / (2.0 * math.sqrt(ei_Nm2 / 20000.0))  # 0.050 1/m
    k = [c for c, _, _ in straight]  # measured 0.040, 0.047, 0.049
    assert k[1] / k[0] < 1.25 and k[2] / k[1] < 1.1
    assert k[2] == pytest.approx(closed_form, rel=0.05)
    installed = [_largest_vertical_curvature(h, "installed")[0] for h in (0.25, 0.125)]  # 0.080, 0.160
    assert installed[1] / installed[0] > 1.9
