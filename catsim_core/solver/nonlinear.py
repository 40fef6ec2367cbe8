"""Nonlinear time stepping: Newmark-beta with Newton-Raphson on the geometrically nonlinear residual.

The paper's method (Koyama et al. 2021, section 3.2): every step solves the full equation of motion

    M a(u) + C v(u) - f_elements(u_s + u) - f_external = sum_c b_c lambda_c + sum_j w_j mu_j

where ``f_elements`` is the geometrically exact cable action of every beam plus bending and springs
(:func:`catsim_core.fem.model.element_forces`), by Newton-Raphson iterations. Contact states (in contact,
penetrating) and dropper states (taut, slack) are frozen from the previous step within the iterations;
after convergence they are checked, and if they changed the step is computed once more with the states
of the first solution, which is then accepted (paper, section 3.2).

The iteration matrix is the effective stiffness at the static state, ``S = K_0 + c1 C + c0 M``, already
factorised for the linearized mode (modified Newton). At dt = 1 ms, ``S`` is dominated by ``c0 M`` and the
change of the tangent during a passage (uplift of a few cm on tensioned wires) is a small part of it, so
the iterations contract fast: on the EN 50318 line at 300 km/h the change of ``d`` falls from about 15 N in
the first iteration to 0.06, 0.02 and 1e-4 N (4.5 solves per step on average). The contact and
slack-dropper terms enter each iteration exactly, through the same condensation as the linearized mode.

Iteration ``k`` solves ``S u^{k+1} = r_n + d(u^k) + B nu`` with the linear predictor ``r_n`` and the
nonlinear correction ``d(u) = K_0 u + f_elements(u_s + u) + f_external``, which is zero for a linear
structure. Bending, torsion and springs are linear, so only the cable action remains in it:
``d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s)`` with the cable tangent ``K_c0`` at the static state.
Convergence: the iteration changes ``d`` by at most ``solver.newton_tolerance_N`` at every DOF
(``|d(u^{k+1}) - d(u^k)|_inf``, the out-of-balance force the last solve left).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from catsim_core.fem import beam
from catsim_core.fem.model import DOF_PER_NODE, BeamOperators, tangent_stiffness
from catsim_core.model import Model
from catsim_core.solver.linearized import LinearizedStepper, PantographInputs, StepError, StepperState


class NewtonConvergenceError(StepError):
    """Newton-Raphson did not converge within the iteration cap."""


class NonlinearStepper(LinearizedStepper):
    """Newmark-beta / Newton-Raphson step of the geometrically nonlinear model (see module docstring)."""

    def _setup(self, model: Model) -> None:
        super()._setup(model)
        st = model.ocl.structure
        beams = st.beams
        # translational DOFs of both ends of every beam, in reduced numbering (-1: constrained)
        ends = DOF_PER_NODE * beams.nodes[:, :, None] + np.arange(3)
        red = model.reduced[ends]  # (n_beams, 2, 3)
        keep = red >= 0
        cols = np.broadcast_to(np.arange(beams.nodes.shape[0] * 6).reshape(-1, 2, 3), red.shape)
        sign = np.broadcast_to(np.array([1.0, -1.0])[None, :, None], red.shape)
        # f_cable on the free DOFs = scatter @ (N e per beam, +1 on node i, -1 on node j)
        self._scatter = sp.csr_matrix((sign[keep], (red[keep], cols[keep])), shape=(model.n, red.size))
        self._ends = red
        # static chords from the reference chord and the static displacement difference (see beam.bar_forces)
        us = model.static.u.reshape(-1, DOF_PER_NODE)[beams.nodes, :3]
        self._chord_static = (st.positions_m[beams.nodes[:, 1]] - st.positions_m[beams.nodes[:, 0]]
                              + us[:, 1] - us[:, 0])
        self._f_static = self._cable_force(np.zeros(model.n))
        if self.kernels.kind == "compiled":
            # the same correction in one compiled pass over the beams: per beam the static bar force and
            # the static tangent block of the cable action (beam.bar_tangent, as assembled into K_c0)
            n_s, e_s, l_s = beam.bar_forces(self._chord_static, beams.rest_length_m, beams.ea_N)
            self._k_beam = np.ascontiguousarray(beam.bar_tangent(n_s, e_s, l_s, beams.rest_length_m, beams.ea_N))
            self._f_beam = np.ascontiguousarray(n_s[:, None] * e_s)
            self._ends_c = np.ascontiguousarray(red)
            self._d_work = np.empty(model.n)
            from catsim_core.solver import _compiled  # only with numba installed

            self._compiled = _compiled
            self._correction(np.zeros(model.n))  # compile it now, not in the first step (see kernels)
        slack = np.ones(len(st.springs.node_a), bool)
        zero_bending = BeamOperators(model.ops.dofs, np.zeros_like(model.ops.k_bend_global), model.ops.frames,
                                     model.ops.length_m)
        k_cable = tangent_stiffness(st, zero_bending, model.static.u, slack=slack, include_springs=False)
        self._k_cable = k_cable[model.free][:, model.free].tocsr()

    def _cable_force(self, u: np.ndarray) -> np.ndarray:
        """Forces of the exact cable action of all beams on the free DOFs at ``u_s + u`` (N)."""
        b = self.model.ocl.structure.beams
        disp = np.where(self._ends >= 0, u[np.maximum(self._ends, 0)], 0.0)
        n_ax, e, _ = beam.bar_forces(self._chord_static + disp[:, 1] - disp[:, 0], b.rest_length_m, b.ea_N)
        fe = n_ax[:, None] * e
        return self._scatter @ np.stack([fe, fe], axis=1).ravel()

    def _correction(self, u: np.ndarray) -> np.ndarray:
        """``d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s)`` on the free DOFs (N), a new array."""
        if self.kernels.kind == "compiled":
            b = self.model.ocl.structure.beams
            self._compiled.cable_correction(u, self._ends_c, self._chord_static, b.rest_length_m, b.ea_N,
                                            self._k_beam, self._f_beam, self._d_work)
            return self._d_work.copy()
        return self._k_cable @ u + self._cable_force(u) - self._f_static

    def _initial_state(self, inputs: list[PantographInputs] | None) -> StepperState:
        st = super()._initial_state(inputs)
        st.counters["newton_iterations"] = 0
        st.counters["state_retries"] = 0
        return st

    def _step(self, st: StepperState, inputs: list[PantographInputs]) -> StepperState:
        m = self.model
        solver = m.scenario.solver
        r_pred = self._line_predictor(st)
        prob = self._frozen_step_problem(st, inputs)
        slack, in_c, pen = st.slack.copy(), prob.in_contact, prob.penetrating
        # first iterate: the correction at the displacement Taylor-extrapolated over the step (its first
        # iteration's change is about 15 N on the EN 50318 line at 300 km/h, against about 40 N with the
        # correction itself extrapolated linearly from the last two steps)
        dt = m.dt
        d_k = self._correction(st.u + dt * st.v + (0.5 * dt * dt) * st.a)
        sol = None
        for attempt in range(2):
            for _it in range(solver.max_newton_iterations):
                st.counters["newton_iterations"] = st.counters.get("newton_iterations", 0) + 1
                sol = self._solve_step(prob, r_pred + d_k, slack, in_c, pen, st.counters, frozen=True)
                d_new = self._correction(sol.u)
                residual = float(np.max(np.abs(d_new - d_k)))
                d_k = d_new
                if residual <= solver.newton_tolerance_N:
                    break
            else:
                raise NewtonConvergenceError(
                    f"Newton-Raphson did not converge in {solver.max_newton_iterations} iterations at step "
                    f"{prob.step} (t = {prob.step * m.dt:.4f} s); out-of-balance force {residual:.3g} N")
            unchanged = (np.array_equal(sol.in_contact, in_c) and np.array_equal(sol.penetrating, pen)
                         and np.array_equal(sol.new_slack, slack))
            if unchanged or attempt == 1:
                break
            # states changed: compute the step once more with the states of the first solution
            in_c, pen, slack = sol.in_contact, sol.penetrating, sol.new_slack
            st.counters["state_retries"] = st.counters.get("state_retries", 0) + 1
        assert sol is not None
        n_c = len(prob.contacts)
        tensile = sol.in_contact & (sol.nu[:n_c] < 0.0)
        if tensile.any():
            # a frozen "in contact" state that pulls: never a tensile contact force, so solve once more
            # with those contacts released
            in_c = sol.in_contact & ~tensile
            for _it in range(solver.max_newton_iterations):
                sol = self._solve_step(prob, r_pred + d_k, sol.slack, in_c, sol.penetrating & in_c, st.counters,
                                       frozen=True)
                d_new = self._correction(sol.u)
                residual = float(np.max(np.abs(d_new - d_k)))
                d_k = d_new
                if residual <= solver.newton_tolerance_N:
                    break
        self._finish(st, prob, sol)
        return st
