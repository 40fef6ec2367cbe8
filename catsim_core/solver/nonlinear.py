"""Nonlinear time stepping: Newmark-beta with Newton-Raphson on the geometrically nonlinear residual.

The paper's method (Koyama et al. 2021, section 3.2): every step solves the full equation of motion

    M a(u) + C v(u) - f_elements(u_s + u) - f_external = sum_c b_c lambda_c + sum_j w_j mu_j

where ``f_elements`` is the geometrically exact cable action of every beam plus bending and springs
(:func:`catsim_core.fem.model.element_forces`) and, with ``solver.tension_stiffness = "consistent"``, the
static tension's force on the beams' rotations ``-K_t u``, linear about the static state (not in
``element_forces``), by Newton-Raphson iterations.

The piecewise laws hold at every accepted step. The paper (section 3.2) freezes the contact and dropper
states within the iterations, checks them after convergence and computes the step once more with the
states found; what comes out of that second pass is accepted whatever it implies. Measured on EN 50318 at
250 km/h, such steps carried zero force with the strip 0.65 mm inside the wire, or 277 N with the gap
0.65 mm open, and made most of that mode's contact loss. Here every linear solve of an iteration iterates
the contact, dropper and stopper states to consistency (the linearized mode's exact solve), starting from
the states of the iteration before; the iterations stop when the nonlinear correction has settled, so the
accepted state satisfies the laws to within the Newton tolerance. Where the states keep flipping between
iterations and the correction does not settle, the step is cut in two halves of ``dt / 2`` (each cut again
if needed, down to ``dt / 16``) and ``run.counters.substeps`` counts the sub-steps. Every accepted step is
checked against the laws (:func:`catsim_core.solver.consistency.law_violation`):
``run.counters.contact_law_violations`` counts the steps that break one by more than 1e-6 m or 1e-3 N.

The iteration matrix is the effective stiffness at the static state, ``S = K_0 + c1 C + c0 M``, already
factorised for the linearized mode (modified Newton). At dt = 1 ms, ``S`` is dominated by ``c0 M`` and the
change of the tangent during a passage (uplift of a few cm on tensioned wires) is a small part of it, so
the iterations contract fast. The contact and slack-dropper terms enter each iteration exactly, through the
same condensation as the linearized mode.

Iteration ``k`` solves ``S u^{k+1} = r_n + d(u^k) + B nu`` with the linear predictor ``r_n`` and the
nonlinear correction ``d(u) = K_0 u + f_elements(u_s + u) + f_external``, which is zero for a linear
structure. Bending, torsion and springs are linear, and so is the static tension's stiffness on the beams'
rotations that ``K_0`` holds (``solver.tension_stiffness = "consistent"``: a force ``-K_t u`` about the
static state, like the bending), so only the cable action remains in it:
``d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s)`` with the chords' cable tangent ``K_c0`` at the static
state.

Convergence: the out-of-balance force the last solve left, ``r = d(u^{k+1}) - d(u^k)``, divided at every DOF
by that DOF's diagonal of ``S`` (the displacement it would give the DOF alone, a Jacobi estimate of what the
next iteration would change) is at most ``solver.newton_tolerance_m`` (default 2e-9 m). A force alone is the
wrong measure here: the error of the fixed tangent is the rotation of stiff bars (a 0.25 m contact-wire
element has EA / l = 5.6e7 N/m along it against about 1.9e6 N/m across), so a change of the vertical forces
leaves axial out-of-balance forces of half its size that move the wire by less than a nanometre, and the
next iteration turns them into vertical ones a hundred times smaller. Measured on EN 50318 at 300 km/h, the
largest change of ``d`` over four iterations went 24, 0.08, 0.03 and 2e-4 N (median over 1,100 steps), the
third almost all axial. A force tolerance of 0.01 N took 3.9 solves a step for that; the weighted test at
2e-9 m takes 3.2 and gives the contact force within 0.010 N of a run iterated to 1e-7 N (the 0.01 N test:
0.008 N). At 250 km/h: 3.0 solves and 0.0004 N (0.01 N: 3.5 solves and 0.015 N); on the paper's Table 1
case 3.0 solves and 0.012 N (0.01 N: 3.2 solves and 0.24 N). These figures predate the in-element kink's
element mean (:meth:`~catsim_core.solver.system.LineSystem.contact_local_compliance`); with it the three
passages took 3.16, 3.00 and 3.00 solves a step on chords, and on the beam's cubic with the damper's rate
along the path 3.27, 3.03 and 2.99; with the contact wire straight when free of bending 3.27, 3.01 and
2.98; with the static tension on the beams' rotations too (the default now) 3.18, 3.00 and 2.97.

:class:`NonlinearStepper` composes the linearized mode's frozen pieces (its predictor, contact search,
condensation, exact solve, and update) in its Newton loop; it does not subclass it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from catsim_core.fem import beam
from catsim_core.solver.condensation import StepProblem, StepSolution
from catsim_core.solver.consistency import law_violation
from catsim_core.solver.errors import ContactSearchError, StepError
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.newmark import NewmarkConstants
from catsim_core.solver.state import PantographInputs, State
from catsim_core.solver.system import CableSystem, System


class NewtonConvergenceError(StepError):
    """Newton-Raphson did not converge within the iteration cap."""


class CableCorrection:
    """``d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s)`` on the free DOFs (N), see the module docstring.

    Two implementations with the same result to rounding: sparse products (numpy kernels) and one compiled
    pass over the beams.

    Parameters
    ----------
    cable : CableSystem
    n : int
        Number of reduced DOFs.
    compiled : bool
    """

    def __init__(self, cable: CableSystem, n: int, compiled: bool):
        self.cable = cable
        red = cable.ends
        keep = red >= 0
        cols = np.broadcast_to(np.arange(red.shape[0] * 6).reshape(-1, 2, 3), red.shape)
        sign = np.broadcast_to(np.array([1.0, -1.0])[None, :, None], red.shape)
        # f_cable on the free DOFs = scatter @ (N e per beam, +1 on node i, -1 on node j)
        self._scatter = sp.csr_matrix((sign[keep], (red[keep], cols[keep])), shape=(n, red.size))
        self.f_static = self.cable_force(np.zeros(n))
        self.compiled = compiled
        if compiled:
            # per beam the static bar force and the static tangent block of the cable action
            # (beam.bar_tangent, as assembled into K_c0)
            n_s, e_s, l_s = beam.bar_forces(cable.chord_static_m, cable.rest_length_m, cable.ea_N)
            self._k_beam = np.ascontiguousarray(beam.bar_tangent(n_s, e_s, l_s, cable.rest_length_m, cable.ea_N))
            self._f_beam = np.ascontiguousarray(n_s[:, None] * e_s)
            self._ends_c = np.ascontiguousarray(red)
            self._d_work = np.empty(n)
            from catsim_core.solver import _compiled  # only with numba installed

            self._compiled = _compiled
            zero = np.zeros(n)
            self(zero)  # compile it now, not in the first step (see kernels)
            self.iterate(zero, zero, zero, zero, np.empty(n), np.empty(n))

    def cable_force(self, u: np.ndarray) -> np.ndarray:
        """Forces of the exact cable action of all beams on the free DOFs at ``u_s + u`` (N)."""
        c = self.cable
        disp = np.where(c.ends >= 0, u[np.maximum(c.ends, 0)], 0.0)
        n_ax, e, _ = beam.bar_forces(c.chord_static_m + disp[:, 1] - disp[:, 0], c.rest_length_m, c.ea_N)
        fe = n_ax[:, None] * e
        return self._scatter @ np.stack([fe, fe], axis=1).ravel()

    def iterate(self, u: np.ndarray, d_prev: np.ndarray, r_pred: np.ndarray, weight: np.ndarray,
                d_out: np.ndarray, rhs_out: np.ndarray) -> float:
        """A Newton iteration's passes after its solve: ``d_out = d(u)``, the next right-hand side
        ``rhs_out = r_pred + d_out`` and the weighted change ``max |d_out - d_prev| * weight``, returned (NaN
        if any entry of ``d`` is NaN, as ``np.max`` gives). The compiled kernels make them one pass over the
        line; the numbers are the same."""
        c = self.cable
        if self.compiled:
            return float(self._compiled.newton_update(u, self._ends_c, c.chord_static_m, c.rest_length_m, c.ea_N,
                                                      self._k_beam, self._f_beam, d_prev, r_pred, weight, d_out,
                                                      rhs_out))
        d_out[:] = self(u)
        np.add(r_pred, d_out, out=rhs_out)
        return float(np.max(np.abs(d_out - d_prev) * weight))

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """``d(u)`` (N), a new array."""
        c = self.cable
        if self.compiled:
            self._compiled.cable_correction(u, self._ends_c, c.chord_static_m, c.rest_length_m, c.ea_N,
                                            self._k_beam, self._f_beam, self._d_work)
            return self._d_work.copy()
        return c.k_cable @ u + self.cable_force(u) - self.f_static


class NonlinearStepper:
    """Newmark-beta / Newton-Raphson step of the geometrically nonlinear model (see module docstring).

    Parameters
    ----------
    system : System
        With its line's :class:`CableSystem` (``build_model`` adds it for ``solver.mode = "nonlinear"``).
    correction : CableCorrection, optional
        The cable correction to share (a sub-stepper takes its parent's).
    min_dt_s : float, optional
        Smallest sub-step a step may be cut into (default ``dt / 16``).
    """

    SUBSTEP_LEVELS = 4
    """A step that does not converge is cut in halves, down to ``dt / 2**SUBSTEP_LEVELS``."""

    def __init__(self, system: System, *, correction: CableCorrection | None = None, min_dt_s: float | None = None):
        if system.line.cable is None:
            raise ValueError("the nonlinear stepper needs the line's cable action (LineSystem.cable): build the "
                             "model with solver.mode = 'nonlinear'")
        self.system = system
        self.frozen = LinearizedStepper(system)
        # the convergence test's weights: the displacement an out-of-balance force gives its DOF alone
        self._compliance = 1.0 / self.frozen.s_diagonal
        self.blas = self.frozen.blas
        self.kernels = self.frozen.kernels
        self.min_dt_s = system.dt / 2**self.SUBSTEP_LEVELS if min_dt_s is None else min_dt_s
        self._is_substepper = min_dt_s is not None  # a step of this stepper is a sub-step of a cut one
        self._half: NonlinearStepper | None = None  # the stepper of dt / 2, built when a step is first cut
        with self.blas:
            self.correction = correction or CableCorrection(system.line.cable, system.n,
                                                            self.kernels.kind == "compiled")

    def initial_state(self, inputs: list[PantographInputs] | None = None) -> State:
        """:meth:`LinearizedStepper.initial_state`, with the Newton counters."""
        st = self.frozen.initial_state(inputs)
        for name in ("newton_iterations", "state_retries", "contact_law_violations", "substeps"):
            st.counters[name] = 0
        return st

    def step(self, state: State, inputs: list[PantographInputs]) -> State:
        """Advance ``state`` by one time step in place and return it; cut into halves where it does not converge.

        Raises
        ------
        NewtonConvergenceError
            If even sub-steps of ``min_dt_s`` do not converge.
        StepError
            Any other failure of the step or of one of its sub-steps (a pantograph off the wires, states that do
            not settle). In every case ``state`` is left at the step before (its counters keep the work done).
        """
        with self.blas:
            lin = self.frozen
            r_pred = lin.line_predictor(state)
            prob = lin.problem(state, inputs)
            try:
                sol = self._newton(state, prob, r_pred)
            except StepError as err:
                # a smaller step can settle what a step does not; a pantograph off the wires it cannot
                if isinstance(err, ContactSearchError) or self.system.dt / 2 < self.min_dt_s * (1 - 1e-9):
                    raise
                self._cut(state, inputs)
                return state
            if law_violation(prob, sol, lin.condensation, self.system.dt):
                state.counters["contact_law_violations"] = state.counters.get("contact_law_violations", 0) + 1
            lin.update(state, prob, sol)
            if self._is_substepper:
                state.counters["substeps"] = state.counters.get("substeps", 0) + 1
        return state

    def _cut(self, state: State, inputs: list[PantographInputs]) -> None:
        """The step as two steps of ``dt / 2`` (each cut further if it does not converge), on the finer grid.

        The state moves to the finer grid (step index doubled) and back; its predictor, formed for ``dt``, is
        formed afresh on both. ``counters["substeps"]`` counts the sub-steps solved (a sub-step cut again counts
        as the pieces it was solved in). If a sub-step fails, the state is put back as it was before the step
        and the error raised.
        """
        if self._half is None:
            plan = self.system.plan
            nm = plan.newmark
            half_plan = replace(plan, newmark=NewmarkConstants(nm.dt / 2, nm.beta, nm.gamma), n_steps=2 * plan.n_steps)
            self._half = NonlinearStepper(replace(self.system, plan=half_plan), correction=self.correction,
                                          min_dt_s=self.min_dt_s)
        saved = state.copy()
        state.step *= 2
        state.predictor_ready = False
        try:
            for _ in range(2):
                self._half.step(state, inputs)
        except StepError:
            counters = state.counters
            _restore(state, saved)
            state.counters = counters
            raise
        state.step //= 2
        state.predictor_ready = False

    def _newton(self, state: State, prob: StepProblem, r_pred: np.ndarray) -> StepSolution:
        """The step's Newton iterations; every linear solve iterates the contact, dropper and stopper states
        to consistency, starting from the states of the iteration before (module docstring).

        Raises
        ------
        NewtonConvergenceError
            When the correction does not settle within ``max_newton_iterations`` (the states keep flipping
            between iterations, or the step is too large for the modified Newton iteration).
        """
        opts = self.system.options
        counters = state.counters
        slack, in_c, pen = state.slack.copy(), prob.in_contact, prob.penetrating
        # first iterate: the correction at the displacement Taylor-extrapolated over the step (its first
        # iteration's change is about 15 N on the EN 50318 line at 300 km/h, against about 40 N with the
        # correction itself extrapolated linearly from the last two steps)
        dt = self.system.dt
        d_k = self.correction(state.u + dt * state.v + (0.5 * dt * dt) * state.a)
        rhs = r_pred + d_k
        # a solve consumes its right-hand side (it becomes the solution's total one): two buffers take
        # turns, the accepted solution keeping its own, and two for the correction
        spare, d_new = np.empty_like(rhs), np.empty_like(d_k)
        residual = np.inf
        for _it in range(opts.max_newton_iterations):
            counters["newton_iterations"] = counters.get("newton_iterations", 0) + 1
            sol = self.frozen.condensation.solve(prob, rhs, slack, in_c, pen, counters, frozen=False, dt=dt)
            residual = self.correction.iterate(sol.u, d_k, r_pred, self._compliance, d_new, spare)
            d_k, d_new = d_new, d_k
            if residual <= opts.newton_tolerance_m:
                return sol
            rhs, spare = spare, rhs
            if not (np.array_equal(sol.in_contact, in_c) and np.array_equal(sol.penetrating, pen)
                    and np.array_equal(sol.slack, slack)):
                counters["state_retries"] = counters.get("state_retries", 0) + 1
            slack, in_c, pen = sol.slack.copy(), sol.in_contact, sol.penetrating
        run_dt = self.min_dt_s * 2**self.SUBSTEP_LEVELS
        what = (f"sub-step {prob.step} (the run's step of {run_dt:.6g} s cut to {dt:.6g} s, the shortest "
                f"sub-step dt/{2**self.SUBSTEP_LEVELS})" if self._is_substepper else f"step {prob.step}")
        raise NewtonConvergenceError(
            f"Newton-Raphson did not converge in {opts.max_newton_iterations} iterations at {what} "
            f"(t = {prob.step * dt:.6f} s, dt = {dt:.6g} s): the out-of-balance force over the iteration matrix's "
            f"diagonal is {residual:.3g} m, against solver.newton_tolerance_m = {opts.newton_tolerance_m:.3g} m")


def _restore(state: State, saved: State) -> None:
    """Put ``saved``'s values into ``state`` (the object the caller holds)."""
    for name in State.SAVED:
        setattr(state, name, getattr(saved, name))
    state.predictor_ready = False
