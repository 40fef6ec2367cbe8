"""Crossing clamps solved as ties, each line numbered on its own (``solver.crossing_clamps = "ties"``).

A crossing clamp joins two lines. Inside the banded effective matrix it needs the lines numbered side by side
(reverse Cuthill-McKee), and the band is then as wide as both lines together wherever they run together. As
a tie (:class:`catsim_core.solver.system.Ties`) it leaves the factor and its force becomes an unknown of the
step: the band is one line's, and the solution is the same to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core.accelerators import compiled_available
from catsim_core.model import build_model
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


def _stepper(name: str, clamps: str) -> LinearizedStepper:
    return LinearizedStepper(build_model(load_scenario(bundled_scenario(name), [f"solver.crossing_clamps={clamps}"])).system)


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
    # the effective matrix with the ties back in is the band scheme's (same DOFs, other numbering)
    assert ties.n == band.n


def test_two_lines_without_a_clamp_keep_their_own_band() -> None:
    # the overlap: two tension lengths side by side over three spans, nothing joining them
    assert (_stepper("overlap_section", "ties").kd, _stepper("overlap_section", "band").kd) == (20, 26)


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
    np.testing.assert_allclose(ties.history.line_contact_force_N, f_band, rtol=0.0, atol=1e-8 * np.abs(f_band).max())
    assert ties.counters["newton_iterations"] == band.counters["newton_iterations"]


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
