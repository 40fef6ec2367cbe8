"""Linearized time stepping: linear FE about the static state, contact and slack droppers solved exactly.

The line's equation of motion about its static equilibrium (displacement ``u``, reduced DOFs) is::

    M u'' + C u' + K u = sum_c b_c lambda_c + sum_j w_j mu_j

with the tangent stiffness ``K`` at the static state (tension included), lumped ``M``, Rayleigh damping
``C = a0 M + a1 K_s`` (``K_s``: ``K`` without the dropper clamps, so a slack dropper carries no damping
force either), contact forces ``lambda_c`` along the consistent load vectors ``b_c`` of the contact
points, and slack corrections ``mu_j`` that cancel the force of a dropper clamp that would push
(``w_j`` = +1 on the messenger's vertical DOF, -1 on the dropper top's).

Newmark-beta (``NewmarkConstants``) turns each step into ``S u_{n+1} = r_n + B nu`` with a constant
``S = K + c1 C + c0 M``, factorised once as ``S = U^T U`` (banded Cholesky) and solved exactly with one
forward and one backward substitution over the whole line (:mod:`catsim_core.solver.condensation`). The
springs that join two lines (crossing clamps) are left out of the factor and solved among the unknowns
``nu``, so that the band stays one line's (:class:`~catsim_core.solver.system.Ties`).

A step is a short pipeline, each stage in its own module:

1. the line's Newmark predictor ``r_n`` (:class:`~catsim_core.solver.kernels.LineKernels`; the last update
   formed it already when the state says so);
2. kinematics and contact search: the panheads' frames at the new position and the pairs of wire and
   panhead elements that cross (:mod:`~catsim_core.solver.panhead`, :mod:`~catsim_core.solver.search`),
   frozen within the step as in the paper;
3. condensation: each pair's load vectors and window ``U^-T w`` (:mod:`~catsim_core.solver.pair_vectors`),
   the pantographs' predictors and compliances (:mod:`~catsim_core.solver.pantographs`), gathered in a
   :class:`StepProblem`;
4. the laws: the exact solve of the condensed problem with penalty contact, tension-only droppers and
   stoppers (:meth:`LineCondensation.solve`);
5. the update: Newmark update of line and pantographs and the new law states (:meth:`LinearizedStepper.update`).

:meth:`LinearizedStepper.step` does the bookkeeping around them (one BLAS thread, the step index, the
counters), as scipy's ``OdeSolver.step`` does around its ``_step_impl``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from catsim_core.solver.banded import BandedCholesky
from catsim_core.solver.blas import OneBlasThread
from catsim_core.solver.condensation import Contact, LineCondensation, StepProblem, StepSolution
from catsim_core.solver.kernels import LineKernels, resolve_kernels
from catsim_core.solver.pair_vectors import PairVectors
from catsim_core.solver.panhead import PanheadKinematics
from catsim_core.solver.pantographs import PantographOperators
from catsim_core.solver.search import ContactSearch, Pair
from catsim_core.solver.state import NO_POSE, PairState, PantographInputs, State
from catsim_core.solver.system import LineSystem, System

_REACH_M = 0.05
"""Pairs whose gap exceeds this at the start of a step cannot close within it (relative speeds stay far below
50 m/s) and are left out of the step's unknowns unless they were in contact."""

_NO_PAIR = PairState(False, False, 0.0, np.nan, -1, 0.0, np.zeros(3), 0.0)


class LinearizedStepper:
    """Exact step of the linearized model (see module docstring).

    Parameters
    ----------
    system : System

    Attributes
    ----------
    system : System
    kernels : LineKernels
        The line-wide passes of the factorised effective matrix ``S``.
    condensation : LineCondensation
        Windows and the exact solve of a step's condensed problem.
    kinematics : PanheadKinematics
    search : ContactSearch
    pantographs : PantographOperators
    s_mass, s_stiff : float
        ``S = s_stiff K_s + K_c + s_mass M``, the effective matrix; the factor holds ``S - s_stiff K_t``, the
        springs of the line's ties (``line.ties``) left out.
    s_diagonal : ndarray (n,)
        The diagonal of ``S``, the ties' springs in it (N/m on translations, N m on rotations).
    kd : int
        Half-bandwidth of the factor.
    """

    def __init__(self, system: System):
        self.system = system
        self.blas = OneBlasThread()
        with self.blas:
            line, nm = system.line, system.plan.newmark
            a0, a1 = line.rayleigh_mass_1_s, line.rayleigh_stiffness_s
            self.n = line.n
            self.k_clamp = line.clamp_stiffness()
            # M (c0 u + c2 v + c3 a) + C (c1 u + c4 v + c5 a), C = a0 M + a1 K_s, with the coefficients merged
            self.predictor_coefficients = (nm.c0 + a0 * nm.c1, nm.c2 + a0 * nm.c4, nm.c3 + a0 * nm.c5,
                                           a1 * nm.c1, a1 * nm.c4, a1 * nm.c5)
            self.s_mass = nm.c0 + nm.c1 * a0
            self.s_stiff = 1.0 + nm.c1 * a1
            s = self.s_stiff * line.k_struct + self.k_clamp + sp.diags(self.s_mass * line.mass)
            self.s_diagonal = s.diagonal()  # (n,) the effective matrix's diagonal, the ties in it (N/m, N m)
            if line.ties is not None:
                # the crossing clamps leave the factor and become unknowns of the step (system.Ties), their
                # s_stiff k (u_a - u_b) solved there; their couplings cancel to exact zeros, dropped
                s = (s - self.s_stiff * line.ties.matrix(self.n)).tocsr()
                s.eliminate_zeros()
            factor = BandedCholesky(s)
            self.kd = factor.bandwidth
            opts = system.options
            self.kernels = LineKernels(factor._factor, resolve_kernels(opts.kernels), opts.factor, opts.threads, s)
            self._newmark = (nm.c0, nm.c1, nm.c2, nm.c3, nm.c4, nm.c5)
            self.condensation = LineCondensation(line, self.kernels, system.options.influence_tolerance,
                                                 self.s_stiff)
            self.window = self.condensation.window
            self.kinematics = PanheadKinematics(system)
            self.search = ContactSearch(system, self.kinematics, self.kernels)
            self.pantographs = PantographOperators(system, self.kernels)
            self.pair_vectors = PairVectors(system, self.kernels, self.condensation, self.pantographs)
        # the factorisation above needed one BLAS thread; the compiled steps call no threaded BLAS routine
        self.blas.needed = self.kernels.kind == "numpy"

    # ---------------------------------------------------------------------------------------------- start
    def initial_state(self, inputs: list[PantographInputs] | None = None) -> State:
        """Line in static equilibrium pressed by every pantograph's static uplift, pantographs at rest.

        ``inputs`` give the base poses at t = 0 (default: nominal); lift and base heave are taken to
        start from zero.

        The line's initial deflection solves ``K u_0 = sum_c b_c F_c`` so the run starts without the
        transient of a pantograph landing on an undeflected wire. The static uplift is shared equally by
        the pairs that touch the lowest wire over the panhead (one for the lumped strip, one per strip for
        a panhead with two strips); the dynamics settle the true shares within the first steps.
        """
        with self.blas:
            return self._initial_state(inputs)

    def _initial_state(self, inputs: list[PantographInputs] | None) -> State:
        sysm, line = self.system, self.system.line
        pans = sysm.pantographs
        # the droppers slack in the static state start slack (they pull once stretched by their play)
        has_play = self.condensation.has_play
        k_full = (line.k_struct + line.clamp_stiffness(taut=~has_play)).tocsc()
        x0 = sysm.plan.pantograph_x_m(0)
        poses = [inp.pose() for inp in inputs] if inputs is not None else [NO_POSE] * len(pans)
        q = [np.zeros(p.model.n_dof) for p in pans]
        zero = np.zeros(self.n)

        def touching(i: int, u: np.ndarray, lever: float) -> list[Pair]:
            pairs = self.search.pairs(i, x0[i], u, q[i], lever, poses[i])
            if not pairs:
                raise self.search.no_crossing_error(i, x0[i], u, q[i], lever, poses[i], 0.0)
            low = min(p.gap_m for p in pairs)
            return [p for p in pairs if p.gap_m <= low + 1e-3]

        # the lever (base point to head reference) that puts the strips on the lowest wire; found by
        # iteration because the wire deflects under the uplift and a rotated base moves the head with it
        levers = np.zeros(len(pans))
        shares: list[list[Pair]] = []
        for i in range(len(pans)):
            first = touching(i, zero, 0.0)
            levers[i] = min(p.gap_m / p.normal[2] for p in first)
            shares.append(touching(i, zero, levers[i]))
        load = np.zeros(self.n)
        for i, ps in enumerate(pans):
            for p in shares[i]:
                dofs, w = line.contact_element_vector(p.element, p.s, p.normal)
                load[dofs] += w * ps.model.static_uplift_N / len(shares[i])
        u0 = spla.spsolve(k_full, load)
        pairs: dict = {}
        for i, ps in enumerate(pans):
            alpha = ps.contact_stiffness_N_m
            f_share = ps.model.static_uplift_N / len(shares[i])
            for _ in range(5):
                found = touching(i, u0, levers[i])
                low = min(found, key=lambda p: p.gap_m)
                compliance = line.contact_local_compliance(low.element, low.s) + 1.0 / alpha
                # gap = wire - strip along the normal; move the head so that -gap = F * compliance
                change = (-low.gap_m - f_share * compliance) / low.normal[2]
                levers[i] -= change
                if abs(change) < 1e-12:
                    break
            # each pair where the final lever puts it: the damper's rate along the path starts from its gap
            final = {(p.line, p.part): p for p in touching(i, u0, levers[i])}
            for p in shares[i]:
                p = final.get((p.line, p.part), p)
                local = line.contact_local_compliance(p.element, p.s)
                pairs[(i, p.line, p.part)] = PairState(True, False, f_share, p.gap_m + f_share * local, p.element,
                                                       p.s, p.normal, local)
        return State(
            step=0, u=u0, v=np.zeros(self.n), a=np.zeros(self.n),
            ks_u=line.k_struct @ u0, ks_v=np.zeros(self.n), ks_a=np.zeros(self.n),
            q=q, qd=[x.copy() for x in q], qdd=[x.copy() for x in q],
            slack=has_play.copy(), pairs=pairs,
            stoppers=[np.zeros(p.model.n_stoppers, bool) for p in pans],
            poses=poses,
            head_reference_m=levers + np.array([p.model.base_height_m for p in pans]),
            counters={"active_set_iterations": 0, "dropper_retries": 0},
        )

    # ---------------------------------------------------------------------------------------------- step
    def step(self, state: State, inputs: list[PantographInputs]) -> State:
        """Advance ``state`` by one time step in place and return it."""
        with self.blas:
            rhs = self.line_predictor(state)
            prob = self.problem(state, inputs)
            sol = self.condensation.solve(prob, rhs, state.slack.copy(), prob.in_contact, prob.penetrating,
                                          state.counters, frozen=False, dt=self.system.dt)
            self.update(state, prob, sol)
        return state

    def line_predictor(self, state: State) -> np.ndarray:
        """Newmark right-hand side of the line without nonlinear forces, ``r_n`` (N), in ``state.rhs``.

        The last update formed it already when ``state.predictor_ready`` (the compiled update forms it in
        its pass); it is consumed: the step's solve makes the array its total right-hand side.
        """
        if state.predictor_ready:
            state.predictor_ready = False
            return state.rhs
        return self.kernels.predictor(self.system.line.mass, state.u, state.v, state.a, state.ks_u, state.ks_v,
                                      state.ks_a, self.predictor_coefficients, out=state.rhs)

    def problem(self, state: State, inputs: list[PantographInputs]) -> StepProblem:
        """Pantograph predictors and the contact pairs of the coming step, frozen within it."""
        sysm = self.system
        line, dt = sysm.line, sysm.dt
        n_next = state.step + 1
        q_star = self.pantographs.predictors(state, inputs)
        contacts, moved = self._contacts(state, inputs, n_next)
        n_c = len(contacts)
        local = np.array([line.contact_local_compliance(c.element, c.s) for c in contacts])
        base = np.empty(n_c)
        rate_const = np.empty(n_c)
        along_path = sysm.options.contact_rate == "path"
        for k, c in enumerate(contacts):
            i = c.pan
            base[k] = -c.gap_m + c.a @ (q_star[i] - state.q[i]) + c.weights @ state.u[c.dofs]
            previous = _last_penetration(line, c, state.pairs.get(c.key), float(moved[k]), float(local[k]),
                                         state.u, along_path)
            rate_const[k] = -previous / dt
        ops = self.pantographs
        n_st = len(ops.stop_pan)
        # pantograph compliances between the unknowns that act on a pantograph: contacts, then stoppers
        pan_c = ops.compliance([c.pan for c in contacts] + ops.stop_pan.tolist(), [c.a for c in contacts] + ops.stop_w,
                               [c.b for c in contacts] + ops.stop_b)
        stop_star = np.array([w @ q_star[i] for w, i in zip(ops.stop_w, ops.stop_pan)])
        return StepProblem(
            step=n_next,
            poses=[inp.pose() for inp in inputs],
            contacts=contacts,
            q_star=q_star,
            delta_base=base,
            rate_const=rate_const,
            local=local,
            pan_compliance=pan_c,
            alpha=np.array([sysm.pantographs[c.pan].contact_stiffness_N_m for c in contacts]),
            beta=np.array([sysm.pantographs[c.pan].contact_damping_Ns_m for c in contacts]),
            in_contact=np.array([state.pairs.get(c.key, _NO_PAIR).in_contact for c in contacts], bool),
            penetrating=np.array([state.pairs.get(c.key, _NO_PAIR).penetrating for c in contacts], bool),
            stop_excess=stop_star - ops.stop_limit_m if n_st else np.zeros(0),
            stop_k=ops.stop_k,
            stop_engaged=np.concatenate(state.stoppers) if n_st else np.zeros(0, bool),
        )

    def _contacts(self, state: State, inputs: list[PantographInputs], n_next: int) -> tuple[list[Contact], list[float]]:
        """The step's contact pairs with their load vectors and windows, and how far the base's change of pose
        moved each panhead point along its normal (m)."""
        sysm = self.system
        kin = self.kinematics
        x_next = sysm.plan.pantograph_x_m(n_next)
        contacts: list[Contact] = []
        moved: list[float] = []
        for i, ps in enumerate(sysm.pantographs):
            pan = ps.model
            lever = state.head_reference_m[i] - pan.base_height_m
            pose = inputs[i].pose()
            pairs = self.search.pairs(i, x_next[i], state.u, state.q[i], lever, pose)
            if not pairs:
                raise self.search.no_crossing_error(i, x_next[i], state.u, state.q[i], lever, pose, n_next * sysm.dt)
            origin, rot = kin.head_frame(i, x_next[i], lever, pose)
            for pair in pairs:
                key = (i, pair.line, pair.part)
                if pair.gap_m > _REACH_M and key not in state.pairs:
                    continue
                a, b, dofs, w, start, z = self.pair_vectors.of(i, pair, rot)
                contacts.append(Contact(i, key, pair.element, pair.s, pair.normal, pair.gap_m, dofs, w, a, b, start, z))
                shift = 0.0
                if pose != state.poses[i]:
                    # the base moved the panhead during the step: that motion is approach, so the previous
                    # penetration is taken with the panhead point where the previous pose had it
                    o_old, r_old = kin.head_frame(i, x_next[i], lever, state.poses[i])
                    na, nb = pan.elements[pair.pan_element]
                    new = kin.head_nodes(i, origin, rot, state.q[i])
                    old = kin.head_nodes(i, o_old, r_old, state.q[i])
                    shift = float(pair.normal @ ((1 - pair.r) * (new[na] - old[na]) + pair.r * (new[nb] - old[nb])))
                moved.append(shift)
        return contacts, moved

    def update(self, state: State, prob: StepProblem, sol: StepSolution) -> None:
        """Newmark update of line and pantographs and the new law states: ``state`` becomes step ``prob.step``."""
        line = self.system.line
        nm = self.system.plan.newmark
        # K_s u_{n+1} from S u = rhs with S = s_k K_s + K_c + s_m M, with the clamps' K_c u taken out of
        # rhs first; K_s a only enters through c5 (zero for average acceleration), so it is carried only
        # when needed. The compiled update forms the next step's predictor in the same pass, in state.rhs.
        self.kernels.remove_clamp_forces(sol.rhs, sol.u, line.clamp_top, line.clamp_messenger, line.clamp_stiffness_N_m)
        state.u, state.v, state.a, state.ks_u, state.ks_v, state.ks_a = self.kernels.update(
            sol.u, sol.rhs, line.mass, self.s_mass, self.s_stiff,
            (state.u, state.v, state.a, state.ks_u, state.ks_v, state.ks_a), self._newmark, nm.c5 != 0.0,
            self.predictor_coefficients, out=state.rhs)
        state.predictor_ready = self.kernels.next_predictor is not None
        state.slack = sol.slack
        # the pantographs' response to the step's forces, S_p^-1 (sum of force times load vector)
        pans = self.system.pantographs
        response = [np.zeros(p.model.n_dof) for p in pans]
        pairs: dict = {}
        for k, c in enumerate(prob.contacts):
            f = float(sol.nu[k])
            response[c.pan] += f * c.b
            pairs[c.key] = PairState(bool(sol.in_contact[k]), bool(sol.penetrating[k]), f, -float(sol.delta[k]),
                                     c.element, c.s, c.normal, float(prob.local[k]))
        state.pairs = pairs
        n_c = len(prob.contacts)
        offset = n_c + (len(sol.nu) - n_c - len(prob.stop_k))
        j = 0
        for i, ps in enumerate(pans):
            ns = ps.model.n_stoppers
            if ns:
                for k in range(ns):
                    response[i] += sol.nu[offset + j + k] * self.pantographs.stop_b[j + k]
                state.stoppers[i] = sol.stop_engaged[j:j + ns].copy()
                j += ns
        self.pantographs.update(state, prob.q_star, response)
        state.poses = list(prob.poses)
        state.step = prob.step

    # ---------------------------------------------------------------------------------------------- bench
    def line_passes(self, state: State, rhs: np.ndarray) -> None:
        """A step's passes over the whole line and nothing else, for timing (``catsim bench``).

        Both sweeps through the factor (``S u = rhs``) and the Newmark update of ``state``'s line arrays,
        which also forms the next predictor: what every exact step costs whatever happens at the
        pantographs. ``state`` is left a state of no physical meaning: its line arrays are updated
        (``state.u`` solves ``S u = rhs``), its step and pantographs are not.
        """
        k = self.kernels
        with self.blas:
            u = k.solve(rhs)
            state.u, state.v, state.a, state.ks_u, state.ks_v, state.ks_a = k.update(
                u, rhs, self.system.line.mass, self.s_mass, self.s_stiff,
                (state.u, state.v, state.a, state.ks_u, state.ks_v, state.ks_a), self._newmark,
                self.system.plan.newmark.c5 != 0.0, self.predictor_coefficients, out=state.rhs)
            state.predictor_ready = False


def _last_penetration(line: LineSystem, c: Contact, last: PairState | None, moved_m: float, local_m_N: float,
                      u: np.ndarray, along_path: bool) -> float:
    """The penetration a contact's damper rate starts from, ``delta(n)`` in ``(delta(n+1) - delta(n)) / dt``
    (m), for the contact ``c`` of the coming step and its pair's state ``last`` (None: a new pair).

    Along the contact's path (``solver.contact_rate = "path"``): ``delta(n)`` at the last step's own contact
    point, so the rate is the relative normal velocity of strip and wire with the strip's sliding along the
    wire's slope in it; the sliding is taken on the smooth wire through the nodes (the difference of
    :meth:`LineSystem.sliding_offset_m` between the two points, at the step's start, ``u``). The kink's
    element mean and a worn wire's flat are not shape the strip slides over: the last penetration is taken
    with this element's mean and this point's flat, as at a wire point.

    At a fixed point of the wire (``"wire_point"``, and for a new pair): ``x_r(n)`` taken at the new contact
    point (the wire kinked by the previous force), so sliding along the wire does not count; ``moved_m`` is how
    far the base's change of pose moved the panhead point along the normal. Its figures change with dt at
    first order (README, "Convergence in element length and time step").
    """
    if along_path and last is not None:
        flat = (0.0 if line.wire_surface_lift_m is None  # a new wire has no flat: its lift is 0 everywhere
                else float(line.surface_lift_m(c.element, c.s) - line.surface_lift_m(last.element, last.s)))
        return (-last.gap_m + float(c.normal @ line.sliding_offset_m(c.element, c.s, u))
                - float(last.normal @ line.sliding_offset_m(last.element, last.s, u))
                - last.force_N * (local_m_N - last.local_m_N) - flat)
    return -c.gap_m - moved_m - (0.0 if last is None else last.force_N) * local_m_N
