"""The line condensed onto a step's nonlinear unknowns, and its exact solve with the piecewise laws.

A linearized step solves ``S u_{n+1} = r_n + B nu`` with ``S = U^T U`` factorised once (banded Cholesky).
With one forward and one backward substitution over the whole line it is solved exactly:

1. forward: ``y = U^-T r_n``;
2. for every nonlinear element (contact pair, dropper clamp), ``z_k = U^-T w_k`` on a window starting at the
   element's first DOF (forward substitution needs nothing before it; the tail beyond the window is below
   ``influence_tolerance`` of its peak and is dropped);
3. the observed quantities are linear in the unknown forces ``nu``: ``w_k^T u = z_k^T (y + Z nu)``, so the
   penetrations and the clamp tensions follow from the small matrix ``Z^T Z``; the piecewise-linear laws
   (penalty contact with alpha, beta; tension-only clamps; stoppers) are solved by an active-set iteration
   (:mod:`catsim_core.solver.active_set`) until the states are consistent;
4. backward: ``u_{n+1} = U^-1 (y + Z nu)``; the clamp tensions are checked on the result and the step is
   repeated with the new slack set if any clamp changed state.

Springs joining two lines (the crossing clamps, :class:`catsim_core.solver.system.Ties`) are not in ``S``:
each is one more unknown force, with the linear law of its spring, solved with the others.

:meth:`LineCondensation.solve` has two implementations with the same steps in the same order: numpy
(this module) and one compiled call (``_compiled.solve_step``), chosen with the kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catsim_core.solver.active_set import NOT_FINITE, SETTLED
from catsim_core.solver.errors import StepError
from catsim_core.solver.kernels import LineKernels
from catsim_core.solver.system import LineSystem

_NONE = np.zeros(0, int)


@dataclass(slots=True)
class Contact:
    """A contact pair frozen for one step: where it acts and its condensed vectors.

    Attributes
    ----------
    pan : int
    key : PairKey
    element, s, normal, gap_m
        The pair's wire element, position on it, normal and gap at the search (see ``search.Pair``).
    pan_element, r
        Its panhead element and position on it.
    dofs, weights : ndarray (k,)
        The line's load vector per unit contact force (:meth:`LineSystem.contact_element_vector`).
    a : ndarray (n_q,)
        Load vector on the pantograph's DOFs per unit contact force.
    b : ndarray (n_q,)
        ``S_p^-1 a``.
    start : int
    z : ndarray (window,)
        ``U^-T w`` on its window from ``start``.
    """

    pan: int
    key: tuple[int, int, int]
    element: int
    s: float
    normal: np.ndarray
    gap_m: float
    dofs: np.ndarray
    weights: np.ndarray
    a: np.ndarray
    b: np.ndarray
    start: int
    z: np.ndarray


@dataclass(slots=True)
class StepProblem:
    """What a step freezes before it is solved: pantograph predictors, contact pairs, law data.

    Attributes
    ----------
    step : int
        The step solved for (n + 1).
    poses : list of Pose
    contacts : list of Contact
    q_star : list of ndarray
        Pantograph displacement without contact and stopper forces, per pantograph.
    delta_base, rate_const, local, alpha, beta : ndarray (n_c,)
        Per contact: the penetration without the unknown forces (m), the constant part of its rate (m/s),
        the wire's local compliance (m/N), the penalty law's coefficients.
    pan_compliance : ndarray (n_c + n_s, n_c + n_s)
        The pantographs' compliance between contacts and stoppers.
    in_contact, penetrating : ndarray (n_c,) bool
        The contacts' law states of the last step.
    stop_excess, stop_k : ndarray (n_s,)
        The stoppers' travel beyond their limit without the unknown forces (m) and stiffnesses.
    stop_engaged : ndarray (n_s,) bool
    """

    step: int
    poses: list
    contacts: list[Contact]
    q_star: list[np.ndarray]
    delta_base: np.ndarray
    rate_const: np.ndarray
    local: np.ndarray
    pan_compliance: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    stop_excess: np.ndarray
    stop_k: np.ndarray
    stop_engaged: np.ndarray


@dataclass(slots=True)
class StepSolution:
    """The solved step: line displacement, the unknown forces and the states they imply."""

    u: np.ndarray
    nu: np.ndarray
    delta: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    slack: np.ndarray
    new_slack: np.ndarray
    rhs: np.ndarray  # (S + s_stiff K_t) u = rhs, nonlinear forces included (LineCondensation._total_rhs)
    stop_engaged: np.ndarray


class LineCondensation:
    """Windows of ``U^-T w`` for the line's nonlinear elements and the exact solve of a step (module docstring).

    Parameters
    ----------
    line : LineSystem
    kernels : LineKernels
        The line-wide passes of the factorised ``S``.
    influence_tolerance : float
        Relative size below which a window's tail is dropped.
    s_stiff : float
        ``S = s_stiff K_s + K_c + s_mass M`` (the factor holds ``S`` without the ties' springs): the factor
        by which a tie's spring (``line.ties``) enters the step, its stiffness-proportional damping included.
    """

    def __init__(self, line: LineSystem, kernels: LineKernels, influence_tolerance: float, s_stiff: float):
        self.line = line
        self.kernels = kernels
        self.n = line.n
        self.kd = kernels.kd
        # droppers slack in the static state, and the force of their play, k * play (N)
        self.play_force = line.clamp_play_force_N
        self.has_play = self.play_force > 0.0
        self._any_play = bool(self.has_play.any())
        # the step adds the clamp forces to the right-hand side and takes K_c u out of it with fancy-index
        # updates, exact only when no DOF repeats: each dropper top and messenger node carries one clamp
        both = np.concatenate([line.clamp_top, line.clamp_messenger])
        if len(np.unique(both)) != len(both):
            raise ValueError("two dropper clamps share a node: the linearized stepper needs one clamp per node")
        self.window = self._window_length(line.probe_dofs[line.probe_dofs >= 0], influence_tolerance)
        # the longest window a load gives (longer than self.window where a two-sided factor's window holds
        # the middle block): the width of the packed windows
        self.capacity = kernels.window_capacity(self.window)
        # clamp vectors w_j: -1 at the dropper top, +1 at the messenger node; their windows z_j = U^-T w_j
        # packed one per row, zero beyond its length (the compiled solve reads the rows, the numpy one views)
        self.clamp_start = np.minimum(line.clamp_top, line.clamp_messenger)
        n_d = len(line.clamp_top)
        self._zd = np.zeros((n_d, self.capacity))
        self._zd_len = np.empty(n_d, np.int64)
        for j in range(n_d):
            start, z = self.forward_window(np.array([line.clamp_top[j], line.clamp_messenger[j]]), np.array([-1.0, 1.0]))
            self.clamp_start[j] = start
            self._zd[j, :len(z)] = z
            self._zd_len[j] = len(z)
        self._zd_start = np.asarray(self.clamp_start, np.int64)
        self.clamp_z = [self._zd[j, :self._zd_len[j]] for j in range(n_d)]
        self._saved = np.empty((0, self.capacity))  # the values a compiled solve's window adds overwrite; grown
        # their Gram matrix z_j . z_l, fixed for the run (the slack clamps' block of a step's compliance)
        self._clamp_gram = gram([(int(self.clamp_start[j]), self.clamp_z[j]) for j in range(n_d)])
        # the clamp law's arrays for the kernels' slack check: tension = offset + k (u[messenger] - u[top])
        self.clamp_law = line.clamp_law
        self._ties(line, s_stiff)

    def _ties(self, line: LineSystem, s_stiff: float) -> None:
        """The ties' windows and their fixed Gram matrices (:class:`catsim_core.solver.system.Ties`).

        A tie's force ``f`` acts along ``w = e_b - e_a`` (``-f`` on its DOF a, ``+f`` on b) and is
        ``-s_stiff k w^T u``: the spring with its damping, as ``S`` would carry it. That is a slack clamp's
        law (``mu = T* + k_j w_j^T u``) with ``k_j = -s_stiff k`` and no static part, so the law solver takes a
        tie as one more slack clamp. Its window ``F^-1 w`` is two windows far apart (the two lines are numbered
        one after the other), one per DOF: rows ``2t`` (DOF a) and ``2t + 1`` (DOF b) of the packed windows.
        """
        ties = line.ties
        n_t = 0 if ties is None else len(ties.dof_a)
        self.tie_kc = np.zeros(n_t) if ties is None else -s_stiff * ties.stiffness_N_m
        self._zt = np.zeros((2 * n_t, self.capacity))
        self._zt_len = np.zeros(2 * n_t, np.int64)
        self._zt_start = np.zeros(2 * n_t, np.int64)
        pieces = []
        for t in range(n_t):
            for side, dof in enumerate((ties.dof_a[t], ties.dof_b[t])):  # type: ignore[union-attr]
                start, z = self.forward_window(np.array([dof]), np.ones(1))
                self._zt[2 * t + side, :len(z)] = z
                self._zt_start[2 * t + side], self._zt_len[2 * t + side] = start, len(z)
                pieces.append((int(start), self._zt[2 * t + side, :len(z)]))
        # w_t = e_b - e_a: its products are the b piece's minus the a piece's
        sign = np.zeros((n_t, 2 * n_t))
        sign[np.arange(n_t), 2 * np.arange(n_t)] = -1.0
        sign[np.arange(n_t), 2 * np.arange(n_t) + 1] = 1.0
        self._tie_sign = sign
        self.tie_pieces = pieces
        self._tie_gram = sign @ gram(pieces) @ sign.T  # (n_t, n_t)
        clamp_windows = [(int(self.clamp_start[j]), self.clamp_z[j]) for j in range(len(self.clamp_z))]
        self._tie_clamp_gram = sign @ cross_gram(pieces, clamp_windows)  # (n_t, n_d)

    def tie_products(self, windows: list[tuple[int, np.ndarray]]) -> np.ndarray:
        """``z_t . z_k`` of every tie ``t`` with the vectors given on ``windows``, (n_t, len(windows))."""
        return self._tie_sign @ cross_gram(self.tie_pieces, windows)

    def forward_window(self, dofs: np.ndarray, weights: np.ndarray) -> tuple[int, np.ndarray]:
        """``z = U^-T w`` (``F^-1 w`` with the two-sided factor) for a vector with entries ``weights`` at
        ``dofs``, on its window: (start, z) (:meth:`LineKernels.window`)."""
        return self.kernels.window(dofs, weights, self.window)

    def _window_length(self, dofs: np.ndarray, tol: float) -> int:
        """Smallest window holding every entry of the forward solve of e_k above tol * peak, for the given DOFs,
        plus 20 %."""
        length = self.kernels.influence_length(dofs, tol)
        return min(int(1.2 * length) + self.kd, self.n)

    def solve(self, prob: StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray, pen: np.ndarray,
              counters: dict, *, frozen: bool, dt: float) -> StepSolution:
        """Solve ``S u = rhs + B nu`` with the contact, clamp and stopper laws.

        ``frozen=False``: exact, the active sets are iterated until consistent. ``frozen=True``: the given
        contact and clamp states are used as they are (one Newton iteration of the nonlinear mode); the
        returned states are the ones the solution implies, for the caller's check. Stoppers act on the
        pantographs alone and are always iterated to consistency.

        ``rhs`` is consumed: it becomes the solution's total right-hand side (``StepSolution.rhs``), so
        that no line-sized copy is made.
        """
        if self.kernels.kind == "compiled":
            return self._solve_compiled(prob, rhs, slack, in_c, pen, counters, frozen=frozen, dt=dt)
        return self._solve_numpy(prob, rhs, slack, in_c, pen, counters, frozen=frozen, dt=dt)

    def _solve_numpy(self, prob: StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray,
                     pen: np.ndarray, counters: dict, *, frozen: bool, dt: float) -> StepSolution:
        """:meth:`solve` on the numpy kernels: the steps of the module docstring, retried while the slack
        set changes (at most once per clamp, plus two)."""
        line = self.line
        contacts = prob.contacts
        # y is the forward kernel's work array, changed in place below; every change is a window add,
        # whose original values are kept so that a retry starts again from exactly U^-T rhs
        y = self.kernels.forward(rhs)
        contact_windows = [(c.start, c.z) for c in contacts]
        delta_rhs = prob.delta_base - np.array([z @ y[start:start + len(z)] for start, z in contact_windows])
        g_cc = gram(contact_windows)
        kept: list[tuple[int, np.ndarray]] = []

        def add(start: int, vec: np.ndarray) -> None:
            kept.append((start, y[start:start + len(vec)].copy()))
            y[start:start + len(vec)] += vec

        for _retry in range(len(slack) + 2):
            sl = np.flatnonzero(slack)
            # taut droppers that were slack in the static state pull by k (stretch - play): the play's
            # k * play is a known force against the clamp, added to the right-hand side like a slack one's
            short = np.flatnonzero(~slack & self.has_play) if self._any_play else _NONE
            delta_star = delta_rhs
            if len(short):
                for j in short:
                    add(int(self.clamp_start[j]), self.play_force[j] * self.clamp_z[j])
                delta_star = prob.delta_base - np.array([z @ y[start:start + len(z)] for start, z in contact_windows])
            clamp_windows = [(int(self.clamp_start[j]), self.clamp_z[j]) for j in sl]
            h = self._compliance(prob, g_cc, contact_windows, clamp_windows, sl)
            # the ties are slack clamps of stiffness tie_kc and no static force, after the slack ones
            t_star = np.concatenate([np.array([
                line.clamp_static_N[j] + line.clamp_stiffness_N_m[j] * (z @ y[start:start + len(z)])
                for j, (start, z) in zip(sl, clamp_windows)
            ], float), self.tie_kc * self.tie_products([(0, y)])[:, 0]])
            nu, delta, new_in, new_pen, _touch, engaged = solve_laws(
                self.kernels, h, delta_star, prob.rate_const, prob.alpha, prob.beta, dt, t_star,
                np.concatenate([line.clamp_stiffness_N_m[sl], self.tie_kc]), prob.stop_excess, prob.stop_k, in_c,
                pen, prob.stop_engaged, counters, frozen=frozen)
            for (start, z), val in zip(contact_windows + clamp_windows, nu):
                add(start, val * z)
            for t in range(len(self.tie_kc)):  # -f on the tie's DOF a, +f on b
                f = nu[len(contact_windows) + len(sl) + t]
                for side, (start, z) in enumerate(self.tie_pieces[2 * t:2 * t + 2]):
                    add(start, (2 * side - 1) * f * z)
            u_new = self.kernels.backward(y)
            new_slack, changed = self.kernels.slack_clamps(u_new, self.clamp_law, slack)
            if frozen or not changed:
                self._total_rhs(rhs, contacts, nu, sl, short)
                return StepSolution(u_new, nu, delta, new_in, new_pen, slack, new_slack, rhs, engaged)
            for start, old in reversed(kept):
                y[start:start + len(old)] = old
            kept.clear()
            slack = new_slack
            in_c, pen = new_in, new_pen
            counters["dropper_retries"] = counters.get("dropper_retries", 0) + 1
        raise StepError(f"step {prob.step}: the set of slack droppers does not settle")

    def _compliance(self, prob: StepProblem, g_cc: np.ndarray, contact_windows: list, clamp_windows: list,
                    sl: np.ndarray) -> np.ndarray:
        """The condensed compliance between the step's unknowns: contacts, slack clamps, ties, stoppers (m/N)."""
        n_c, n_sl, n_t, n_st = len(contact_windows), len(sl), len(self.tie_kc), len(prob.stop_k)
        n_u = n_c + n_sl + n_t + n_st
        t0 = n_c + n_sl  # the ties start here, the stoppers at s0
        s0 = t0 + n_t
        h = np.zeros((n_u, n_u))
        # the line's compliance between the unknowns, z_k . z_l; the clamps' and ties' among themselves is fixed
        h[:n_c, :n_c] = g_cc
        if n_sl:
            g_cj = cross_gram(contact_windows, clamp_windows)
            h[:n_c, n_c:t0] = g_cj
            h[n_c:t0, :n_c] = g_cj.T
            h[n_c:t0, n_c:t0] = self._clamp_gram[sl][:, sl]
        if n_t:
            g_ct = self.tie_products(contact_windows).T
            h[:n_c, t0:s0] = g_ct
            h[t0:s0, :n_c] = g_ct.T
            h[n_c:t0, t0:s0] = self._tie_clamp_gram[:, sl].T
            h[t0:s0, n_c:t0] = self._tie_clamp_gram[:, sl]
            h[t0:s0, t0:s0] = self._tie_gram
        # the pantograph compliance couples contacts (first n_c) and stoppers (last n_st), not clamps
        pc = prob.pan_compliance
        h[:n_c, :n_c] += pc[:n_c, :n_c]
        if n_st:
            h[s0:, s0:] += pc[n_c:, n_c:]
            h[:n_c, s0:] += pc[:n_c, n_c:]
            h[s0:, :n_c] += pc[n_c:, :n_c]
        h.flat[:n_c * (n_u + 1):n_u + 1] += prob.local  # the contacts' diagonal
        return h

    def _total_rhs(self, total: np.ndarray, contacts: list[Contact], nu: np.ndarray, sl: np.ndarray,
                   short: np.ndarray) -> None:
        """Add the solved nonlinear forces but the ties' to the right-hand side in place.

        ``total`` is then ``(S + s_stiff K_t) u``: the effective matrix with the ties in it (``S u`` on a line
        without ties), from which the update takes ``K_s u`` (``K_s`` holds the ties' springs)."""
        line = self.line
        n_c = len(contacts)
        for k, c in enumerate(contacts):
            total[c.dofs] += nu[k] * c.weights
        if len(sl):
            mu = nu[n_c:n_c + len(sl)]
            # each node has one clamp: no index repeats, so fancy-index adds are exact
            total[line.clamp_top[sl]] -= mu
            total[line.clamp_messenger[sl]] += mu
        if len(short):
            total[line.clamp_top[short]] -= self.play_force[short]
            total[line.clamp_messenger[short]] += self.play_force[short]

    def _solve_compiled(self, prob: StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray,
                        pen: np.ndarray, counters: dict, *, frozen: bool, dt: float) -> StepSolution:
        """:meth:`solve` as one call of ``_compiled.solve_step``: the contacts' windows and load vectors packed
        into arrays, the counters and failures passed back."""
        contacts = prob.contacts
        n_c = len(contacts)
        width = max((len(c.dofs) for c in contacts), default=1)
        zc = np.zeros((n_c, self.capacity))
        zc_start = np.empty(n_c, np.int64)
        zc_len = np.empty(n_c, np.int64)
        c_dofs = np.empty((n_c, width), np.int64)
        c_dofs.fill(-1)  # np.full, without its Python layer
        c_w = np.zeros((n_c, width))
        for k, c in enumerate(contacts):
            zc[k, :len(c.z)] = c.z
            zc_start[k], zc_len[k] = c.start, len(c.z)
            c_dofs[k, :len(c.dofs)] = c.dofs
            c_w[k, :len(c.dofs)] = c.weights
        rows = n_c + len(self._zd_len) + len(self._zt_len)
        if self._saved.shape[0] < rows:
            self._saved = np.empty((rows + 4, self.capacity))
        line = self.line
        solved = self.kernels.solve_step(
            rhs, zc, zc_start, zc_len, c_dofs, c_w,
            self._zd, self._zd_start, self._zd_len, self._clamp_gram, line.clamp_top, line.clamp_messenger,
            line.clamp_static_N, line.clamp_stiffness_N_m, self.play_force, self.has_play, self.clamp_law[2],
            self._zt, self._zt_start, self._zt_len, self._tie_gram, self._tie_clamp_gram, self.tie_kc,
            prob.delta_base, prob.rate_const, prob.alpha, prob.beta, prob.local, prob.pan_compliance,
            prob.stop_excess, prob.stop_k, prob.stop_engaged, in_c, pen, slack, dt, frozen, self._saved)
        u_new, nu, delta, new_in, new_pen, engaged, used, new_slack, its, touched, retries, status = solved
        counters["active_set_iterations"] = counters.get("active_set_iterations", 0) + its
        if touched:
            counters["touching_steps"] = counters.get("touching_steps", 0) + touched
        if retries:
            counters["dropper_retries"] = counters.get("dropper_retries", 0) + retries
        if status == -1:
            raise StepError(f"step {prob.step}: the set of slack droppers does not settle")
        raise_for(status)
        return StepSolution(u_new, nu, delta, new_in, new_pen, used, new_slack, rhs, engaged)


def solve_laws(kernels: LineKernels, h, delta_star, rate_const, alpha, beta, dt, t_star, kc, stop_excess, stop_k,
               in_c, pen, engaged, counters, *, frozen: bool = False):
    """:func:`catsim_core.solver.active_set.solve_laws` in the kernels' implementation, counted in ``counters``.

    Returns
    -------
    nu, delta, in_contact, penetrating, touching, stoppers engaged
    """
    nu, delta, new_in, new_pen, touch, engaged, iterations, touched, status = kernels.solve_laws(
        h, delta_star, rate_const, alpha, beta, dt, t_star, kc, stop_excess, stop_k, in_c, pen, engaged, frozen)
    counters["active_set_iterations"] = counters.get("active_set_iterations", 0) + iterations
    if touched:
        counters["touching_steps"] = counters.get("touching_steps", 0) + touched
    raise_for(status)
    return nu, delta, new_in, new_pen, touch, engaged


def raise_for(status: int) -> None:
    """The :class:`StepError` of an unsuccessful :func:`catsim_core.solver.active_set.solve_laws` status."""
    if status == NOT_FINITE:
        raise StepError("the contact, dropper and stopper forces of the step are not finite (NaN or infinite "
                        "values): the run has diverged")
    if status != SETTLED:
        raise StepError("the contact, dropper and stopper states of the step do not settle")


def cross_gram(first: list[tuple[int, np.ndarray]], second: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """``G_kl = z_k . z_l`` between two lists of vectors given on windows ``(start, values)``."""
    g = np.zeros((len(first), len(second)))
    for i, (si, zi) in enumerate(first):
        for j, (sj, zj) in enumerate(second):
            lo = max(si, sj)
            hi = min(si + len(zi), sj + len(zj))
            if hi > lo:
                g[i, j] = zi[lo - si:hi - si] @ zj[lo - sj:hi - sj]
    return g


def gram(windows: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """``G_kl = z_k . z_l`` of vectors given on windows ``(start, values)``."""
    n = len(windows)
    g = np.zeros((n, n))
    for i, (si, zi) in enumerate(windows):
        for j in range(i, n):
            sj, zj = windows[j]
            lo = max(si, sj)
            hi = min(si + len(zi), sj + len(zj))
            if hi > lo:
                g[i, j] = g[j, i] = zi[lo - si:hi - si] @ zj[lo - sj:hi - sj]
    return g
