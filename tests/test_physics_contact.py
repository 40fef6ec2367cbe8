"""Penalty contact law, 3D contact pair search, and the contact deflection of the EN 50318 model.

Contact law (Koyama et al. 2021, eq. 1): ``F = alpha x_r + beta x_r'`` with the penetration ``x_r``;
``beta`` only while the strip moves into the wire, never a tensile force. The law is tested where a step
solves it, in the active-set law solver of both kernels (numpy and, with numba, compiled), against the
closed form and the reference :func:`oracles.penalty_force`. Pair search: for a wire chord
``A + s (B - A)`` and a strip ``P + r (Q - P)`` the normal is ``n = t_w x t_p`` (unit, oriented up) and
``A + s (B - A) - P - r (Q - P) = g n``. For a wire along X with slope ``tan(theta)`` crossing a strip
along Y, ``g`` is the vertical distance ``dz`` between wire and strip at the strip times ``cos(theta)``
(the perpendicular distance to the inclined chord) and the crossing sits ``dz sin(theta) cos(theta)``
before the strip, measured along X.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_support import short_scenario_text
from oracles import penalty_force

from catsim_core.contact import find_contact_pairs, nearest_contact_pairs
from catsim_core.fem.model import DOF_PER_NODE
from catsim_core.model import Model, build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.active_set import SETTLED
from catsim_core.solver.blas import OneBlasThread
from catsim_core.solver.kernels import compiled_available
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.outputs import Outputs, outputs
from catsim_core.solver.state import State
from catsim_core.solver.statics import static_equilibrium

Initial = tuple[Model, State, Outputs]
ALPHA_N_M = 50000.0
BETA_NS_M = 10000.0


# ------------------------------------------------------------------------------------------------------
# Penalty law, as the step solves it: the active-set law solver of both kernels (fixture ``laws``)
# ------------------------------------------------------------------------------------------------------
DT_S = 1e-3
NONE = np.zeros(0)
NO = np.zeros(0, bool)


def _rigid(laws, x_r, rate, in_contact=False, penetrating=False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forces (N) and states ``(in_contact, penetrating)`` the law solver gives contacts seen through no
    compliance: neither wire nor strip yields, so the penetration stays ``x_r`` (m) and its rate ``x_r'`` (m/s)
    whatever the force, and the force is the law's alone. The solver takes the rate as ``delta / dt + e``, so
    ``e = x_r' - x_r / dt``; the starting states are the solver's first guess."""
    x_r, rate = np.broadcast_arrays(np.atleast_1d(np.asarray(x_r, float)), np.asarray(rate, float))
    n = len(x_r)
    nu, delta, in_c, pen, touch, _eng, _its, _touched, status = laws(
        np.zeros((n, n)), x_r.copy(), rate - x_r / DT_S, np.full(n, ALPHA_N_M), np.full(n, BETA_NS_M), DT_S,
        NONE, NONE, NONE, NONE, np.broadcast_to(in_contact, n).copy(), np.broadcast_to(penetrating, n).copy(), NO,
        False)
    assert status == SETTLED and not touch.any()
    np.testing.assert_array_equal(delta, x_r)
    return nu, in_c, pen


def test_static_penetration_gives_alpha_times_penetration(laws) -> None:
    x_r = np.array([1e-4, 2.4e-3, 0.01])
    force, in_c, pen = _rigid(laws, x_r, 0.0)
    assert force == pytest.approx(ALPHA_N_M * x_r, rel=1e-14)
    assert in_c.all() and not pen.any()


def test_separation_gives_no_force_whatever_the_rate(laws) -> None:
    x_r = np.array([-1e-3, -1e-3, 0.0, -1e-9])
    rate = np.array([0.5, -0.5, 2.0, 10.0])
    for start in (False, True):  # whether the pair was in contact before
        force, in_c, pen = _rigid(laws, x_r, rate, in_contact=start, penetrating=start)
        assert np.all(force == 0.0)
        assert not in_c.any() and not pen.any()


def test_damping_term_only_while_moving_into_the_wire(laws) -> None:
    x_r, rate = 2e-3, 0.01
    approaching, _, pen_in = _rigid(laws, x_r, rate)
    receding, _, pen_out = _rigid(laws, x_r, -rate, in_contact=True, penetrating=True)
    assert approaching[0] == pytest.approx(ALPHA_N_M * x_r + BETA_NS_M * rate, rel=1e-12)
    assert receding[0] == pytest.approx(ALPHA_N_M * x_r, rel=1e-12)
    assert pen_in[0] and not pen_out[0]


def test_force_is_never_tensile(laws) -> None:
    rng = np.random.default_rng(7)
    n = 200
    x_r = rng.uniform(-0.01, 0.01, n)
    rate = rng.uniform(-2.0, 2.0, n)
    force, _, _ = _rigid(laws, x_r, rate, rng.random(n) < 0.5, rng.random(n) < 0.5)
    assert np.all(force >= 0.0)
    assert np.all(force[x_r <= 0.0] == 0.0)
    # and beta never pulls: the force is at least alpha x_r while penetrating
    assert np.all(force[x_r > 0.0] >= ALPHA_N_M * x_r[x_r > 0.0])
    # the whole law, whichever state the solver started from (the rate passes through delta / dt + e, so
    # it is exact to rounding only)
    assert force == pytest.approx(penalty_force(x_r, rate, ALPHA_N_M, BETA_NS_M), rel=1e-12, abs=1e-9)


def test_a_yielding_contact_settles_on_the_law_at_the_penetration_it_is_left_with(laws) -> None:
    """Seen through a compliance ``c`` (the wire and strip yield), a force ``lambda`` leaves the penetration
    ``delta = d* - c lambda``; the solver must return a ``lambda`` that the law gives at that ``delta`` and its rate
    ``delta / dt + e``, or, where none does (the law jumps at ``delta = 0`` while approaching), the touching
    state ``delta = 0`` with ``0 <= lambda <= beta max(e, 0)``."""
    rng = np.random.default_rng(3)
    touching = 0
    for _ in range(300):
        c = 10.0 ** rng.uniform(-7.0, -4.0)
        d_star, e = rng.normal(0.0, 3e-3), rng.normal(0.0, 0.2)
        start = bool(rng.random() < 0.5)
        nu, delta, _in, _pen, touch, _eng, _its, _t, status = laws(
            np.array([[c]]), np.array([d_star]), np.array([e]), np.array([ALPHA_N_M]), np.array([BETA_NS_M]), DT_S,
            NONE, NONE, NONE, NONE, np.array([start]), np.array([start]), NO, False)
        assert status == SETTLED
        if touch[0]:
            touching += 1
            assert delta[0] == 0.0
            assert 0.0 <= nu[0] <= BETA_NS_M * max(e, 0.0)
            assert nu[0] == pytest.approx(min(d_star / c, BETA_NS_M * e), rel=1e-12)
        else:
            assert delta[0] == pytest.approx(d_star - c * nu[0], rel=1e-12, abs=1e-18)
            law = penalty_force(delta[0], delta[0] / DT_S + e, ALPHA_N_M, BETA_NS_M)
            assert nu[0] == pytest.approx(float(law), rel=1e-12, abs=1e-12)
    assert 0 < touching < 300  # both branches were met


# ------------------------------------------------------------------------------------------------------
# Pair search
# ------------------------------------------------------------------------------------------------------
STRIP_HALF_WIDTH_M = 0.6
STRIP_X_M = 0.25
STRIP_Z_M = 5.30


def _strip() -> tuple[np.ndarray, np.ndarray]:
    return (np.array([STRIP_X_M, -STRIP_HALF_WIDTH_M, STRIP_Z_M]),
            np.array([STRIP_X_M, STRIP_HALF_WIDTH_M, STRIP_Z_M]))


def test_inclined_wire_crossing_the_strip_gives_hand_computed_s_r_gap() -> None:
    # wire chord from A to B: 1 m along X, rising 0.02 m, 0.1 m off the track centre
    a = np.array([0.0, 0.1, 5.31])
    b = np.array([1.0, 0.1, 5.33])
    slope = (b[2] - a[2]) / (b[0] - a[0])
    theta = math.atan(slope)
    p, q = _strip()
    pairs = find_contact_pairs(a[None], b[None], p, q)
    assert len(pairs) == 1
    pair = pairs[0]
    dz = a[2] + slope * (STRIP_X_M - a[0]) - STRIP_Z_M  # wire above strip at the strip: 0.015 m
    assert pair.element == 0
    assert pair.gap_m == pytest.approx(dz * math.cos(theta), rel=1e-12)
    x_cross = STRIP_X_M - dz * math.sin(theta) * math.cos(theta)
    assert pair.s == pytest.approx((x_cross - a[0]) / (b[0] - a[0]), rel=1e-12)
    assert pair.r == pytest.approx((a[1] + STRIP_HALF_WIDTH_M) / (2 * STRIP_HALF_WIDTH_M), rel=1e-12)
    # normal t_w x t_p, unit, upwards
    t_w = (b - a) / np.linalg.norm(b - a)
    t_p = (q - p) / np.linalg.norm(q - p)
    assert pair.normal == pytest.approx(np.cross(t_w, t_p), abs=1e-15)
    assert np.linalg.norm(pair.normal) == pytest.approx(1.0, rel=1e-15)
    assert pair.normal[2] > 0.0
    # the crossing point satisfies A + s (B - A) - P - r (Q - P) = g n
    assert a + pair.s * (b - a) - p - pair.r * (q - p) == pytest.approx(pair.gap_m * pair.normal, abs=1e-14)


def test_normal_points_up_whatever_the_direction_of_the_chords() -> None:
    a = np.array([0.0, 0.1, 5.31])
    b = np.array([1.0, 0.1, 5.33])
    p, q = _strip()
    forward = find_contact_pairs(a[None], b[None], p, q)[0]
    for wire_a, wire_b, strip_a, strip_b in ((b, a, p, q), (a, b, q, p), (b, a, q, p)):
        pair = find_contact_pairs(wire_a[None], wire_b[None], strip_a, strip_b)[0]
        assert pair.normal[2] > 0.0
        assert pair.normal == pytest.approx(forward.normal, abs=1e-15)
        assert pair.gap_m == pytest.approx(forward.gap_m, rel=1e-12)


def test_strip_above_the_wire_gives_a_negative_gap_equal_to_minus_penetration() -> None:
    penetration = 2.4e-3
    a = np.array([0.0, 0.0, STRIP_Z_M - penetration])
    b = np.array([1.0, 0.0, STRIP_Z_M - penetration])
    pair = find_contact_pairs(a[None], b[None], *_strip())[0]
    assert pair.gap_m == pytest.approx(-penetration, rel=1e-12)
    assert pair.normal == pytest.approx([0.0, 0.0, 1.0], abs=1e-15)
    assert pair.s == pytest.approx(STRIP_X_M, rel=1e-12)
    assert pair.r == pytest.approx(0.5, rel=1e-12)


def _random_search_poses(trials: int = 60):
    """A kinked, staggered wire of 0.25 m chords against a panhead of strips and inclined horns, in many
    random poses: crossings, near misses at kinks, parallel elements and elements that miss."""
    rng = np.random.default_rng(7)
    for _trial in range(trials):
        x = np.arange(-1.0, 1.01, 0.25)
        wire = np.column_stack([x, 0.3 * rng.standard_normal() + 0.05 * rng.standard_normal(len(x)),
                                5.3 + 0.01 * rng.standard_normal(len(x))])
        y = np.linspace(-0.8, 0.8, 9)
        strip = np.column_stack([0.02 * rng.standard_normal(len(y)), y, 5.3 + 0.01 * rng.standard_normal(len(y))])
        horn = np.array([[0.0, 0.8, 5.3], [0.0, 1.0, 5.2]])
        sa = np.vstack([strip[:-1], horn[:1], [[0.0, -0.3, 5.31]]])
        sb = np.vstack([strip[1:], horn[1:], [[0.25, -0.3, 5.31]]])  # the last one runs along the wire
        yield wire[:-1], wire[1:], sa, sb


def _compiled_nearest(wa, wb, sa, sb):
    from catsim_core.solver.kernels import LineKernels

    kernels = LineKernels(np.ones((1, 1)), "compiled")
    return kernels.nearest(np.stack([wa, wb], axis=1), sa, sb)


@pytest.mark.parametrize("search", [
    "vectorised",
    pytest.param("compiled", marks=pytest.mark.skipif(not compiled_available(), reason="numba not installed")),
])
def test_nearest_search_gives_the_first_pair_of_the_scalar_search_for_every_panhead_element(search) -> None:
    found = 0
    trials = 60
    # the compiled search does the scalar search's arithmetic operation for operation: equal bit for bit
    tol = 1e-12 if search == "vectorised" else 0.0
    for wa, wb, sa, sb in _random_search_poses(trials):
        res = nearest_contact_pairs(wa, wb, sa, sb) if search == "vectorised" else _compiled_nearest(wa, wb, sa, sb)
        for j in range(len(sa)):
            pairs = find_contact_pairs(wa, wb, sa[j], sb[j])
            assert res.found[j] == bool(pairs)
            if pairs:
                found += 1
                first = pairs[0]
                assert res.element[j] == first.element
                assert res.s[j] == pytest.approx(first.s, abs=tol)
                assert res.r[j] == pytest.approx(first.r, abs=tol)
                assert res.gap_m[j] == pytest.approx(first.gap_m, abs=tol)
                assert res.normal[j] == pytest.approx(first.normal, abs=tol)
    # the wire crosses one strip element in nearly every pose: the comparison covered real crossings
    assert found >= 0.8 * trials


def test_parallel_segments_give_no_pair() -> None:
    p, q = _strip()
    a = np.array([[STRIP_X_M, -0.5, 5.31], [STRIP_X_M + 0.1, -0.5, 5.31]])
    b = a + np.array([0.0, 1.0, 0.0])  # along Y, like the strip
    assert find_contact_pairs(a, b, p, q) == []


def test_wire_beside_the_strip_gives_no_pair() -> None:
    p, q = _strip()
    a = np.array([[1.0, 0.0, 5.31]])  # the whole element is ahead of the strip
    b = np.array([2.0, 0.0, 5.31])[None]
    assert find_contact_pairs(a, b, p, q) == []
    a = np.array([[0.0, 0.8, 5.31]])  # beyond the end of the strip
    b = np.array([1.0, 0.8, 5.31])[None]
    assert find_contact_pairs(a, b, p, q) == []


def test_several_candidates_report_the_crossing_one_at_its_index() -> None:
    x = np.linspace(-0.5, 1.0, 7)  # nodes 0.25 m apart
    z = 5.31 + 0.01 * x
    nodes = np.stack([x, np.zeros_like(x), z], axis=1)
    p, q = _strip()
    pairs = find_contact_pairs(nodes[:-1], nodes[1:], p, q)
    assert len(pairs) == 1
    pair = pairs[0]
    dz = z[3] - STRIP_Z_M  # node 3 is at the strip's X
    theta = math.atan(0.01)
    x_cross = STRIP_X_M - dz * math.sin(theta) * math.cos(theta)  # just before node 3: element 2
    assert pair.element == 2
    assert pair.s == pytest.approx((x_cross - x[2]) / (x[3] - x[2]), rel=1e-12)
    assert pair.gap_m == pytest.approx(dz * math.cos(theta), rel=1e-12)


def test_crossing_at_a_shared_node_is_reported_once() -> None:
    x = np.linspace(-0.5, 1.0, 7)
    z = 5.31 + 0.01 * x
    nodes = np.stack([x, np.zeros_like(x), z], axis=1)
    p, q = (np.array([STRIP_X_M, y, z[3]]) for y in (-STRIP_HALF_WIDTH_M, STRIP_HALF_WIDTH_M))
    pairs = find_contact_pairs(nodes[:-1], nodes[1:], p, q)
    assert len(pairs) == 1
    assert (pairs[0].element, pairs[0].s) in ((2, 1.0), (3, 0.0))
    assert pairs[0].gap_m == pytest.approx(0.0, abs=1e-15)


# ------------------------------------------------------------------------------------------------------
# EN 50318 model: contact deflection in the initial state
# ------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def en50318() -> Initial:
    # one BLAS thread, as solver/banded.py asks: with two, the banded Cholesky of the stepper takes ten
    # times longer, and minutes on a loaded machine
    with OneBlasThread():
        model = build_model(load_scenario(bundled_scenario("en50318_2002")))
        state = LinearizedStepper(model.system).initial_state()
        return model, state, outputs(model.system, state)


def test_initial_contact_force_is_the_static_uplift_and_penetration_f_over_alpha(en50318: Initial) -> None:
    model, state, out = en50318
    F0 = model.pantographs[0].static_uplift_N
    alpha = model.system.pantographs[0].contact_stiffness_N_m
    assert out.contact_force_N[0] == pytest.approx(F0, rel=1e-12)
    assert out.gap_m[0] == pytest.approx(-F0 / alpha, rel=1e-12)
    assert out.in_contact[0]
    # the initial deflection keeps every dropper clamp engaged: none would push (slack set empty)
    line = model.line
    tension = line.clamp_static_N + line.clamp_stiffness_N_m * (state.u[line.clamp_messenger] - state.u[line.clamp_top])
    assert np.all(tension > 0.0)
    assert not state.slack.any()


def test_initial_gap_is_the_geometric_gap_between_strip_and_deflected_wire(en50318: Initial) -> None:
    """Rebuild the contact geometry of the initial state by hand: the contact wire's static positions
    plus ``u0``, the collector strip across the track at the head's height. The strip must then sit
    ``F0 (1 / alpha + h / (6 T))`` inside the wire (the penalty spring and the in-element kink's mean), right
    under the pantograph. (A search made with the strip at the
    still-unset head height, 5.25 m below the wire, slides the pair along the sloping wire by
    ``h tan(slope)``: 8.7 mm and 1.1 % of penetration here.)"""
    model, state, out = en50318
    F0 = model.pantographs[0].static_uplift_N
    alpha = model.system.pantographs[0].contact_stiffness_N_m
    half = model.pantographs[0].working_half_width_m
    x_p = model.pantograph_x_m(0)[0]
    dofs = model.contact_dofs[:, :3]
    wire = model.contact_static_m + np.where(dofs >= 0, state.u[np.maximum(dofs, 0)], 0.0)
    near = np.flatnonzero(np.abs(model.contact_x_m - x_p) < 1.0)
    z_head = out.head_height_m[0]
    pairs = find_contact_pairs(wire[near[:-1]], wire[near[1:]], np.array([x_p, -half, z_head]),
                               np.array([x_p, half, z_head]))
    assert pairs
    # inside the wire by F0 (1 / alpha + h / (6 T)): the penalty spring and the in-element kink's mean
    (element,) = [p.element for p in state.pairs.values()]
    h, tension = model.line.wire_lengths_m[element], model.line.wire_tension_N[element]
    assert pairs[0].gap_m == pytest.approx(-F0 * (1.0 / alpha + h / (6.0 * tension)), rel=1e-3)
    # and the contact point the state reports lies under the pantograph
    assert out.contact_point_m[0, 0] == pytest.approx(x_p, abs=1e-3)


def test_initial_uplift_is_the_static_response_to_the_uplift_force(en50318: Initial) -> None:
    """The linearised initial deflection ``K u0 = b F0`` against the nonlinear static solve of the line
    with F0 applied at the contact node (with slack droppers): the same uplift within 1 %."""
    model, state, _ = en50318
    F0 = model.pantographs[0].static_uplift_N
    x_p = model.pantograph_x_m(0)[0]
    station = int(np.argmin(np.abs(model.contact_x_m - x_p)))
    assert model.contact_x_m[station] == pytest.approx(x_p, abs=1e-9)  # the run starts at a node
    structure = model.ocl.structure
    uz = DOF_PER_NODE * model.ocl.contact_nodes[station] + 2
    load = np.zeros(structure.n_dof)
    load[uz] = F0
    nonlinear = static_equilibrium(structure, model.ops, load_N=load, u0=model.static.u)
    uplift = nonlinear.u[uz] - model.static.u[uz]
    assert state.u[model.contact_dofs[station, 2]] == pytest.approx(uplift, rel=1e-2)


def test_the_in_element_kink_is_the_strings_kink_averaged_over_the_element() -> None:
    """A taut string of length h and tension T kinks by s (1 - s) h / T under a unit force at s h; the contact
    takes its mean over the element, h / (6 T), at every s."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), ["line.n_spans=3", "operation.start_m=30",
                                                                         "operation.end_m=120",
                                                                         "output.statistics_start_m=50",
                                                                         "output.statistics_end_m=100"]))
    line = model.system.line
    h, tension = line.wire_lengths_m[7], line.wire_tension_N[7]
    def kink(s: float) -> float:
        return s * (1.0 - s) * h / tension

    mean = (kink(0.0) + 4.0 * kink(0.5) + kink(1.0)) / 6.0  # Simpson's rule, exact for a parabola
    for at in (0.0, 0.3, 1.0):
        assert line.contact_local_compliance(7, at) == pytest.approx(mean, rel=1e-15)
        assert line.contact_local_compliance(7, at) == pytest.approx(h / (6.0 * tension), rel=1e-15)


@pytest.mark.parametrize(("pointwise", "scheme"), [(False, ()), (True, ()), (False, ("chord", "wire_point")),
                                                   (True, ("chord", "wire_point"))])
def test_no_chatter_before_a_support_at_half_a_millisecond(monkeypatch, pointwise: bool,
                                                           scheme: tuple[str, ...]) -> None:
    """EN 50318 at 250 km/h with dt = 0.5 ms over a support: the strip stays on the wire and the raw force
    before the support is no rougher than in the span, except with the scheme before (chords, the damper's
    rate at a wire point) and the kink added pointwise: there the damper-held contact meets the bare node
    masses, the force spikes at the nodes and the strip leaves the wire (measured over 240-360 m: 683-720 N at
    the element ends, 8.7 % loss before the supports). The kink's element mean removed that; on the beam's
    cubic with the rate along the path the pointwise kink stays on the wire too (the kink's change along the
    path is not counted as approach, as the wire-point rate does not count it either)."""
    from catsim_core.simulation import simulate
    from catsim_core.solver.system import LineSystem

    if pointwise:
        monkeypatch.setattr(LineSystem, "contact_local_compliance",
                            lambda self, e, s: s * (1.0 - s) * self.wire_lengths_m[e] / self.wire_tension_N[e])
    chosen = [f"solver.contact_interpolation={scheme[0]}", f"solver.contact_rate={scheme[1]}"] if scheme else []
    result = simulate(load_scenario(bundled_scenario("en50318_2002"), [
        "operation.speed_km_h=250", "solver.time_step_s=0.0005", "operation.start_m=200", "operation.end_m=305",
        "output.statistics_start_m=230", "output.statistics_end_m=300", *chosen]))
    (stats,) = result.statistics
    zones = stats.support_zones
    assert zones is not None
    if pointwise and scheme:
        assert zones.contact_loss_percent > 1.0 and zones.raw_std_N > 1.5 * zones.inside_raw_std_N
    else:
        assert zones.contact_loss_percent == 0.0 and zones.raw_std_N <= 1.5 * zones.inside_raw_std_N


def _en_std_N(dt_s: float, *overrides: str) -> float:
    from catsim_core.simulation import simulate

    result = simulate(load_scenario(bundled_scenario("en50318_2002"), [
        "operation.speed_km_h=250", f"solver.time_step_s={dt_s}", "operation.start_m=200", "operation.end_m=305",
        "output.statistics_start_m=230", "output.statistics_end_m=300", *overrides]))
    return result.statistics[0].contact_force.std_N


def test_the_damper_rate_along_the_path_converges_in_the_time_step() -> None:
    """Halving dt on EN 50318 at 250 km/h: with the damper's rate along the contact's path the filtered
    standard deviation moves by under 0.75 % (measured 28.48 -> 28.49 N, 28.55 N at 0.25 ms); with the rate
    at a fixed wire point on chords (the scheme before) by more than 1.5 % (29.85 -> 29.20 N: first order in
    dt, towards the path rate's value; with the tension on the chords only, ``solver.tension_stiffness =
    "chord"``: 28.61 -> 28.42 N and 29.78 -> 29.14 N)."""
    path = [_en_std_N(dt) for dt in (1e-3, 5e-4)]
    before = [_en_std_N(dt, "solver.contact_interpolation=chord", "solver.contact_rate=wire_point")
              for dt in (1e-3, 5e-4)]
    assert abs(path[1] - path[0]) <= 0.0075 * path[1]
    assert abs(before[1] - before[0]) >= 0.015 * before[1]
    assert before[0] > path[0]


@pytest.mark.parametrize(("interpolation", "tension", "loss_range"), [
    ("hermite", "consistent", (0.0, 0.0)), ("chord", "consistent", (0.1, 0.5)), ("chord", "chord", (2.0, 3.5))])
def test_the_path_rate_on_a_coarse_mesh_needs_the_cubic(tmp_path, interpolation: str, tension: str,
                                                         loss_range: tuple[float, float]) -> None:
    """0.5 m elements at 300 km/h (the FMU tests' short line): on the beam's cubic the strip stays on the wire;
    on chords, whose displacement bends at every node under the contact force, the rate along the path jumps
    there and the strip chatters. The tension's stiffness on the rotations (``solver.tension_stiffness``)
    takes most of the bend out of the nodes, but not all (measured: 0.00 on the cubic, 0.24 % contact loss on
    chords; 2.61 % on chords with the tension on the chords only)."""
    from catsim_core.simulation import simulate

    path = tmp_path / "short.toml"
    path.write_text(short_scenario_text(40.0, 75.0))
    result = simulate(load_scenario(path, [f"solver.contact_interpolation={interpolation}", "operation.end_m=80",
                                           f"solver.tension_stiffness={tension}"]))
    loss = result.statistics[0].contact_force.contact_loss_percent
    assert loss_range[0] <= loss <= loss_range[1]


def _raw_max_N(h_m: float, dt_s: float, rest_shape: str) -> tuple[float, float]:
    """EN 50318 at 250 km/h over the supports at 240 and 300 m: the raw contact force's maximum over 230-300 m and
    the filtered standard deviation (N)."""
    from catsim_core.simulation import simulate

    result = simulate(load_scenario(bundled_scenario("en50318_2002"), [
        "operation.speed_km_h=250", f"solver.time_step_s={dt_s}", f"solver.element_length_m={h_m}",
        "operation.start_m=200", "operation.end_m=305", "output.statistics_start_m=230",
        "output.statistics_end_m=300", f'line.contact_wire_rest_shape="{rest_shape}"']))
    x, force = result.history.position_m[:, 0], result.history.contact_force_N[:, 0]
    inside = (x >= 230.0) & (x <= 300.0)
    return float(force[inside].max()), result.statistics[0].contact_force.std_N


@pytest.mark.slow
def test_the_raw_maximum_after_a_steady_arm_converges_on_a_straight_wire() -> None:
    """Issue 12's gate on the raw force: halving h and dt (0.25 m, 1 ms to 0.125 m, 0.5 ms) moves the raw
    maximum, 0.07-0.2 m after a steady arm, by 10 % or less on a contact wire straight when free of bending
    (its static solve rounds the steady arm's corner over sqrt(EI / T)). With the installed polyline free of
    bending the cubic rounds the corner over the two elements beside it, its curvature doubles with each
    halving, and the raw maximum fails the same gate (measured over 230-300 m: 302 -> 289 N against
    379 -> 422 N; with the tension on the chords only 294 -> 283 N against 368 -> 420 N)."""
    straight = [_raw_max_N(h, dt, "straight")[0] for h, dt in ((0.25, 1e-3), (0.125, 5e-4))]
    installed = [_raw_max_N(h, dt, "installed")[0] for h, dt in ((0.25, 1e-3), (0.125, 5e-4))]
    assert abs(straight[1] - straight[0]) <= 0.10 * straight[0]
    assert installed[1] > 1.10 * installed[0]
