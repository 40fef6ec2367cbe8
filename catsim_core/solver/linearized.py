"""Linearized time stepping: linear FE about the static state, contact and slack droppers solved exactly.

The line's equation of motion about its static equilibrium (displacement ``u``, reduced DOFs) is::

    M u'' + C u' + K u = sum_c b_c lambda_c + sum_j w_j mu_j

with the tangent stiffness ``K`` at the static state (tension included), lumped ``M``, Rayleigh damping
``C = a0 M + a1 K_s`` (``K_s``: ``K`` without the dropper clamps, so a slack dropper carries no damping
force either), contact forces ``lambda_c`` along the consistent load vectors ``b_c`` of the contact
points, and slack corrections ``mu_j`` that cancel the force of a dropper clamp that would push
(``w_j`` = +1 on the messenger's vertical DOF, -1 on the dropper top's).

Newmark-beta (``NewmarkConstants``) turns each step into ``S u_{n+1} = r_n + B nu`` with a constant
``S = K + c1 C + c0 M``, factorised once as ``S = U^T U`` (banded Cholesky). The step is solved exactly,
with one forward and one backward substitution over the whole line:

1. forward: ``y = U^-T r_n``;
2. for every nonlinear element, ``z_k = U^-T w_k`` on a window starting at the element's first DOF
   (forward substitution needs nothing before it; the tail beyond the window is below
   ``influence_tolerance`` of its peak and is dropped);
3. the observed quantities are linear in the unknown forces ``nu``: ``w_k^T u = z_k^T (y + Z nu)``, so the
   penetrations and the clamp tensions follow from the small matrix ``Z^T Z``; the piecewise-linear laws
   (penalty contact with alpha, beta; tension-only clamps) are solved by an active-set iteration until the
   states are consistent;
4. backward: ``u_{n+1} = U^-1 (y + Z nu)``; the clamp tensions are checked on the result and the step is
   repeated with the new slack set if any clamp changed state.

The pantographs are small and solved densely with the same Newmark constants; the contact couples them
through ``lambda_c`` on the head. Contact geometry (element, position, normal) is searched at the start of
each step and frozen within it, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

from catsim_core.contact import find_contact_pairs
from catsim_core.model import Model
from catsim_core.solver.banded import BandedCholesky


@dataclass
class PantographInputs:
    """Per-step inputs of one pantograph: extra lift and the base motion relative to its nominal path.

    Attributes (SI; track axes X running, Y lateral, Z vertical; angles right-handed about X, Y, Z)
    ----------------------------------------------------------------------------------------------
    lift_N : float
        Aerodynamic lift added to the static uplift (and to the scenario's lift law).
    base_dx_m, base_dy_m, base_dz_m : float
        Displacement of the pantograph base point (car body roof).
    base_vz_m_s : float
        Vertical velocity of the base point; it drives the base damper. The other velocities do not enter
        the lumped model (their effect on the strip is kinematic and taken from the positions).
    base_roll_rad, base_pitch_rad, base_yaw_rad : float
        Rotation of the base, applied as ``Rz(yaw) Ry(pitch) Rx(roll)``: it moves the panhead by the
        rotation of the lever from the base point to the head and tilts or turns the collector strip.
    """

    lift_N: float = 0.0
    base_dx_m: float = 0.0
    base_dy_m: float = 0.0
    base_dz_m: float = 0.0
    base_vz_m_s: float = 0.0
    base_roll_rad: float = 0.0
    base_pitch_rad: float = 0.0
    base_yaw_rad: float = 0.0

    def pose(self) -> tuple[float, float, float, float, float]:
        """The parts of the input that place the collector strip: dx, dy, roll, pitch, yaw."""
        return (self.base_dx_m, self.base_dy_m, self.base_roll_rad, self.base_pitch_rad, self.base_yaw_rad)


_NO_POSE = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class StepperState:
    """The small mutable state of a run: step index, line and pantograph kinematics, contact/dropper states.

    Attributes
    ----------
    step : int
        Index n of the current time t = n dt.
    u, v, a : ndarray (n,)
        Line displacement (from static), velocity, acceleration.
    q, qd, qdd : list of ndarray
        Pantograph displacement, velocity, acceleration (from the static position).
    slack : ndarray (n_d,) bool
        Dropper clamps that are slack.
    in_contact, penetrating : ndarray (n_p,) bool
        Contact law states of each pantograph.
    contact_force_N, gap_m : ndarray (n_p,)
    contact_point_m : ndarray (n_p, 3)
        Position of the contact point on the wire (NaN when no wire crosses the strip).
    head_height_m : ndarray (n_p,)
        Height of each collector strip (m).
    head_reference_m : ndarray (n_p,)
        Strip height in the pantograph's static position (``q = 0``), fixed at the start of the run (m).
    history : dict of ndarray
        Stepper-specific vectors carried between steps (the nonlinear mode's force corrections).
    ks_u, ks_v, ks_a : ndarray (n,)
        ``K_s u``, ``K_s v``, ``K_s a``: carried along so the stiffness-proportional damping needs no
        sparse product per step (``K_s u_{n+1}`` follows from the solved equation, the other two from
        the Newmark relations, which are linear).
    """

    step: int
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q: list[np.ndarray]
    qd: list[np.ndarray]
    qdd: list[np.ndarray]
    slack: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    contact_force_N: np.ndarray
    gap_m: np.ndarray
    contact_point_m: np.ndarray
    head_height_m: np.ndarray
    head_reference_m: np.ndarray
    ks_u: np.ndarray
    ks_v: np.ndarray
    ks_a: np.ndarray
    counters: dict[str, int] = field(default_factory=dict)
    history: dict[str, np.ndarray] = field(default_factory=dict)
    poses: list[tuple[float, float, float, float, float]] = field(default_factory=list)

    def copy(self) -> StepperState:
        return StepperState(
            self.step, self.u.copy(), self.v.copy(), self.a.copy(),
            [x.copy() for x in self.q], [x.copy() for x in self.qd], [x.copy() for x in self.qdd],
            self.slack.copy(), self.in_contact.copy(), self.penetrating.copy(),
            self.contact_force_N.copy(), self.gap_m.copy(), self.contact_point_m.copy(),
            self.head_height_m.copy(), self.head_reference_m.copy(), self.ks_u.copy(), self.ks_v.copy(), self.ks_a.copy(),
            dict(self.counters), {k: v.copy() for k, v in self.history.items()}, list(self.poses),
        )


class ContactSearchError(RuntimeError):
    """A pantograph left the modelled contact wire."""


@dataclass(frozen=True)
class _Contact:
    """A contact pair frozen for one step."""

    pan: int
    element: int
    s: float
    r: float
    normal: np.ndarray
    dofs: np.ndarray
    weights: np.ndarray
    search_penetration_m: float
    start: int
    z: np.ndarray
    z_head: float


class LinearizedStepper:
    """Exact step of the linearized model (see module docstring).

    Parameters
    ----------
    model : Model
    """

    def __init__(self, model: Model):
        self.model = model
        # Banded solves run on one BLAS thread (a second one makes them several times slower); the
        # limit is applied around each call, not process-wide, because an FMU shares its host's process.
        self._blas = ThreadpoolController()
        with self._one_thread():
            self._setup(model)

    def _one_thread(self):
        return self._blas.limit(limits=1, user_api="blas")

    def _setup(self, model: Model) -> None:
        nm = model.newmark
        a0, a1 = model.rayleigh_mass_1_s, model.rayleigh_stiffness_s
        self.n = model.n
        self.k_clamp = model.clamp_stiffness()
        self._predictor_coefficients = (nm.c0 + a0 * nm.c1, nm.c2 + a0 * nm.c4, nm.c3 + a0 * nm.c5,
                                        a1 * nm.c1, a1 * nm.c4, a1 * nm.c5)
        self.s_mass = nm.c0 + nm.c1 * a0
        self.s_stiff = 1.0 + nm.c1 * a1
        s = self.s_stiff * model.k_struct + self.k_clamp + sp.diags(self.s_mass * model.mass)
        self.factor = BandedCholesky(s)
        self._ab = self.factor._factor
        self.kd = self.factor.bandwidth
        # Window lengths of z = U^-T w: measured on a contact wire node in the middle of the line.
        tol = model.scenario.solver.influence_tolerance
        mid = model.contact_dofs[len(model.contact_dofs) // 2]
        self.window = self._window_length(mid[mid >= 0], tol)
        # clamp vectors w_j: -1 at the dropper top, +1 at the messenger node
        self.clamp_start = np.minimum(model.clamp_top, model.clamp_messenger)
        self.clamp_z = [
            self._forward_window(np.array([model.clamp_top[j], model.clamp_messenger[j]]), np.array([-1.0, 1.0]))[1]
            for j in range(len(model.clamp_top))
        ]
        # pantograph effective matrices
        self.pan_s_inv = []
        for p in model.pantographs:
            sp_ = p.stiffness + nm.c1 * p.damping + nm.c0 * p.mass_kg
            self.pan_s_inv.append(np.linalg.inv(sp_))

    # ----------------------------------------------------------------------------------------------
    def _forward_window(self, dofs: np.ndarray, weights: np.ndarray) -> tuple[int, np.ndarray]:
        """``z = U^-T w`` for a vector with entries ``weights`` at ``dofs``, on its window."""
        start = int(dofs.min())
        stop = min(start + self.window, self.n)
        rhs = np.zeros((stop - start, 1))
        rhs[dofs - start, 0] = weights
        z, _info = lapack.dtbtrs(self._ab[:, start:stop], rhs, uplo="U", trans="T")
        return start, z[:, 0]

    def _window_length(self, dofs: np.ndarray, tol: float) -> int:
        """Smallest window holding every entry of U^-T e_k above tol * peak, for the given DOFs, plus 20 %."""
        start = int(dofs.min())
        stop = min(start + 8000, self.factor.n)
        length = 1
        for k in dofs:
            rhs = np.zeros((stop - start, 1))
            rhs[k - start, 0] = 1.0
            z = lapack.dtbtrs(self._ab[:, start:stop], rhs, uplo="U", trans="T")[0][:, 0]
            above = np.flatnonzero(np.abs(z) > tol * np.abs(z).max())
            length = max(length, int(above[-1]) + 1)
        return min(int(1.2 * length) + self.kd, self.factor.n)

    # ----------------------------------------------------------------------------------------------
    def initial_state(self, inputs: list[PantographInputs] | None = None) -> StepperState:
        """Line in static equilibrium pressed by every pantograph's static uplift, pantographs at rest.

        ``inputs`` give the base poses at t = 0 (default: nominal); lift and base heave are taken to
        start from zero.

        The line's initial deflection solves ``K u_0 = sum_c b_c F_0`` so the run starts without the
        transient of a pantograph landing on an undeflected wire.
        """
        with self._one_thread():
            return self._initial_state(inputs)

    def _initial_state(self, inputs: list[PantographInputs] | None) -> StepperState:
        m = self.model
        n_p = len(m.pantographs)
        k_full = (m.k_struct + self.k_clamp).tocsc()
        x0 = m.pantograph_x_m(0)
        poses = [inp.pose() for inp in inputs] if inputs is not None else [_NO_POSE] * n_p
        load = np.zeros(self.n)
        pairs = []
        # first guess of the head heights (the lever of base rotations): the static wire height
        head_ref = m.contact_static_m[np.searchsorted(m.contact_x_m, x0), 2].copy()
        for i, pan in enumerate(m.pantographs):
            pair = self._search(i, x0[i], np.zeros(self.n), head_ref[i], poses[i])
            if pair is None:
                raise ContactSearchError(f"pantograph {i + 1} does not touch the contact wire at its start position {x0[i]:.2f} m")
            pairs.append(pair)
            dofs, w = m.contact_element_vector(pair.element, pair.s, pair.normal)
            load[dofs] += w * pan.static_uplift_N
        u0 = spla.spsolve(k_full, load)
        # the strip sits F0 (1/alpha + in-element kink) inside the deflected wire at the contact point; the
        # lever of a rotated base depends on the head height itself, so the height is found by iteration
        for i, pan in enumerate(m.pantographs):
            alpha = m.scenario.pantographs[i].contact_stiffness_N_m
            for _ in range(5):
                pair = self._search(i, x0[i], u0, head_ref[i], poses[i])
                if pair is None:
                    raise ContactSearchError(f"pantograph {i + 1} does not touch the contact wire at its start "
                                             f"position {x0[i]:.2f} m")
                compliance = m.contact_local_compliance(pair.element, pair.s) + 1.0 / alpha
                # gap = wire - strip along the normal; move the strip so that -gap = F0 * compliance
                change = (-pair.gap_m - pan.static_uplift_N * compliance) / pair.normal[2]
                head_ref[i] -= change
                if abs(change) < 1e-12:
                    break
            pairs[i] = pair
        q = [np.zeros(p.n_dof) for p in m.pantographs]
        st = StepperState(
            step=0, u=u0, v=np.zeros(self.n), a=np.zeros(self.n),
            q=q, qd=[x.copy() for x in q], qdd=[x.copy() for x in q],
            slack=np.zeros(len(m.clamp_top), bool),
            in_contact=np.ones(n_p, bool), penetrating=np.zeros(n_p, bool),
            contact_force_N=np.array([p.static_uplift_N for p in m.pantographs]),
            gap_m=np.array([-p.static_uplift_N / s.contact_stiffness_N_m for p, s in zip(m.pantographs, m.scenario.pantographs)]),
            contact_point_m=np.array([self._wire_point(p.element, p.s, u0) for p in pairs]),
            head_height_m=head_ref.copy(),
            head_reference_m=head_ref,
            ks_u=m.k_struct @ u0, ks_v=np.zeros(self.n), ks_a=np.zeros(self.n),
            counters={"active_set_iterations": 0, "dropper_retries": 0},
            poses=poses,
        )
        return st

    def _wire_point(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """Position of a point on a contact wire element's chord (m): static position plus displacement."""
        m = self.model
        x = (1.0 - s) * m.contact_static_m[element] + s * m.contact_static_m[element + 1]
        d = m.contact_dofs[element:element + 2, :3]
        disp = np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
        return x + (1.0 - s) * disp[0] + s * disp[1]

    def _strip(self, pan: int, x_p: float, z_head: float, pose: tuple[float, float, float, float, float]):
        """End points of the collector strip of pantograph ``pan`` (m), each shape (3,).

        The strip lies across the track at the head, ``z_head`` high; the base pose moves the head by the
        rotated lever from the base point (``base_height_m``) and turns the strip with it.
        """
        dx, dy, roll, pitch, yaw = pose
        half = self.model.pantographs[pan].working_half_width_m
        if pose == _NO_POSE:
            return np.array([x_p, -half, z_head]), np.array([x_p, half, z_head])
        # columns of R = Rz(yaw) Ry(pitch) Rx(roll) for the strip axis (Y) and the lever (Z), in scalars:
        # this runs every step of a run with base motion
        cr, sr, cp, sp_, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                                   math.cos(yaw), math.sin(yaw))
        ry = (cy * sp_ * sr - sy * cr, sy * sp_ * sr + cy * cr, cp * sr)
        rz = (cy * sp_ * cr + sy * sr, sy * sp_ * cr - cy * sr, cp * cr)
        lever = z_head - self.model.scenario.pantographs[pan].base_height_m
        cx, cy_, cz = x_p + dx + lever * rz[0], dy + lever * rz[1], z_head + lever * (rz[2] - 1.0)
        ax, ay, az = half * ry[0], half * ry[1], half * ry[2]
        return np.array([cx - ax, cy_ - ay, cz - az]), np.array([cx + ax, cy_ + ay, cz + az])

    def _search(self, pan: int, x_p: float, u: np.ndarray, z_head: float,
                pose: tuple[float, float, float, float, float] = _NO_POSE):
        """Contact pair of pantograph ``pan`` at ``x_p``, strip ``z_head`` high, wire displaced by ``u``."""
        m = self.model
        a, b = self._strip(pan, x_p, z_head, pose)
        # candidates: elements within reach of the strip (nodes move far less than an element length)
        x_lo, x_hi = min(a[0], b[0]), max(a[0], b[0])
        lo = max(int(np.searchsorted(m.contact_x_m, x_lo - 0.3)) - 1, 0)
        hi = min(int(np.searchsorted(m.contact_x_m, x_hi + 0.3)) + 1, len(m.contact_x_m) - 1)
        if hi - lo < 1:
            return None
        nodes = np.arange(lo, hi + 1)
        tdofs = m.contact_dofs[nodes, :3]
        disp = np.where(tdofs >= 0, u[np.maximum(tdofs, 0)], 0.0)
        xw = m.contact_static_m[nodes] + disp
        pairs = find_contact_pairs(xw[:-1], xw[1:], a, b)
        if not pairs:
            return None
        p = pairs[0]
        return type(p)(p.element + lo, p.s, p.r, p.normal, p.gap_m)

    # ----------------------------------------------------------------------------------------------
    def step(self, st: StepperState, inputs: list[PantographInputs]) -> StepperState:
        """Advance ``st`` by one time step in place and return it."""
        with self._one_thread():
            return self._step(st, inputs)

    def _step(self, st: StepperState, inputs: list[PantographInputs]) -> StepperState:
        r_pred = self._line_predictor(st)
        prob = self._frozen_step_problem(st, inputs)
        sol = self._solve_step(prob, r_pred, st.slack.copy(), prob.in_contact, prob.penetrating, st.counters,
                               frozen=False)
        self._finish(st, prob, sol)
        return st

    # ----------------------------------------------------------------------------------------------
    def _line_predictor(self, st: StepperState) -> np.ndarray:
        """Newmark right-hand side of the line without nonlinear forces, ``r_n`` (N)."""
        # M (c0 u + c2 v + c3 a) + C (c1 u + c4 v + c5 a), C = a0 M + a1 K_s, with the coefficients merged
        cu, cv, ca, ku, kv, ka = self._predictor_coefficients
        r = cu * st.u
        r += cv * st.v
        r += ca * st.a
        r *= self.model.mass
        r += ku * st.ks_u
        r += kv * st.ks_v
        if ka != 0.0:
            r += ka * st.ks_a
        return r

    def _frozen_step_problem(self, st: StepperState, inputs: list[PantographInputs]) -> _StepProblem:
        """Pantograph predictors and the contact pairs of the coming step, frozen within it."""
        m = self.model
        nm = m.newmark
        n_next = st.step + 1
        x_next = m.pantograph_x_m(n_next)
        q_star, s_inv0 = [], []
        for i, pan in enumerate(m.pantographs):
            inp = inputs[i]
            sc = m.scenario.pantographs[i]
            uplift = pan.static_uplift_N + sc.aero_lift_N(m.scenario.operation.speed_km_h) + inp.lift_N
            f = pan.force(uplift, inp.base_dz_m, inp.base_vz_m_s)
            rhs = (f + pan.mass_kg @ (nm.c0 * st.q[i] + nm.c2 * st.qd[i] + nm.c3 * st.qdd[i])
                   + pan.damping @ (nm.c1 * st.q[i] + nm.c4 * st.qd[i] + nm.c5 * st.qdd[i]))
            q_star.append(self.pan_s_inv[i] @ rhs)
            s_inv0.append(self.pan_s_inv[i][:, 0])

        contacts: list[_Contact] = []
        for i in range(len(m.pantographs)):
            z_head = st.head_reference_m[i] + st.q[i][0]
            pair = self._search(i, x_next[i], st.u, z_head, inputs[i].pose())
            if pair is None:
                if not (m.contact_x_m[0] < x_next[i] < m.contact_x_m[-1]):
                    raise ContactSearchError(
                        f"pantograph {i + 1} at {x_next[i]:.2f} m has left the modelled line "
                        f"[{m.contact_x_m[0]:.1f}, {m.contact_x_m[-1]:.1f}] m")
                continue
            dofs, w = m.contact_element_vector(pair.element, pair.s, pair.normal)
            start, z = self._forward_window(dofs, w)
            contacts.append(_Contact(i, pair.element, pair.s, pair.r, pair.normal, dofs, w, -pair.gap_m, start, z,
                                     z_head))

        dt = m.dt
        nz = np.array([c.normal[2] for c in contacts])
        local = np.array([m.contact_local_compliance(c.element, c.s) for c in contacts])
        base = np.empty(len(contacts))
        rate_const = np.empty(len(contacts))
        for k, c in enumerate(contacts):
            i = c.pan
            base[k] = c.search_penetration_m + nz[k] * (q_star[i][0] - st.q[i][0]) + c.weights @ st.u[c.dofs]
            # Penetration rate: the change over the step caused by the motion of the two bodies,
            # (x_r(n+1) - x_r(n)) / dt with x_r(n) taken at the new contact point (the wire kinked by the
            # previous force), so sliding along the discretised wire does not count as approach.
            before = c.search_penetration_m
            if inputs[i].pose() != st.poses[i]:
                # the base moved the strip during the step: that motion is approach, so the previous
                # penetration is taken with the strip point where the previous pose had it
                a_new, b_new = self._strip(i, x_next[i], c.z_head, inputs[i].pose())
                a_old, b_old = self._strip(i, x_next[i], c.z_head, st.poses[i])
                moved = (a_new - a_old) + c.r * ((b_new - a_new) - (b_old - a_old))
                before -= float(c.normal @ moved)
            previous = before - st.contact_force_N[i] * local[k]
            rate_const[k] = -previous / dt
        return _StepProblem(
            step=n_next,
            poses=[inp.pose() for inp in inputs],
            contacts=contacts,
            q_star=q_star,
            s_inv0=s_inv0,
            delta_base=base,
            rate_const=rate_const,
            local=local,
            point_compliance=np.array([nz[k] ** 2 * s_inv0[c.pan][0] for k, c in enumerate(contacts)]) + local,
            alpha=np.array([m.scenario.pantographs[c.pan].contact_stiffness_N_m for c in contacts]),
            beta=np.array([m.scenario.pantographs[c.pan].contact_damping_Ns_m for c in contacts]),
            in_contact=np.array([st.in_contact[c.pan] for c in contacts], bool),
            penetrating=np.array([st.penetrating[c.pan] for c in contacts], bool),
        )

    def _solve_step(self, prob: _StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray,
                    pen: np.ndarray, counters: dict, *, frozen: bool) -> _StepSolution:
        """Solve ``S u = rhs + B nu`` with the contact and clamp laws.

        ``frozen=False``: exact, the active sets are iterated until consistent. ``frozen=True``: the given
        states are used as they are (one Newton iteration of the nonlinear mode); the returned states are
        the ones the solution implies, for the caller's check.
        """
        m = self.model
        dt = m.dt
        contacts = prob.contacts
        y0 = _forward(self._ab, rhs)
        delta_star = prob.delta_base - np.array([c.z @ y0[c.start:c.start + len(c.z)] for c in contacts])
        for _retry in range(len(slack) + 2):
            sl = np.flatnonzero(slack)
            windows = [(c.start, c.z) for c in contacts] + [(int(self.clamp_start[j]), self.clamp_z[j]) for j in sl]
            gram = _gram(windows)
            t_star = np.array([
                m.clamp_static_N[j] + m.clamp_stiffness_N_m[j]
                * (self.clamp_z[j] @ y0[self.clamp_start[j]:self.clamp_start[j] + len(self.clamp_z[j])])
                for j in sl
            ])
            nu, delta, new_in, new_pen, _touch = _solve_laws(
                gram, delta_star, prob.rate_const, prob.point_compliance, prob.alpha, prob.beta, dt, t_star,
                m.clamp_stiffness_N_m[sl], in_c, pen, counters, frozen=frozen)
            y = y0.copy()
            for (start, z), val in zip(windows, nu):
                y[start:start + len(z)] += val * z
            u_new = _backward(self._ab, y)
            tension = m.clamp_static_N + m.clamp_stiffness_N_m * (u_new[m.clamp_messenger] - u_new[m.clamp_top])
            new_slack = tension < 0.0
            if frozen or np.array_equal(new_slack, slack):
                total = rhs.copy()
                for k, c in enumerate(contacts):
                    total[c.dofs] += nu[k] * c.weights
                mu = nu[len(contacts):]
                np.add.at(total, m.clamp_top[sl], -mu)
                np.add.at(total, m.clamp_messenger[sl], mu)
                return _StepSolution(u_new, nu, delta, new_in, new_pen, slack, new_slack, total)
            slack = new_slack
            in_c, pen = new_in, new_pen
            counters["dropper_retries"] = counters.get("dropper_retries", 0) + 1
        raise RuntimeError("the set of slack droppers does not settle within a step")

    def _finish(self, st: StepperState, prob: _StepProblem, sol: _StepSolution) -> None:
        st.poses = list(prob.poses)
        """Newmark update of line and pantographs, and the step's outputs."""
        m = self.model
        nm = m.newmark
        du = sol.u - st.u
        a_new = nm.acceleration(du, st.v, st.a)
        st.v = nm.velocity(du, st.v, st.a)
        st.a = a_new
        st.u = sol.u
        # K_s u_{n+1} from S u = rhs with S = s_k K_s + K_c + s_m M
        t, msg, kc = m.clamp_top, m.clamp_messenger, m.clamp_stiffness_N_m
        ks_u = (self.s_mass * m.mass) * sol.u
        np.subtract(sol.rhs, ks_u, out=ks_u)
        pull = kc * (sol.u[t] - sol.u[msg])  # each node has one clamp: no repeated indices
        ks_u[t] -= pull
        ks_u[msg] += pull
        ks_u /= self.s_stiff
        dks = ks_u - st.ks_u
        if nm.c5 != 0.0:  # K_s a only enters through c5 (zero for average acceleration)
            ks_a = nm.acceleration(dks, st.ks_v, st.ks_a)
            st.ks_v = nm.velocity(dks, st.ks_v, st.ks_a)
            st.ks_a = ks_a
        else:
            st.ks_v = nm.velocity(dks, st.ks_v, st.ks_a)
        st.ks_u = ks_u
        st.slack = sol.slack
        force = np.zeros(len(m.pantographs))
        st.gap_m[:] = np.nan
        st.contact_point_m[:] = np.nan
        st.in_contact[:] = False
        st.penetrating[:] = False
        normal_z = np.ones(len(m.pantographs))
        for k, c in enumerate(prob.contacts):
            force[c.pan] = sol.nu[k]
            st.in_contact[c.pan] = sol.in_contact[k]
            st.penetrating[c.pan] = sol.penetrating[k]
            st.gap_m[c.pan] = -sol.delta[k]
            st.contact_point_m[c.pan] = self._wire_point(c.element, c.s, sol.u) + sol.nu[k] * prob.local[k] * c.normal
            normal_z[c.pan] = c.normal[2]
        for i in range(len(m.pantographs)):
            q_new = prob.q_star[i] - normal_z[i] * force[i] * prob.s_inv0[i]
            dq = q_new - st.q[i]
            qdd_new = nm.acceleration(dq, st.qd[i], st.qdd[i])
            st.qd[i] = nm.velocity(dq, st.qd[i], st.qdd[i])
            st.qdd[i] = qdd_new
            st.q[i] = q_new
            st.head_height_m[i] = st.head_reference_m[i] + q_new[0]
        st.contact_force_N = force
        st.step = prob.step

    def clamp_tension_N(self, st: StepperState) -> np.ndarray:
        """Force in each dropper clamp (N); zero where slack."""
        m = self.model
        t = m.clamp_static_N + m.clamp_stiffness_N_m * (st.u[m.clamp_messenger] - st.u[m.clamp_top])
        return np.maximum(t, 0.0)


def _solve_laws(gram, delta_star, rate_const, point_compliance, alpha, beta, dt, t_star, kc, in_c, pen, counters,
                *, frozen: bool = False):
    """Active-set solution of the contact and slack-clamp laws for one step.

    Unknowns ``nu = [lambda (contacts), mu (slack clamps)]``. Contact ``c`` has penetration
    ``delta_c = delta*_c - (G nu)_c - p_c lambda_c`` and rate ``delta_c / dt + e_c``; its force is
    ``alpha delta + beta rate`` while in contact and penetrating, ``alpha delta`` while in contact and
    separating, 0 without contact. A slack clamp carries the correction ``mu_j = T_j = T*_j + k_j (G nu)_j``.

    The law jumps at ``delta = 0`` when the strip approaches (``beta rate > 0``), so the active-set iteration
    can cycle between "in" and "out"; the consistent answer is then the touching state ``delta = 0`` with
    ``0 <= lambda <= beta rate``, which is solved for directly.

    Returns
    -------
    nu, delta, in_contact, penetrating, touching
    """
    n_c = len(delta_star)
    n_sl = len(t_star)
    n_u = n_c + n_sl
    touch = np.zeros(n_c, bool)
    seen: set[bytes] = set()
    nu = np.zeros(n_u)
    delta = delta_star.copy()
    for _it in range(4 * n_c + 10):
        counters["active_set_iterations"] = counters.get("active_set_iterations", 0) + 1
        kappa = np.where(in_c, alpha + np.where(pen, beta / dt, 0.0), 0.0)
        eps = np.where(in_c & pen, beta * rate_const, 0.0)
        a_mat = np.zeros((n_u, n_u))
        rhs = np.zeros(n_u)
        # contact rows: lambda - kappa delta(nu) = eps
        a_mat[:n_c, :] = kappa[:, None] * gram[:n_c, :]
        a_mat[np.arange(n_c), np.arange(n_c)] += 1.0 + kappa * point_compliance
        rhs[:n_c] = eps + kappa * delta_star
        # touching rows: delta(nu) = 0
        for c in np.flatnonzero(touch):
            a_mat[c, :] = gram[c, :]
            a_mat[c, c] += point_compliance[c]
            rhs[c] = delta_star[c]
        # slack clamp rows: mu - T(nu) = 0
        a_mat[n_c:, :] = -kc[:, None] * gram[n_c:, :]
        a_mat[n_c + np.arange(n_sl), n_c + np.arange(n_sl)] += 1.0
        rhs[n_c:] = t_star
        nu = np.asarray(np.linalg.solve(a_mat, rhs), dtype=float) if n_u else rhs
        if touch.any():
            cap = beta * np.maximum(rate_const, 0.0)
            nu[:n_c][touch] = np.clip(nu[:n_c][touch], 0.0, cap[touch])
            delta = delta_star - gram[:n_c, :] @ nu - point_compliance * nu[:n_c]
            delta[touch] = 0.0
            return nu, delta, touch | in_c, pen & ~touch, touch
        delta = delta_star - gram[:n_c, :] @ nu - point_compliance * nu[:n_c]
        rate = delta / dt + rate_const
        new_in = delta > 0.0
        new_pen = new_in & (rate > 0.0)
        if frozen:
            return nu, delta, new_in, new_pen, touch
        if np.array_equal(new_in, in_c) and np.array_equal(new_pen, pen):
            return nu, delta, in_c, pen, touch
        key = new_in.tobytes() + new_pen.tobytes()
        if key in seen:
            touch = new_in != in_c
            counters["touching_steps"] = counters.get("touching_steps", 0) + 1
        seen.add(key)
        in_c, pen = new_in, new_pen
    raise RuntimeError("contact active-set iteration did not settle")


@dataclass(frozen=True)
class _StepProblem:
    """What a step freezes before it is solved: pantograph predictors, contact pairs, law data."""

    step: int
    poses: list[tuple[float, float, float, float, float]]
    contacts: list[_Contact]
    q_star: list[np.ndarray]
    s_inv0: list[np.ndarray]
    delta_base: np.ndarray
    rate_const: np.ndarray
    local: np.ndarray
    point_compliance: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray


@dataclass(frozen=True)
class _StepSolution:
    u: np.ndarray
    nu: np.ndarray
    delta: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    slack: np.ndarray
    new_slack: np.ndarray
    rhs: np.ndarray  # S u = rhs, nonlinear forces included


def _forward(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``U^-T rhs`` for the upper band factor ``ab``."""
    return lapack.dtbtrs(ab, rhs[:, None], uplo="U", trans="T")[0][:, 0]


def _backward(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``U^-1 rhs`` for the upper band factor ``ab``."""
    return lapack.dtbtrs(ab, rhs[:, None], uplo="U", trans="N")[0][:, 0]


def _gram(windows: list[tuple[int, np.ndarray]]) -> np.ndarray:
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
