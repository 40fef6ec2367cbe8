"""The pantographs' part of a step (:mod:`catsim_core.solver.pantographs`) and the panhead geometry the contact
search starts from: the 3D frame's predictor from the banded factor of ``S_p`` against a dense solve of its
definition, a panhead point's load vector against the motion of the point it describes, the compiled head nodes
against the Python ones, a pair's vectors in two compiled calls against the steps they replace, and a
diverged panhead stopping the step."""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core.accelerators import compiled_available
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.errors import StepError
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.state import PantographInputs

needs_numba = pytest.mark.skipif(not compiled_available(), reason="numba not installed")


@pytest.fixture(scope="module")
def crossing():
    return build_model(load_scenario(bundled_scenario("koyama2021_crossing")))


def _predictor_against_its_equation(name: str, kernels: str, seed: int):
    """A stepper of scenario ``name``, a state of random pantograph motion, its predictor ``q*`` and the dense
    solve of the predictor's definition: S_p q* = f + M (c0 q + c2 q' + c3 q'') + C (c1 q + c4 q' + c5 q''),
    S_p = K + c1 C + c0 M."""
    model = build_model(load_scenario(bundled_scenario(name), [f"solver.kernels={kernels}"]))
    stepper = LinearizedStepper(model.system)
    state = stepper.initial_state()
    rng = np.random.default_rng(seed)
    n = model.system.pantographs[0].model.n_dof
    state.q[0], state.qd[0], state.qdd[0] = 1e-3 * rng.standard_normal((3, n))
    inp = PantographInputs(lift_N=12.0, base_dz_m=2e-3, base_vz_m_s=-0.05)
    (q_star,) = stepper.pantographs.predictors(state, [inp])
    ps = model.system.pantographs[0]
    p, nm = ps.model, model.system.plan.newmark
    f = p.force(ps.lift_N + inp.lift_N, inp.base_dz_m, inp.base_vz_m_s)
    q, qd, qdd = state.q[0].copy(), state.qd[0].copy(), state.qdd[0].copy()
    rhs = (f + p.mass_kg @ (nm.c0 * q + nm.c2 * qd + nm.c3 * qdd)
           + p.damping @ (nm.c1 * q + nm.c4 * qd + nm.c5 * qdd))
    s_p = p.stiffness + nm.c1 * p.damping + nm.c0 * p.mass_kg
    return stepper, state, q_star, np.linalg.solve(s_p, rhs), s_p, (q, qd, qdd), nm, rng


@pytest.mark.parametrize("kernels", ["numpy", pytest.param("compiled", marks=needs_numba)])
def test_frame_predictor_solves_its_newmark_equation(kernels: str) -> None:
    stepper, _state, q_star, expected, s_p, _q, _nm, _rng = _predictor_against_its_equation(
        "koyama2021_crossing", kernels, 7)
    ops = stepper.pantographs
    assert ops._frames[0] is not None  # the 330-DOF frame takes the banded path
    assert (ops._rhs_kernel is not None) == (kernels == "compiled")
    np.testing.assert_allclose(q_star, expected, rtol=0.0, atol=1e-11 * np.abs(expected).max())
    # the responses' rows S_p^-1 come from the same factor: S_p S_p^-1 = I
    np.testing.assert_allclose(s_p @ ops.s_inv[0], np.eye(len(q_star)), rtol=0.0, atol=1e-10)


@pytest.mark.parametrize("kernels", ["numpy", pytest.param("compiled", marks=needs_numba)])
def test_dense_predictor_and_update_solve_their_newmark_equations(kernels: str) -> None:
    """The two-mass pantograph (dense, 2 DOF): the predictor (one compiled call with the compiled kernels)
    solves its equation; the update gives q = q* - response and Newmark's a = c0 dq - c2 v - c3 a_n,
    v = c1 dq - c4 v - c5 a_n."""
    stepper, state, q_star, expected, _s_p, (q, qd, qdd), nm, rng = _predictor_against_its_equation(
        "en50318_2002", kernels, 11)
    ops = stepper.pantographs
    assert ops._frames[0] is None and (ops._dense_kernels is not None) == (kernels == "compiled")
    np.testing.assert_allclose(q_star, expected, rtol=1e-13, atol=0.0)
    response = 1e-4 * rng.standard_normal(len(q_star))
    ops.update(state, [q_star], [response])
    du = q_star - response - q
    np.testing.assert_allclose(state.q[0], q_star - response, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(state.qdd[0], nm.c0 * du - nm.c2 * qd - nm.c3 * qdd, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(state.qd[0], nm.c1 * du - nm.c4 * qd - nm.c5 * qdd, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("name", ["koyama2021_crossing", "en50318_2002"])
def test_point_load_is_the_points_translation_along_the_direction(name: str) -> None:
    # a . q is the displacement along n of the point at r on the element: ((1 - r) x_a + r x_b) . n, each end
    # node moved by q at its translation DOFs (model module docstring); the lumped head's two nodes share a DOF
    p = build_model(load_scenario(bundled_scenario(name))).system.pantographs[0].model
    rng = np.random.default_rng(3)
    q = rng.standard_normal(p.n_dof)
    n = np.array([0.1, -0.2, 0.97]) / np.linalg.norm([0.1, -0.2, 0.97])
    d = p.node_dofs
    moved = np.where(d >= 0, q[np.maximum(d, 0)], 0.0)  # (n_nodes, 3)
    for element in range(len(p.elements)):
        for r in (0.0, 0.3, 1.0):
            dofs, w = p.point_load(element, r, n)
            a, b = p.elements[element]
            assert len(dofs) <= 6
            np.testing.assert_allclose(w @ q[dofs], ((1 - r) * moved[a] + r * moved[b]) @ n, rtol=1e-13, atol=1e-15)
            dense = np.bincount(dofs, w, minlength=p.n_dof)
            np.testing.assert_allclose(dense @ q, w @ q[dofs], rtol=1e-13, atol=1e-15)


@needs_numba
def test_compiled_head_nodes_are_the_python_ones_bit_for_bit(crossing) -> None:
    from catsim_core.solver import _compiled

    stepper = LinearizedStepper(crossing.system)
    kin, p = stepper.kinematics, crossing.system.pantographs[0].model
    rng = np.random.default_rng(11)
    for trial in range(20):
        origin = rng.normal(0.0, 50.0, 3)
        rot, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        rot.flags.writeable = trial % 2 == 0  # the kinematics' cached frames are read-only
        q = rng.normal(0.0, 0.01, p.n_dof)
        nodes, box = _compiled.head_nodes(origin, rot, p.nodes_m, np.asarray(p.node_dofs, np.int64), q)
        expected = kin.head_nodes(0, origin, rot, q)
        assert np.array_equal(nodes, expected)
        assert np.array_equal(box, [*expected[:, :2].min(axis=0), *expected[:, :2].max(axis=0)])


@needs_numba
@pytest.mark.parametrize("name", ["en50318_2002", "koyama2021_crossing"])
def test_a_pairs_vectors_in_two_compiled_calls_are_the_step_by_step_ones_bit_for_bit(name: str) -> None:
    # the lumped head (two nodes sharing a DOF) and the 3D frame: every pair of 120 steps, both ways
    model = build_model(load_scenario(bundled_scenario(name)))
    stepper = LinearizedStepper(model.system)
    fused = stepper.pair_vectors.fused
    assert fused is not None  # compiled kernels, two-sided factor, contact on the cubic: the default
    state = stepper.initial_state()
    inputs = [PantographInputs() for _ in model.system.pantographs]
    plan, compared = model.system.plan, 0
    for _ in range(120):
        stepper.step(state, inputs)
        x_next = plan.pantograph_x_m(state.step + 1)
        for i, ps in enumerate(model.system.pantographs):
            lever = state.head_reference_m[i] - ps.model.base_height_m
            pose = inputs[i].pose()
            _origin, rot = stepper.kinematics.head_frame(i, x_next[i], lever, pose)
            for pair in stepper.search.pairs(i, x_next[i], state.u, state.q[i], lever, pose):
                stepper.pair_vectors.fused = None
                expected = stepper.pair_vectors.of(i, pair, rot)
                stepper.pair_vectors.fused = fused
                got = stepper.pair_vectors.of(i, pair, rot)
                for x, y in zip(got, expected):
                    assert np.array_equal(x, y)
                a, b = got[:2]
                s_inv = stepper.pantographs.s_inv[i]
                np.testing.assert_allclose(b, s_inv @ a, rtol=0.0, atol=1e-14 * np.abs(s_inv).max())
                compared += 1
    assert compared >= 120


@pytest.mark.parametrize("kernels", ["numpy", pytest.param("compiled", marks=needs_numba)])
def test_a_panhead_gone_to_nan_stops_the_step_with_a_step_error(kernels: str) -> None:
    model = build_model(load_scenario(bundled_scenario("koyama2021_crossing"), [f"solver.kernels={kernels}"]))
    stepper = LinearizedStepper(model.system)
    state = stepper.initial_state()
    p = model.system.pantographs[0].model
    state.q[0][p.node_dofs[-1, 2]] = np.nan  # the last contact node's height
    with pytest.raises(StepError, match="pantograph 1 at .* not finite"):
        stepper.step(state, [PantographInputs()])
