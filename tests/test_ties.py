"""Crossing clamps solved as ties, each line numbered on its own (``solver.crossing_clamps = "ties"``).

A crossing clamp joins two lines. Inside the banded effective matrix it needs the lines numbered side by side
(reverse Cuthill-McKee), and the band is then as wide as both lines together wherever they run together. As
a tie (:class:`catsim_core.solver.system.Ties`) it leaves the factor and its force becomes an unknown of the
step: the band is one line's, and the solution is the same to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from catsim_core.accelerators import compiled_available
from catsim_core.fem.model import DOF_PER_NODE
from catsim_core.model import Model, build_model
from catsim_core.ocl.network import _renumber
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.system import Ties

needs_numba = pytest.mark.skipif(not compiled_available(), reason="numba not installed")

# the crossing's pantograph from 110 to 115 m of the turnout route: the side wire on the strips, the horn on
# the main wire, both wires at once (README, the crossing's Fig. 10 sequence), the clamp between them
_BOTH_WIRES = ["operation.start_m=110", "operation.end_m=115", "output.statistics_start_m=111",
               "output.statistics_end_m=114"]


def test_a_ties_matrix_is_k_times_w_w_transposed() -> None:
    # a spring k between DOFs a and b: K = k w w^T with w = e_b - e_a
    ties = Ties(dof_a=np.array([0, 4]), dof_b=np.array([3, 1]), stiffness_N_m=np.array([5.0e5, 2.0e3]))
    expected = np.zeros((6, 6))
    for a, b, k in [(0, 3, 5.0e5), (4, 1, 2.0e3)]:
        w = np.zeros(6)
        w[b], w[a] = 1.0, -1.0
        expected += k * np.outer(w, w)
    np.testing.assert_array_equal(ties.matrix(6).toarray(), expected)


def _built(name: str, clamps: str) -> tuple[Model, LinearizedStepper]:
    model = build_model(load_scenario(bundled_scenario(name), [f"solver.crossing_clamps={clamps}"]))
    return model, LinearizedStepper(model.system)


def _stepper(name: str, clamps: str) -> LinearizedStepper:
    return _built(name, clamps)[1]


def test_the_crossing_clamp_leaves_the_band_as_three_ties_of_its_stiffness() -> None:
    ties, band = _stepper("koyama2021_crossing", "ties"), _stepper("koyama2021_crossing", "band")
    model = build_model(load_scenario(bundled_scenario("koyama2021_crossing")))
    (clamp,) = model.network.crossing_springs
    t = ties.system.line.ties
    assert t is not None and band.system.line.ties is None
    # one component per direction of the clamp, each with its stiffness
    np.testing.assert_array_equal(t.stiffness_N_m, model.network.structure.springs.stiffness_N_m[clamp])
    # the band of one simple catenary (17, plus 3 for the dropper tops split around their neighbours:
    # fem.model.Structure.band_equations) instead of both lines side by side
    assert (ties.kd, band.kd) == (20, 53)


def _effective(stepper: LinearizedStepper, with_ties: bool = True) -> sp.csr_matrix:
    """``S`` of the stepper, with the ties' springs (and their damping) in it or not."""
    line = stepper.system.line
    k = line.k_struct if with_ties or line.ties is None else line.k_struct - line.ties.matrix(stepper.n)
    return (stepper.s_stiff * k + stepper.k_clamp + sp.diags(stepper.s_mass * line.mass)).tocsr()


def test_the_ties_effective_matrix_with_the_ties_in_is_the_band_schemes_renumbered() -> None:
    (m_ties, ties), (m_band, band) = _built("koyama2021_crossing", "ties"), _built("koyama2021_crossing", "band")
    # the band scheme's numbering: its nodes renumbered by reverse Cuthill-McKee, then its own equation order
    _, node_map = _renumber(m_ties.network.structure)
    g = m_ties.free
    perm = m_band.reduced[DOF_PER_NODE * node_map[g // DOF_PER_NODE] + g % DOF_PER_NODE]
    assert np.array_equal(np.sort(perm), np.arange(band.n))
    s_band = _effective(band)[perm][:, perm]
    assert abs(_effective(ties) - s_band).max() <= 1e-14 * abs(s_band).max()
    # the diagonal the nonlinear mode weighs its convergence test with is the whole matrix's, ties in it
    # (to rounding: the two numberings assemble their sums in other orders)
    np.testing.assert_allclose(ties.s_diagonal, band.s_diagonal[perm], rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(ties.system.line.mass, band.system.line.mass[perm])


def test_the_ties_compliances_are_w_transposed_s_inverse_w() -> None:
    # the fixed blocks of a step's compliance: tie against tie, tie against every dropper clamp, from the
    # packed windows, against a direct sparse solve of S (the factor's matrix, without the ties)
    stepper = _stepper("koyama2021_crossing", "ties")
    line, c = stepper.system.line, stepper.condensation
    ties = line.ties
    assert ties is not None
    lu = spla.splu(_effective(stepper, with_ties=False).tocsc())
    n_t, n_d = len(ties.dof_a), len(line.clamp_top)
    w_t = np.zeros((stepper.n, n_t))
    w_t[ties.dof_a, np.arange(n_t)], w_t[ties.dof_b, np.arange(n_t)] = -1.0, 1.0
    w_d = np.zeros((stepper.n, n_d))
    w_d[line.clamp_top, np.arange(n_d)], w_d[line.clamp_messenger, np.arange(n_d)] = -1.0, 1.0
    x_t = lu.solve(w_t)
    g_tt, g_td = w_t.T @ x_t, x_t.T @ w_d
    np.testing.assert_allclose(c._tie_gram, g_tt, rtol=0.0, atol=1e-10 * abs(g_tt).max())
    # the tie-clamp entries are small (the clamps are far from the crossing): against their own scale
    np.testing.assert_allclose(c._tie_clamp_gram, g_td, rtol=0.0, atol=1e-8 * abs(g_td).max())
    np.testing.assert_array_equal(c.tie_kc, -stepper.s_stiff * ties.stiffness_N_m)


def test_two_lines_without_a_clamp_keep_their_own_band() -> None:
    # the overlap: two tension lengths side by side over three spans, nothing joining them
    # each line's own half-bandwidth, 20; the band scheme's is reverse Cuthill-McKee's on the merged lines,
    # whose tie-breaking moves with scipy's version (26 before, 25 with scipy 1.17.1): wider, whatever it is
    ties, band = _stepper("overlap_section", "ties").kd, _stepper("overlap_section", "band").kd
    assert ties == 20
    assert band > ties


@pytest.mark.parametrize("kernels", ["numpy", pytest.param("compiled", marks=needs_numba)])
def test_ties_give_the_contact_forces_of_the_clamp_in_the_band(kernels: str) -> None:
    # both wires on the panhead and the clamp between them: every line's contact force within 1e-9 of the
    # peak (the two numberings round differently and drop different window tails below 1e-10)
    path = bundled_scenario("koyama2021_crossing")
    over = _BOTH_WIRES + [f"solver.kernels={kernels}"]
    band = simulate(load_scenario(path, over + ["solver.crossing_clamps=band"]))
    ties = simulate(load_scenario(path, over + ["solver.crossing_clamps=ties"]))
    f_band, f_ties = band.history.line_contact_force_N, ties.history.line_contact_force_N
    assert (f_band[:, 0, 0] > 0).any() and (f_band[:, 0, 1] > 0).any()  # both wires touched
    np.testing.assert_allclose(f_ties, f_band, rtol=0.0, atol=1e-9 * np.abs(f_band).max())
    assert ties.counters == band.counters


@needs_numba
def test_ties_in_the_nonlinear_mode_give_the_clamp_in_the_band() -> None:
    path = bundled_scenario("koyama2021_crossing")
    over = ["operation.start_m=110", "operation.end_m=114", "output.statistics_start_m=111",
            "output.statistics_end_m=113", "solver.mode=nonlinear"]
    band = simulate(load_scenario(path, over + ["solver.crossing_clamps=band"]))
    ties = simulate(load_scenario(path, over + ["solver.crossing_clamps=ties"]))
    f_band = band.history.line_contact_force_N
    np.testing.assert_allclose(ties.history.line_contact_force_N, f_band, rtol=0.0, atol=1e-9 * np.abs(f_band).max())
    assert ties.counters == band.counters


def test_the_overlap_numbered_line_by_line_gives_the_same_contact_forces() -> None:
    # both tension lengths' wires on the panhead in the overlap's middle span, numbered one after the other
    path = bundled_scenario("overlap_section")
    over = ["operation.start_m=175", "operation.end_m=200", "output.statistics_start_m=176",
            "output.statistics_end_m=199"]
    band = simulate(load_scenario(path, over + ["solver.crossing_clamps=band"]))
    ties = simulate(load_scenario(path, over + ["solver.crossing_clamps=ties"]))
    f_band = band.history.line_contact_force_N
    assert (f_band[:, 0, 0] > 0).any() and (f_band[:, 0, 1] > 0).any()
    np.testing.assert_allclose(ties.history.line_contact_force_N, f_band, rtol=0.0, atol=1e-9 * np.abs(f_band).max())
