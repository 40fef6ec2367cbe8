"""The pantographs' part of a step (:mod:`catsim_core.solver.pantographs`) on the 3D frame: the predictor from the
banded factor of ``S_p`` against a dense solve of its definition, and a panhead point's load vector against
the motion of the point it describes."""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core.accelerators import compiled_available
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.state import PantographInputs

needs_numba = pytest.mark.skipif(not compiled_available(), reason="numba not installed")


@pytest.fixture(scope="module")
def crossing():
    return build_model(load_scenario(bundled_scenario("koyama2021_crossing")))


@pytest.mark.parametrize("kernels", ["numpy", pytest.param("compiled", marks=needs_numba)])
def test_frame_predictor_solves_its_newmark_equation(kernels: str) -> None:
    model = build_model(load_scenario(bundled_scenario("koyama2021_crossing"), [f"solver.kernels={kernels}"]))
    stepper = LinearizedStepper(model.system)
    ops = stepper.pantographs
    assert ops._frames[0] is not None  # the 330-DOF frame takes the banded path
    state = stepper.initial_state()
    rng = np.random.default_rng(7)
    n = model.system.pantographs[0].model.n_dof
    state.q[0], state.qd[0], state.qdd[0] = 1e-3 * rng.standard_normal((3, n))
    inp = PantographInputs(lift_N=12.0, base_dz_m=2e-3, base_vz_m_s=-0.05)
    (q_star,) = ops.predictors(state, [inp])
    # S_p q* = f + M (c0 q + c2 q' + c3 q'') + C (c1 q + c4 q' + c5 q''), S_p = K + c1 C + c0 M
    ps = model.system.pantographs[0]
    p, nm = ps.model, model.system.plan.newmark
    f = p.force(ps.lift_N + inp.lift_N, inp.base_dz_m, inp.base_vz_m_s)
    q, qd, qdd = state.q[0], state.qd[0], state.qdd[0]
    rhs = (f + p.mass_kg @ (nm.c0 * q + nm.c2 * qd + nm.c3 * qdd)
           + p.damping @ (nm.c1 * q + nm.c4 * qd + nm.c5 * qdd))
    expected = np.linalg.solve(p.stiffness + nm.c1 * p.damping + nm.c0 * p.mass_kg, rhs)
    np.testing.assert_allclose(q_star, expected, rtol=0.0, atol=1e-11 * np.abs(expected).max())


def test_point_load_is_the_points_translation_along_the_direction(crossing) -> None:
    # a . q is the displacement along n of the point at r on the element: ((1 - r) x_a + r x_b) . n, each end
    # node moved by q at its translation DOFs (model module docstring)
    p = crossing.system.pantographs[0].model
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
