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
from typing import Self

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

from catsim_core.model import Model
from catsim_core.pantograph import STRIP
from catsim_core.solver.active_set import NOT_FINITE, SETTLED
from catsim_core.solver.banded import BandedCholesky
from catsim_core.solver.errors import ContactSearchError, DewirementError, StepError
from catsim_core.solver.kernels import LineKernels, resolve_kernels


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

    The stepper updates the arrays in place and keeps data derived from them between steps (the next
    step's predictor): to change a state by hand, assign new arrays (``st.u = u``) rather than writing
    into them; :meth:`copy` gives an independent state.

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
    pairs : dict
        Contact law state of every contact pair of the last step, keyed by ``(pantograph, line, part)``:
        ``(in_contact, penetrating, force_N)``.
    stoppers : list of ndarray (n_s,) bool
        Engaged stoppers of each pantograph.
    in_contact, penetrating : ndarray (n_p,) bool
        Whether any pair of each pantograph is in contact / penetrating.
    contact_force_N : ndarray (n_p,)
        Total contact force on each pantograph (N).
    gap_m : ndarray (n_p,)
        Smallest gap of each pantograph's pairs (m; NaN without a pair).
    contact_point_m : ndarray (n_p, 3)
        Position of the contact point carrying the largest force (the nearest pair's without force;
        NaN when no wire crosses the panhead).
    line_force_N, line_height_m, line_gap_m : ndarray (n_p, n_lines)
        Contact force, contact point height and gap per pantograph and OCL (NaN height and gap when the
        OCL's contact wire does not cross the panhead).
    part_force_N : ndarray (n_p, n_lines, 2)
        Contact force per pantograph, OCL and kind of panhead part (0: strips, 1: horns).
    head_height_m : ndarray (n_p,)
        Height of each panhead reference point (top of the strips) above rail (m).
    head_reference_m : ndarray (n_p,)
        That height in the pantograph's static position (``q = 0``), fixed at the start of the run (m).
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
    pairs: dict[tuple[int, int, int], tuple[bool, bool, float]]
    stoppers: list[np.ndarray]
    in_contact: np.ndarray
    penetrating: np.ndarray
    contact_force_N: np.ndarray
    gap_m: np.ndarray
    contact_point_m: np.ndarray
    line_force_N: np.ndarray
    line_height_m: np.ndarray
    line_gap_m: np.ndarray
    part_force_N: np.ndarray
    head_height_m: np.ndarray
    head_reference_m: np.ndarray
    ks_u: np.ndarray
    ks_v: np.ndarray
    ks_a: np.ndarray
    counters: dict[str, int] = field(default_factory=dict)
    poses: list[tuple[float, float, float, float, float]] = field(default_factory=list)

    def copy(self) -> StepperState:
        return StepperState(
            self.step, self.u.copy(), self.v.copy(), self.a.copy(),
            [x.copy() for x in self.q], [x.copy() for x in self.qd], [x.copy() for x in self.qdd],
            self.slack.copy(), dict(self.pairs), [x.copy() for x in self.stoppers],
            self.in_contact.copy(), self.penetrating.copy(),
            self.contact_force_N.copy(), self.gap_m.copy(), self.contact_point_m.copy(),
            self.line_force_N.copy(), self.line_height_m.copy(), self.line_gap_m.copy(), self.part_force_N.copy(),
            self.head_height_m.copy(), self.head_reference_m.copy(), self.ks_u.copy(), self.ks_v.copy(),
            self.ks_a.copy(), dict(self.counters), list(self.poses),
        )


_WIRE_SEARCH_RADIUS_M = 5.0
"""How far from a panhead, in plan, a wire is looked for when none crosses it (dewirement or line end)."""


@dataclass(slots=True)
class _Pair:
    """A contact-wire element crossing a panhead contact element in projection (paper, section 3.1)."""

    line: int
    part: int
    element: int
    s: float
    pan_element: int
    r: float
    normal: np.ndarray
    gap_m: float


@dataclass(slots=True)
class _Contact:
    """A contact pair frozen for one step."""

    pan: int
    key: tuple[int, int, int]
    pair: _Pair
    dofs: np.ndarray
    weights: np.ndarray
    a: np.ndarray  # load vector on the pantograph's DOFs per unit contact force
    b: np.ndarray  # S_p^-1 a
    search_penetration_m: float
    start: int
    z: np.ndarray

    @property
    def element(self) -> int:
        return self.pair.element

    @property
    def s(self) -> float:
        return self.pair.s

    @property
    def normal(self) -> np.ndarray:
        return self.pair.normal


# Steps whose pantograph bases are evaluated together on a curved track (see LinearizedStepper._base).
_BASE_BLOCK = 256

# Pairs whose gap exceeds this at the start of a step cannot close within it (relative speeds stay far
# below 50 m/s) and are left out of the step's unknowns unless they were in contact.
_REACH_M = 0.05

_NONE = np.zeros(0, int)

# Pantographs with more DOFs than this (3D frames) keep their damping matrix sparse.
_DENSE_PANTOGRAPH_DOFS = 16


class _OneBlasThread:
    """Context manager: the process's BLAS libraries on one thread inside, their own counts restored after.

    ``threadpoolctl``'s ``limit`` context does the same with an inquiry of every library on entry, about
    20-50 us, which is several percent of a step when entered per step; this one asks the libraries
    found at construction for their thread counts and changes only those above one (about 2 us).
    Re-entrant.
    """

    def __init__(self) -> None:
        self._libs = ThreadpoolController().select(user_api="blas").lib_controllers
        self._saved: list[list[tuple[object, int]]] = []

    def __enter__(self) -> Self:
        changed = []
        for lib in self._libs:
            n = lib.get_num_threads()
            if n is not None and n != 1:
                lib.set_num_threads(1)
                changed.append((lib, n))
        self._saved.append(changed)
        return self

    def __exit__(self, *exc) -> None:
        for lib, n in self._saved.pop():
            lib.set_num_threads(n)  # type: ignore[attr-defined]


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
        self._blas = _OneBlasThread()
        with self._one_thread():
            self._setup(model)

    def _one_thread(self) -> _OneBlasThread:
        return self._blas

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
        self.kernels = LineKernels(self._ab, resolve_kernels(model.scenario.solver.kernels))
        self._newmark = (nm.c0, nm.c1, nm.c2, nm.c3, nm.c4, nm.c5)
        # droppers slack in the static state, and the force of their play, k * play (N)
        self._play_force = model.clamp_stiffness_N_m * model.clamp_play_m
        self._has_play = self._play_force > 0.0
        self._any_play = bool(self._has_play.any())
        # the step adds the clamp forces to the right-hand side and takes K_c u out of it with fancy-index
        # updates, exact only when no DOF repeats: each dropper top and messenger node carries one clamp
        both = np.concatenate([model.clamp_top, model.clamp_messenger])
        if len(np.unique(both)) != len(both):
            raise ValueError("two dropper clamps share a node: the linearized stepper needs one clamp per node")
        # Window lengths of z = U^-T w: measured on a contact wire node in the middle of the line.
        tol = model.scenario.solver.influence_tolerance
        mid = model.contact_dofs[len(model.contact_dofs) // 2]
        self.window = self._window_length(mid[mid >= 0], tol)
        # clamp vectors w_j: -1 at the dropper top, +1 at the messenger node
        self.clamp_start = np.minimum(model.clamp_top, model.clamp_messenger)
        # their windows z_j = U^-T w_j packed one per row, zero beyond its length (the compiled step reads
        # the rows, the Python step the views clamp_z)
        n_d = len(model.clamp_top)
        self._zd = np.zeros((n_d, self.window))
        self._zd_start = np.asarray(self.clamp_start, np.int64)
        self._zd_len = np.empty(n_d, np.int64)
        for j in range(n_d):
            z = self._forward_window(np.array([model.clamp_top[j], model.clamp_messenger[j]]), np.array([-1.0, 1.0]))[1]
            self._zd[j, :len(z)] = z
            self._zd_len[j] = len(z)
        self.clamp_z = [self._zd[j, :self._zd_len[j]] for j in range(n_d)]
        self._saved = np.empty((0, self.window))  # the values a compiled step's window adds overwrite; grown
        # their Gram matrix z_j . z_l, fixed for the run (the slack clamps' block of a step's compliance)
        self._clamp_gram = _gram([(int(self.clamp_start[j]), self.clamp_z[j]) for j in range(len(model.clamp_top))])
        # the clamp law's arrays for the kernels' slack check: tension = offset + k (u[messenger] - u[top])
        self._clamp_law = (model.clamp_messenger, model.clamp_top, model.clamp_static_N - self._play_force,
                           model.clamp_stiffness_N_m)
        # pantograph effective matrices S_p = K + c1 C + c0 M, inverted (a few hundred DOFs at most). A step
        # needs S_p^-1 times the Newmark right-hand side and times each unknown's load vector; the contact
        # load vectors touch the DOFs of one panhead element, so S_p^-1 a is a combination of a few columns,
        # read as rows of the transpose. A 3D frame's mass is diagonal and its damping sparse: stored so.
        self.pan_s_inv = []
        self._pan_s_inv_t = []
        self._pan_mass_diag: list[np.ndarray | None] = []
        self._pan_damping: list[np.ndarray | sp.csr_matrix] = []
        for p in model.pantographs:
            sp_ = p.stiffness + nm.c1 * p.damping + nm.c0 * p.mass_kg
            self.pan_s_inv.append(np.linalg.inv(sp_))
            self._pan_s_inv_t.append(np.ascontiguousarray(self.pan_s_inv[-1].T))
            diag = np.diag(p.mass_kg).copy()
            self._pan_mass_diag.append(diag if np.array_equal(p.mass_kg, np.diag(diag)) else None)
            self._pan_damping.append(sp.csr_matrix(p.damping) if p.n_dof > _DENSE_PANTOGRAPH_DOFS else p.damping)
        self._part_kind = [[0 if kind == STRIP else 1 for _name, kind in p.parts] for p in model.pantographs]
        self._base_cache: list[dict[float, tuple[np.ndarray, np.ndarray]]] = [{} for _ in model.pantographs]
        # the stoppers of all pantographs in order: owner, vectors, limits, stiffnesses (fixed for the run)
        pans = model.pantographs
        self._stop_pan = np.concatenate([np.full(p.n_stoppers, i, int) for i, p in enumerate(pans)]).astype(int)
        self._stop_w = [p.stopper_w[j] for p in pans for j in range(p.n_stoppers)]
        self._stop_limit = np.concatenate([p.stopper_limit_m for p in pans]) if len(self._stop_pan) else np.zeros(0)
        self._stop_k = np.concatenate([p.stopper_stiffness_N_m for p in pans]) if len(self._stop_pan) else np.zeros(0)
        self._stop_b = [self.pan_s_inv[i] @ w for w, i in zip(self._stop_w, self._stop_pan)]  # S_p^-1 w
        self._frame_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._next_predictor: tuple | None = None  # see _line_predictor
        self._pan_elements = [np.asarray(p.elements, int).reshape(-1, 2) for p in model.pantographs]
        self._pan_element_part = [[int(k) for k in p.element_part] for p in model.pantographs]

    # ----------------------------------------------------------------------------------------------
    def _forward_window(self, dofs: np.ndarray, weights: np.ndarray) -> tuple[int, np.ndarray]:
        """``z = U^-T w`` for a vector with entries ``weights`` at ``dofs``, on its window."""
        start = int(dofs.min())
        stop = min(start + self.window, self.n)
        rhs = np.zeros(stop - start)
        rhs[dofs - start] = weights
        return start, self.kernels.forward_window(start, rhs)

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
    # ----------------------------------------------------------------------------------------------
    def initial_state(self, inputs: list[PantographInputs] | None = None) -> StepperState:
        """Line in static equilibrium pressed by every pantograph's static uplift, pantographs at rest.

        ``inputs`` give the base poses at t = 0 (default: nominal); lift and base heave are taken to
        start from zero.

        The line's initial deflection solves ``K u_0 = sum_c b_c F_c`` so the run starts without the
        transient of a pantograph landing on an undeflected wire. The static uplift is shared equally by
        the pairs that touch the lowest wire over the panhead (one for the lumped strip, one per strip for
        a panhead with two strips); the dynamics settle the true shares within the first steps.
        """
        with self._one_thread():
            return self._initial_state(inputs)

    def _initial_state(self, inputs: list[PantographInputs] | None) -> StepperState:
        m = self.model
        n_p = len(m.pantographs)
        n_l = len(m.line_names)
        # the droppers slack in the static state start slack (they pull once stretched by their play)
        k_full = (m.k_struct + m.clamp_stiffness(taut=~self._has_play)).tocsc()
        x0 = m.pantograph_x_m(0)
        poses = [inp.pose() for inp in inputs] if inputs is not None else [_NO_POSE] * n_p
        q = [np.zeros(p.n_dof) for p in m.pantographs]
        zero = np.zeros(self.n)

        def touching(i: int, u: np.ndarray, lever: float) -> list[_Pair]:
            pairs = self._search(i, x0[i], u, q[i], lever, poses[i])
            if not pairs:
                raise self._no_crossing_error(i, x0[i], u, q[i], lever, poses[i], 0.0)
            low = min(p.gap_m for p in pairs)
            return [p for p in pairs if p.gap_m <= low + 1e-3]

        # the lever (base point to head reference) that puts the strips on the lowest wire; found by
        # iteration because the wire deflects under the uplift and a rotated base moves the head with it
        levers = np.zeros(n_p)
        shares: list[list[_Pair]] = []
        for i in range(n_p):
            first = touching(i, zero, 0.0)
            levers[i] = min(p.gap_m / p.normal[2] for p in first)
            shares.append(touching(i, zero, levers[i]))
        load = np.zeros(self.n)
        for i, pan in enumerate(m.pantographs):
            for p in shares[i]:
                dofs, w = m.contact_element_vector(p.element, p.s, p.normal)
                load[dofs] += w * pan.static_uplift_N / len(shares[i])
        u0 = spla.spsolve(k_full, load)
        pair_state: dict[tuple[int, int, int], tuple[bool, bool, float]] = {}
        for i, pan in enumerate(m.pantographs):
            alpha = m.scenario.pantographs[i].contact_stiffness_N_m
            f_share = pan.static_uplift_N / len(shares[i])
            for _ in range(5):
                found = touching(i, u0, levers[i])
                low = min(found, key=lambda p: p.gap_m)
                compliance = m.contact_local_compliance(low.element, low.s) + 1.0 / alpha
                # gap = wire - strip along the normal; move the head so that -gap = F * compliance
                change = (-low.gap_m - f_share * compliance) / low.normal[2]
                levers[i] -= change
                if abs(change) < 1e-12:
                    break
            for p in shares[i]:
                pair_state[(i, p.line, p.part)] = (True, False, f_share)
        head_ref = levers + np.array([p.base_height_m for p in m.pantographs])
        st = StepperState(
            step=0, u=u0, v=np.zeros(self.n), a=np.zeros(self.n),
            q=q, qd=[x.copy() for x in q], qdd=[x.copy() for x in q],
            slack=self._has_play.copy(),
            pairs=pair_state,
            stoppers=[np.zeros(p.n_stoppers, bool) for p in m.pantographs],
            in_contact=np.ones(n_p, bool), penetrating=np.zeros(n_p, bool),
            contact_force_N=np.array([p.static_uplift_N for p in m.pantographs]),
            gap_m=np.array([-p.static_uplift_N / len(sh) / s.contact_stiffness_N_m
                            for p, s, sh in zip(m.pantographs, m.scenario.pantographs, shares)]),
            contact_point_m=np.array([m.wire_point_m(sh[0].element, sh[0].s, u0) for sh in shares]),
            line_force_N=np.zeros((n_p, n_l)), line_height_m=np.full((n_p, n_l), np.nan),
            line_gap_m=np.full((n_p, n_l), np.nan), part_force_N=np.zeros((n_p, n_l, 2)),
            head_height_m=head_ref.copy(),
            head_reference_m=head_ref,
            ks_u=m.k_struct @ u0, ks_v=np.zeros(self.n), ks_a=np.zeros(self.n),
            counters={"active_set_iterations": 0, "dropper_retries": 0},
            poses=poses,
        )
        for i, sh in enumerate(shares):
            for p in sh:
                st.line_force_N[i, p.line] += st.contact_force_N[i] / len(sh)
                st.part_force_N[i, p.line, self._part_kind[i][p.part]] += st.contact_force_N[i] / len(sh)
                st.line_height_m[i, p.line] = m.wire_point_m(p.element, p.s, u0)[2]
                st.line_gap_m[i, p.line] = st.gap_m[i]
        return st

    def _head_frame(self, pan: int, x_p: float, lever: float,
                    pose: tuple[float, float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Head reference point in the static position and the pantograph frame's axes, in global axes.

        The base point follows the track (position and canted frame at ``x_p``); the base pose moves it
        by ``dx, dy`` in the track frame and rotates the pantograph about it by ``Rz(yaw) Ry(pitch)
        Rx(roll)``, which moves the head by the rotated lever and turns the panhead with it. A step asks for
        the same frame several times (search, contact vectors, the pose's shift): the last ones are
        remembered (read-only arrays).
        """
        key = (pan, x_p, lever, pose)
        hit = self._frame_cache.get(key)
        if hit is None:
            if len(self._frame_cache) > 8:
                self._frame_cache.clear()
            hit = self._frame_cache[key] = self._head_frame_of(pan, x_p, lever, pose)
        return hit

    def _head_frame_of(self, pan: int, x_p: float, lever: float,
                       pose: tuple[float, float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        base, frame = self._base(pan, x_p)
        dx, dy, roll, pitch, yaw = pose
        if pose == _NO_POSE:
            rot = frame
        else:
            cr, sr, cp, sp_, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                                       math.cos(yaw), math.sin(yaw))
            r_pose = np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                               [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                               [-sp_, cp * sr, cp * cr]])
            rot = frame @ r_pose
            base = base + frame[:, 0] * dx + frame[:, 1] * dy
        return base + rot[:, 2] * lever, rot

    def _base(self, pan: int, x_p: float) -> tuple[np.ndarray, np.ndarray]:
        """``Model.pantograph_base`` (read-only arrays), evaluated for a block of steps at once.

        On a curved track every base evaluates the alignment, a few hundred microseconds per call. The
        pantograph's nominal positions are known in advance (``t = n dt``), so the bases of the block of
        ``_BASE_BLOCK`` steps holding ``x_p`` are computed in one vectorised call and kept. Blocks start at
        multiples of ``_BASE_BLOCK``, so a position is always computed within the same block, whatever the
        order of the calls (a state restored from another run gives bit-identical numbers).
        """
        cache = self._base_cache[pan]
        hit = cache.get(x_p)
        if hit is not None:
            return hit
        m = self.model
        step = round((x_p - m.pantograph_position_m(pan, 0)) / (m.speed_m_s * m.dt)) if m.speed_m_s > 0 else -1
        if step < 0 or m.pantograph_position_m(pan, step) != x_p:
            return m.pantograph_base(pan, x_p)  # not a position of the time grid: one evaluation
        first = (step // _BASE_BLOCK) * _BASE_BLOCK
        steps = np.arange(first, first + _BASE_BLOCK)
        xs = m.pantograph_x_m(steps[:, None])[:, pan]  # the same numbers as pantograph_x_m(n)[pan]
        inside = (xs >= 0.0) & (xs <= m.track.length_m)
        if not inside[step - first]:
            return m.pantograph_base(pan, x_p)  # beyond the track: let the track report it
        points, frames = m.pantograph_bases(pan, xs[inside])
        cache.clear()
        cache.update(zip(xs[inside].tolist(), zip(points, frames)))
        return cache[x_p]

    def _head_nodes(self, pan: int, origin: np.ndarray, rot: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Global positions of the panhead's contact nodes displaced by ``q`` (m), (n_nodes, 3)."""
        p = self.model.pantographs[pan]
        d = p.node_dofs
        local = p.nodes_m + np.where(d >= 0, q[np.maximum(d, 0)], 0.0)
        return origin + local @ rot.T

    def _search(self, pan: int, x_p: float, u: np.ndarray, q: np.ndarray, lever: float,
                pose: tuple[float, float, float, float, float] = _NO_POSE) -> list[_Pair]:
        """Contact pairs of pantograph ``pan`` at ``x_p``: one per OCL and panhead part that cross in plan.

        Every contact-wire element near the panhead is tried against every panhead contact element
        (strips and horns); of the crossings of one wire with one part the nearest is kept (a crossing at
        a shared node is found by both elements).
        """
        m = self.model
        origin, rot = self._head_frame(pan, x_p, lever, pose)
        nodes = self._head_nodes(pan, origin, rot, q)
        cand = m.wire_index.candidates(nodes[:, :2].min(axis=0), nodes[:, :2].max(axis=0))
        if len(cand) == 0:
            return []
        d = m.wire_dofs[cand]
        ends = m.wire_static_m[cand] + np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
        lines = m.wire_line[cand]
        best: dict[tuple[int, int], _Pair] = {}
        elements, element_part = self._pan_elements[pan], self._pan_element_part[pan]
        head_a, head_b = nodes[elements[:, 0]], nodes[elements[:, 1]]
        for line in np.unique(lines) if len(self.model.line_names) > 1 else (0,):
            sel = np.flatnonzero(lines == line) if len(self.model.line_names) > 1 else slice(None)
            elems = cand[sel]
            res = self.kernels.nearest(ends[sel], head_a, head_b)
            hit = np.flatnonzero(res.found)
            if len(hit) == 0:
                continue
            # one pair per part: the panhead element whose crossing has the smallest gap (the first of
            # equal ones); parts in the order of their first element (a dict keeps insertion order)
            gaps = res.gap_m.tolist()
            chosen: dict[int, int] = {}
            for e in hit.tolist():
                kind = element_part[e]
                held = chosen.get(kind)
                if held is None or gaps[e] < gaps[held]:
                    chosen[kind] = e
            for kind, e in chosen.items():
                best[(int(line), kind)] = _Pair(
                    int(line), kind, int(elems[res.element[e]]), float(res.s[e]), e, float(res.r[e]),
                    res.normal[e], gaps[e])
        return list(best.values())

    def step(self, st: StepperState, inputs: list[PantographInputs]) -> StepperState:
        """Advance ``st`` by one time step in place and return it."""
        with self._one_thread():
            return self._step(st, inputs)

    def line_passes(self, st: StepperState, rhs: np.ndarray) -> None:
        """A step's passes over the whole line and nothing else, for timing (``catsim bench``).

        Both sweeps through the factor (``S u = rhs``) and the Newmark update of ``st``'s line arrays,
        which also forms the next predictor: what every exact step costs whatever happens at the
        pantographs. ``st`` is left a state of no physical meaning: its line arrays are updated (``st.u``
        solves ``S u = rhs``), its step and pantographs are not. The update overwrites the predictor a
        previous step formed for its state, so that state's next step forms it afresh.
        """
        k = self.kernels
        self._next_predictor = None
        with self._one_thread():
            u = k.backward(k.forward(rhs))
            st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a = k.update(
                u, rhs, self.model.mass, self.s_mass, self.s_stiff, _state_arrays(st), self._newmark,
                self.model.newmark.c5 != 0.0, self._predictor_coefficients)

    def _step(self, st: StepperState, inputs: list[PantographInputs]) -> StepperState:
        r_pred = self._line_predictor(st)
        prob = self._frozen_step_problem(st, inputs)
        sol = self._solve_step(prob, r_pred, st.slack.copy(), prob.in_contact, prob.penetrating, st.counters,
                               frozen=False)
        self._finish(st, prob, sol)
        return st

    # ----------------------------------------------------------------------------------------------
    def _line_predictor(self, st: StepperState) -> np.ndarray:
        """Newmark right-hand side of the line without nonlinear forces, ``r_n`` (N).

        The compiled update of the last step formed it already if ``st`` is the state it updated, with the
        same arrays, at the same step; any other state (a restored copy, replaced arrays) gets it afresh,
        with the same arithmetic. State arrays are changed by the stepper only: a caller who changes them
        in place between steps must assign new arrays instead.
        """
        ready, self._next_predictor = self._next_predictor, None  # used once: the step consumes the array
        if (ready is not None and ready[0] is st and ready[1] == st.step
                and all(x is y for x, y in zip(ready[2], _state_arrays(st))) and ready[4] == _sample(st)):
            return ready[3]
        # M (c0 u + c2 v + c3 a) + C (c1 u + c4 v + c5 a), C = a0 M + a1 K_s, with the coefficients merged
        return self.kernels.predictor(self.model.mass, st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a,
                                      self._predictor_coefficients)

    def _frozen_step_problem(self, st: StepperState, inputs: list[PantographInputs]) -> _StepProblem:
        """Pantograph predictors and the contact pairs of the coming step, frozen within it."""
        m = self.model
        nm = m.newmark
        n_next = st.step + 1
        x_next = m.pantograph_x_m(n_next)
        q_star = []
        for i, pan in enumerate(m.pantographs):
            inp = inputs[i]
            sc = m.scenario.pantographs[i]
            uplift = pan.static_uplift_N + sc.aero_lift_N(m.scenario.operation.speed_km_h) + inp.lift_N
            f = pan.force(uplift, inp.base_dz_m, inp.base_vz_m_s)
            mq = nm.c0 * st.q[i] + nm.c2 * st.qd[i] + nm.c3 * st.qdd[i]
            diag = self._pan_mass_diag[i]
            rhs = (f + (diag * mq if diag is not None else pan.mass_kg @ mq)
                   + self._pan_damping[i] @ (nm.c1 * st.q[i] + nm.c4 * st.qd[i] + nm.c5 * st.qdd[i]))
            q_star.append(self.pan_s_inv[i] @ rhs)

        contacts: list[_Contact] = []
        moved: list[float] = []
        for i, pan in enumerate(m.pantographs):
            lever = st.head_reference_m[i] - pan.base_height_m
            pose = inputs[i].pose()
            pairs = self._search(i, x_next[i], st.u, st.q[i], lever, pose)
            if not pairs:
                raise self._no_crossing_error(i, x_next[i], st.u, st.q[i], lever, pose, n_next * m.dt)
            rot = None
            for pair in pairs:
                key = (i, pair.line, pair.part)
                if pair.gap_m > _REACH_M and key not in st.pairs:
                    continue
                if rot is None:
                    origin, rot = self._head_frame(i, x_next[i], lever, pose)
                a = pan.point_operator(pair.pan_element, pair.r).T @ (rot.T @ pair.normal)
                nz = np.flatnonzero(a)
                b = a[nz] @ self._pan_s_inv_t[i][nz]  # S_p^-1 a
                dofs, w = m.contact_element_vector(pair.element, pair.s, pair.normal)
                start, z = self._forward_window(dofs, w)
                contacts.append(_Contact(i, key, pair, dofs, w, a, b, -pair.gap_m, start, z))
                shift = 0.0
                if pose != st.poses[i]:
                    # the base moved the panhead during the step: that motion is approach, so the previous
                    # penetration is taken with the panhead point where the previous pose had it
                    o_old, r_old = self._head_frame(i, x_next[i], lever, st.poses[i])
                    na, nb = pan.elements[pair.pan_element]
                    new = self._head_nodes(i, origin, rot, st.q[i])
                    old = self._head_nodes(i, o_old, r_old, st.q[i])
                    shift = float(pair.normal @ ((1 - pair.r) * (new[na] - old[na]) + pair.r * (new[nb] - old[nb])))
                moved.append(shift)

        dt = m.dt
        n_c = len(contacts)
        local = np.array([m.contact_local_compliance(c.element, c.s) for c in contacts])
        base = np.empty(n_c)
        rate_const = np.empty(n_c)
        for k, c in enumerate(contacts):
            i = c.pan
            base[k] = c.search_penetration_m + c.a @ (q_star[i] - st.q[i]) + c.weights @ st.u[c.dofs]
            # Penetration rate: the change over the step caused by the motion of the two bodies,
            # (x_r(n+1) - x_r(n)) / dt with x_r(n) taken at the new contact point (the wire kinked by the
            # previous force), so sliding along the discretised wire does not count as approach.
            previous = c.search_penetration_m - moved[k] - st.pairs.get(c.key, (False, False, 0.0))[2] * local[k]
            rate_const[k] = -previous / dt
        # pantograph compliances between the unknowns that act on a pantograph: contacts, then stoppers
        stop_pan = self._stop_pan
        n_st = len(stop_pan)
        # entry (k, l) = v_k . S_p^-1 v_l between unknowns on the same pantograph, 0 across pantographs
        vectors = [c.a for c in contacts] + self._stop_w
        responses = [c.b for c in contacts] + self._stop_b
        if len(m.pantographs) == 1:
            pan_c = np.array(vectors) @ np.array(responses).T if vectors else np.zeros((0, 0))
        else:
            owner = np.concatenate([np.array([c.pan for c in contacts], int), stop_pan])
            pan_c = np.zeros((n_c + n_st, n_c + n_st))
            for i in range(len(m.pantographs)):
                idx = np.flatnonzero(owner == i)
                if len(idx):
                    pan_c[np.ix_(idx, idx)] = (np.array([vectors[k] for k in idx])
                                               @ np.array([responses[k] for k in idx]).T)
        stop_star = np.array([w @ q_star[i] for w, i in zip(self._stop_w, stop_pan)])
        return _StepProblem(
            step=n_next,
            poses=[inp.pose() for inp in inputs],
            contacts=contacts,
            q_star=q_star,
            delta_base=base,
            rate_const=rate_const,
            local=local,
            pan_compliance=pan_c,
            alpha=np.array([m.scenario.pantographs[c.pan].contact_stiffness_N_m for c in contacts]),
            beta=np.array([m.scenario.pantographs[c.pan].contact_damping_Ns_m for c in contacts]),
            in_contact=np.array([st.pairs.get(c.key, (False,))[0] for c in contacts], bool),
            penetrating=np.array([st.pairs.get(c.key, (False, False))[1] for c in contacts], bool),
            stop_excess=stop_star - self._stop_limit if n_st else np.zeros(0),
            stop_k=self._stop_k,
            stop_engaged=np.concatenate(st.stoppers) if n_st else np.zeros(0, bool),
        )

    def _no_crossing_error(self, pan: int, x_p: float, u: np.ndarray, q: np.ndarray, lever: float, pose,
                           t_s: float) -> ContactSearchError:
        """Why no contact wire crosses pantograph ``pan``'s panhead: the line has ended, or a wire runs beside it.

        A wire within :data:`_WIRE_SEARCH_RADIUS_M` whose element spans the panhead's running position is a
        :class:`DewirementError` naming the wire's lateral offset from the panhead's centre (head frame) and the
        collector's half width (its contact elements' largest lateral reach); otherwise the pantograph has left
        the modelled lines. ``x_p`` is the nominal position: the message gives the real one (plus the base's
        running displacement ``pose[0]``).
        """
        m = self.model
        where = f"pantograph {pan + 1} at {x_p + pose[0]:.2f} m, t = {t_s:.4f} s"
        origin, rot = self._head_frame(pan, x_p, lever, pose)
        local_head = (self._head_nodes(pan, origin, rot, q) - origin) @ rot
        half_width = float(np.abs(local_head[:, 1]).max())
        reach = np.array([_WIRE_SEARCH_RADIUS_M, _WIRE_SEARCH_RADIUS_M])
        cand = m.wire_index.candidates(origin[:2] - reach, origin[:2] + reach)
        if cand.size:
            d = m.wire_dofs[cand]
            ends = m.wire_static_m[cand] + np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
            local = (ends - origin) @ rot  # (k, 2, 3): element ends in the head frame (x running, y lateral)
            xa, xb = local[:, 0, 0], local[:, 1, 0]
            spans = np.flatnonzero((np.minimum(xa, xb) <= 0.0) & (np.maximum(xa, xb) >= 0.0) & (xa != xb))
            if spans.size:
                w = -xa[spans] / (xb[spans] - xa[spans])
                y = (1 - w) * local[spans, 0, 1] + w * local[spans, 1, 1]
                k = int(np.argmin(np.abs(y)))
                line = m.line_names[int(m.wire_line[cand[spans[k]]])]
                return DewirementError(
                    f"{where}: the contact wire of OCL {line!r} is {y[k]:+.3f} m from the panhead's centre, beyond the "
                    f"end of its collector (half width {half_width:.3f} m): the panhead has lost the wire "
                    "(dewirement; stagger, wind or lateral motion beyond the working width)")
        return ContactSearchError(f"{where} has no contact wire over its panhead: it has left the modelled lines")

    def _solve_step(self, prob: _StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray,
                    pen: np.ndarray, counters: dict, *, frozen: bool) -> _StepSolution:
        """Solve ``S u = rhs + B nu`` with the contact, clamp and stopper laws.

        ``frozen=False``: exact, the active sets are iterated until consistent. ``frozen=True``: the given
        contact and clamp states are used as they are (one Newton iteration of the nonlinear mode); the
        returned states are the ones the solution implies, for the caller's check. Stoppers act on the
        pantographs alone and are always iterated to consistency.

        ``rhs`` is consumed: it becomes the solution's total right-hand side (``_StepSolution.rhs``), so
        that no line-sized copy is made.

        With the compiled kernels the method runs as one compiled call (``_compiled.solve_step``: the same
        steps in the same order, see :meth:`_solve_step_compiled`); this body is the numpy kernels' one.
        """
        if self.kernels.kind == "compiled":
            return self._solve_step_compiled(prob, rhs, slack, in_c, pen, counters, frozen=frozen)
        m = self.model
        dt = m.dt
        contacts = prob.contacts
        n_c = len(contacts)
        n_st = len(prob.stop_k)
        # y is the forward kernel's work array, changed in place below; every change is a window add,
        # whose original values are kept so that a retry starts again from exactly U^-T rhs
        y = self.kernels.forward(rhs)
        contact_windows = [(c.start, c.z) for c in contacts]
        delta_rhs = prob.delta_base - np.array([z @ y[start:start + len(z)] for start, z in contact_windows])
        g_cc = _gram(contact_windows)
        kept: list[tuple[int, np.ndarray]] = []

        def add(start: int, vec: np.ndarray) -> None:
            kept.append((start, y[start:start + len(vec)].copy()))
            y[start:start + len(vec)] += vec

        for _retry in range(len(slack) + 2):
            sl = np.flatnonzero(slack)
            n_sl = len(sl)
            # taut droppers that were slack in the static state pull by k (stretch - play): the play's
            # k * play is a known force against the clamp, added to the right-hand side like a slack one's
            short = np.flatnonzero(~slack & self._has_play) if self._any_play else _NONE
            delta_star = delta_rhs
            if len(short):
                for j in short:
                    add(int(self.clamp_start[j]), self._play_force[j] * self.clamp_z[j])
                delta_star = prob.delta_base - np.array([z @ y[start:start + len(z)] for start, z in contact_windows])
            clamp_windows = [(int(self.clamp_start[j]), self.clamp_z[j]) for j in sl]
            n_u = n_c + n_sl + n_st
            s0 = n_c + n_sl
            h = np.zeros((n_u, n_u))
            # the line's compliance between the unknowns, z_k . z_l; the clamps' among themselves is fixed
            h[:n_c, :n_c] = g_cc
            if n_sl:
                g_cj = _cross_gram(contact_windows, clamp_windows)
                h[:n_c, n_c:s0] = g_cj
                h[n_c:s0, :n_c] = g_cj.T
                h[n_c:s0, n_c:s0] = self._clamp_gram[sl][:, sl]
            # the pantograph compliance couples contacts (first n_c) and stoppers (last n_st), not clamps
            pc = prob.pan_compliance
            h[:n_c, :n_c] += pc[:n_c, :n_c]
            if n_st:
                h[s0:, s0:] += pc[n_c:, n_c:]
                h[:n_c, s0:] += pc[:n_c, n_c:]
                h[s0:, :n_c] += pc[n_c:, :n_c]
            h.flat[:n_c * (n_u + 1):n_u + 1] += prob.local  # the contacts' diagonal
            t_star = np.array([
                m.clamp_static_N[j] + m.clamp_stiffness_N_m[j] * (z @ y[start:start + len(z)])
                for j, (start, z) in zip(sl, clamp_windows)
            ])
            nu, delta, new_in, new_pen, _touch, engaged = _solve_laws(
                self.kernels, h, delta_star, prob.rate_const, prob.alpha, prob.beta, dt, t_star,
                m.clamp_stiffness_N_m[sl], prob.stop_excess, prob.stop_k, in_c, pen, prob.stop_engaged, counters,
                frozen=frozen)
            for (start, z), val in zip(contact_windows + clamp_windows, nu):
                add(start, val * z)
            u_new = self.kernels.backward(y)
            new_slack, changed = self.kernels.slack_clamps(u_new, self._clamp_law, slack)
            if frozen or not changed:
                total = rhs
                for k, c in enumerate(contacts):
                    total[c.dofs] += nu[k] * c.weights
                if n_sl:
                    mu = nu[n_c:n_c + n_sl]
                    # each node has one clamp: no index repeats, so fancy-index adds are exact
                    total[m.clamp_top[sl]] -= mu
                    total[m.clamp_messenger[sl]] += mu
                if len(short):
                    total[m.clamp_top[short]] -= self._play_force[short]
                    total[m.clamp_messenger[short]] += self._play_force[short]
                return _StepSolution(u_new, nu, delta, new_in, new_pen, slack, new_slack, total, engaged)
            for start, old in reversed(kept):
                y[start:start + len(old)] = old
            kept.clear()
            slack = new_slack
            in_c, pen = new_in, new_pen
            counters["dropper_retries"] = counters.get("dropper_retries", 0) + 1
        raise StepError(f"step {prob.step}: the set of slack droppers does not settle")

    def _solve_step_compiled(self, prob: _StepProblem, rhs: np.ndarray, slack: np.ndarray, in_c: np.ndarray,
                             pen: np.ndarray, counters: dict, *, frozen: bool) -> _StepSolution:
        """:meth:`_solve_step` as one call of ``_compiled.solve_step``: the contacts' windows and load
        vectors packed into arrays, the counters and failures passed back."""
        contacts = prob.contacts
        n_c = len(contacts)
        width = max((len(c.dofs) for c in contacts), default=1)
        zc = np.zeros((n_c, self.window))
        zc_start = np.empty(n_c, np.int64)
        zc_len = np.empty(n_c, np.int64)
        c_dofs = np.full((n_c, width), -1, np.int64)
        c_w = np.zeros((n_c, width))
        for k, c in enumerate(contacts):
            zc[k, :len(c.z)] = c.z
            zc_start[k], zc_len[k] = c.start, len(c.z)
            c_dofs[k, :len(c.dofs)] = c.dofs
            c_w[k, :len(c.dofs)] = c.weights
        if self._saved.shape[0] < n_c + len(self._zd_len):
            self._saved = np.empty((n_c + len(self._zd_len) + 4, self.window))
        m = self.model
        solved = self.kernels.solve_step(
            rhs, zc, zc_start, zc_len, c_dofs, c_w,
            self._zd, self._zd_start, self._zd_len, self._clamp_gram, m.clamp_top, m.clamp_messenger,
            m.clamp_static_N, m.clamp_stiffness_N_m, self._play_force, self._has_play, self._clamp_law[2],
            prob.delta_base, prob.rate_const, prob.alpha, prob.beta, prob.local, prob.pan_compliance,
            prob.stop_excess, prob.stop_k, prob.stop_engaged, in_c, pen, slack, m.dt, frozen, self._saved)
        u_new, nu, delta, new_in, new_pen, engaged, used, new_slack, its, touched, retries, status = solved
        counters["active_set_iterations"] = counters.get("active_set_iterations", 0) + its
        if touched:
            counters["touching_steps"] = counters.get("touching_steps", 0) + touched
        if retries:
            counters["dropper_retries"] = counters.get("dropper_retries", 0) + retries
        if status == -1:
            raise StepError(f"step {prob.step}: the set of slack droppers does not settle")
        _raise_for(status)
        return _StepSolution(u_new, nu, delta, new_in, new_pen, used, new_slack, rhs, engaged)

    def _finish(self, st: StepperState, prob: _StepProblem, sol: _StepSolution) -> None:
        """Newmark update of line and pantographs, and the step's outputs."""
        st.poses = list(prob.poses)
        m = self.model
        nm = m.newmark
        # K_s u_{n+1} from S u = rhs with S = s_k K_s + K_c + s_m M, with the clamps' K_c u taken out of
        # rhs first; K_s a only enters through c5 (zero for average acceleration), so it is carried only
        # when needed. The compiled update forms the next step's predictor in the same pass.
        track = nm.c5 != 0.0
        self.kernels.remove_clamp_forces(sol.rhs, sol.u, m.clamp_top, m.clamp_messenger, m.clamp_stiffness_N_m)
        st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a = self.kernels.update(
            sol.u, sol.rhs, m.mass, self.s_mass, self.s_stiff, (st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a),
            self._newmark, track, self._predictor_coefficients)
        st.slack = sol.slack

        n_p = len(m.pantographs)
        n_c = len(prob.contacts)
        # the pantographs' response to the step's forces, S_p^-1 (sum of force times load vector)
        response = [np.zeros(p.n_dof) for p in m.pantographs]
        st.contact_force_N = np.zeros(n_p)
        st.gap_m[:] = np.nan
        st.contact_point_m[:] = np.nan
        st.in_contact[:] = False
        st.penetrating[:] = False
        st.line_force_N[:] = 0.0
        st.part_force_N[:] = 0.0
        st.line_height_m[:] = np.nan
        st.line_gap_m[:] = np.nan
        best = [-math.inf] * n_p
        pairs: dict[tuple[int, int, int], tuple[bool, bool, float]] = {}
        for k, c in enumerate(prob.contacts):
            i, f = c.pan, float(sol.nu[k])
            response[i] += f * c.b
            pairs[c.key] = (bool(sol.in_contact[k]), bool(sol.penetrating[k]), f)
            st.contact_force_N[i] += f
            st.in_contact[i] |= bool(sol.in_contact[k])
            st.penetrating[i] |= bool(sol.penetrating[k])
            gap = -float(sol.delta[k])
            point = m.wire_point_m(c.element, c.s, sol.u) + f * prob.local[k] * c.normal
            line = c.pair.line
            st.line_force_N[i, line] += f
            st.part_force_N[i, line, self._part_kind[i][c.pair.part]] += f
            if not gap >= st.gap_m[i]:
                st.gap_m[i] = gap
            if not gap >= st.line_gap_m[i, line]:
                st.line_gap_m[i, line] = gap
                st.line_height_m[i, line] = point[2]
            # the reported contact point: the one with the largest force, else the nearest
            rank = f if f > 0.0 else -1e6 - gap
            if rank > best[i]:
                best[i] = rank
                st.contact_point_m[i] = point
        st.pairs = pairs
        offset = n_c + (len(sol.nu) - n_c - len(prob.stop_k))
        j = 0
        for i, pan in enumerate(m.pantographs):
            ns = pan.n_stoppers
            if ns:
                for k in range(ns):
                    response[i] += sol.nu[offset + j + k] * self._stop_b[j + k]
                st.stoppers[i] = sol.stop_engaged[j:j + ns].copy()
                j += ns
            q_new = prob.q_star[i] - response[i]
            dq = q_new - st.q[i]
            qdd_new = nm.acceleration(dq, st.qd[i], st.qdd[i])
            st.qd[i] = nm.velocity(dq, st.qd[i], st.qdd[i])
            st.qdd[i] = qdd_new
            st.q[i] = q_new
            st.head_height_m[i] = st.head_reference_m[i] + q_new[pan.head_dof]
        st.step = prob.step
        # the predictor the update formed belongs to exactly this state (these arrays at this step); the
        # arrays are held, so no other state can take their identities
        ready = self.kernels.next_predictor
        self._next_predictor = None if ready is None else (st, st.step, _state_arrays(st), ready, _sample(st))

    def clamp_tension_N(self, st: StepperState) -> np.ndarray:
        """Force in each dropper clamp (N); zero where slack."""
        return np.maximum(self._clamp_law_N(st.u), 0.0)

    def _clamp_law_N(self, u: np.ndarray) -> np.ndarray:
        """Tension of each dropper clamp at ``u`` as if taut (N): static force plus ``k (stretch - play)``;
        negative means slack."""
        messenger, top, offset, k = self._clamp_law
        return offset + k * (u[messenger] - u[top])


def _state_arrays(st: StepperState) -> tuple[np.ndarray, ...]:
    return st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a


def _sample(st: StepperState) -> tuple[float, float]:
    """Sums of every 97th displacement and velocity: a few microseconds that catch a state written over in
    place (say a saved state copied back into the same arrays), which the identity checks cannot see."""
    return float(st.u[::97].sum()), float(st.v[::97].sum())


def _solve_laws(kernels: LineKernels, h, delta_star, rate_const, alpha, beta, dt, t_star, kc, stop_excess, stop_k,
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
    _raise_for(status)
    return nu, delta, new_in, new_pen, touch, engaged


def _raise_for(status: int) -> None:
    """The :class:`StepError` of an unsuccessful :func:`catsim_core.solver.active_set.solve_laws` status."""
    if status == NOT_FINITE:
        raise StepError("the contact, dropper and stopper forces of the step are not finite (NaN or infinite "
                        "values): the run has diverged")
    if status != SETTLED:
        raise StepError("the contact, dropper and stopper states of the step do not settle")


@dataclass(slots=True)
class _StepProblem:
    """What a step freezes before it is solved: pantograph predictors, contact pairs, law data."""

    step: int
    poses: list[tuple[float, float, float, float, float]]
    contacts: list[_Contact]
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
class _StepSolution:
    u: np.ndarray
    nu: np.ndarray
    delta: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    slack: np.ndarray
    new_slack: np.ndarray
    rhs: np.ndarray  # S u = rhs, nonlinear forces included
    stop_engaged: np.ndarray


def _cross_gram(first: list[tuple[int, np.ndarray]], second: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """``G_kl = z_k . z_l`` between two lists of vectors given on windows ``(start, values)``."""
    g = np.zeros((len(first), len(second)))
    for i, (si, zi) in enumerate(first):
        for j, (sj, zj) in enumerate(second):
            lo = max(si, sj)
            hi = min(si + len(zi), sj + len(zj))
            if hi > lo:
                g[i, j] = zi[lo - si:hi - si] @ zj[lo - sj:hi - sj]
    return g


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

