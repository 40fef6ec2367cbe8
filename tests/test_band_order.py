"""The equation order of the line's DOFs: dropper tops split around their station for a narrower band."""

from __future__ import annotations

import numpy as np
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
    stepper = LinearizedStepper(model)
    assert stepper.kd == 2 * DOF_PER_NODE + 5 + DOF_PER_NODE // 2
    # the node-by-node order of the same structure gives the wider band
    s = stepper.s_stiff * model.k_struct + stepper.k_clamp + sp.diags(stepper.s_mass * model.mass)
    assert _half_bandwidth(s) == stepper.kd
    back = np.argsort(model.free)  # equations in ascending global DOF order
    assert _half_bandwidth(sp.csr_matrix(s)[back][:, back]) == 2 * DOF_PER_NODE + 5 + DOF_PER_NODE
    # every free DOF is one equation, and the maps are inverse to each other
    assert np.array_equal(np.sort(model.free), model.network.structure.free_dofs())
    assert np.array_equal(model.reduced[model.free], np.arange(model.n))
