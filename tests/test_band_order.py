"""The equation order of the line's DOFs: dropper tops split around their station for a narrower band."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from catsim_core.fem.model import DOF_PER_NODE
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.linearized import LinearizedStepper

SHORT = ["line.n_spans=3", "operation.start_m=30", "operation.end_m=120", "output.statistics_start_m=50",
         "output.statistics_end_m=100"]


def _half_bandwidth(matrix: sp.spmatrix) -> int:
    c = sp.coo_matrix(matrix)
    return int(np.max(np.abs(c.row - c.col)))


def test_dropper_tops_split_give_a_half_bandwidth_of_two_stations_plus_three_dofs():
    """Two wires interleaved node by node couple across a station at 2 * 6 + 5 = 17 equations; a dropper
    top in node order widens that by its 6 DOFs (23), split half before and half after by 3 (20)."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT))
    stepper = LinearizedStepper(model.system)
    assert stepper.kd == 2 * DOF_PER_NODE + 5 + DOF_PER_NODE // 2
    # the node-by-node order of the same structure gives the wider band
    s = stepper.s_stiff * model.k_struct + stepper.k_clamp + sp.diags(stepper.s_mass * model.mass)
    assert _half_bandwidth(s) == stepper.kd
    back = np.argsort(model.free)  # equations in ascending global DOF order
    assert _half_bandwidth(sp.csr_matrix(s)[back][:, back]) == 2 * DOF_PER_NODE + 5 + DOF_PER_NODE
    # every free DOF is one equation, and the maps are inverse to each other
    assert np.array_equal(np.sort(model.free), model.network.structure.free_dofs())
    assert np.array_equal(model.reduced[model.free], np.arange(model.n))


@pytest.mark.parametrize("name, over", [
    ("en50318_2002", ["operation.start_m=240", "operation.end_m=280", "output.statistics_start_m=250",
                      "output.statistics_end_m=270"]),
    ("en50318_2002", ["operation.start_m=240", "operation.end_m=260", "output.statistics_start_m=245",
                      "output.statistics_end_m=255", "solver.mode=nonlinear"]),
])
def test_the_equation_order_changes_only_the_rounding(monkeypatch, name, over):
    """The same passage with the equations node by node (free_dofs) and with the dropper tops split."""
    from catsim_core.fem.model import Structure
    from catsim_core.simulation import simulate

    scenario = load_scenario(bundled_scenario(name), over)
    split = simulate(scenario)
    monkeypatch.setattr(Structure, "band_equations", lambda self, split, off_band=None: self.free_dofs())
    plain = simulate(scenario)
    assert split.n_dof == plain.n_dof
    f_split, f_plain = split.history.contact_force_N, plain.history.contact_force_N
    np.testing.assert_allclose(f_split, f_plain, rtol=0.0, atol=1e-7 * np.abs(f_plain).max())
    np.testing.assert_allclose(split.history.support_uplift_m, plain.history.support_uplift_m, rtol=0.0, atol=1e-10)
    assert split.counters == plain.counters
