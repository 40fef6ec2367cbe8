"""The pantographs' part of a step: Newmark predictors, responses to the contact and stopper forces, update.

Each pantograph is small (a few to a few hundred DOFs) and solved with the line's Newmark constants:
``S_p q_{n+1} = f_{n+1} + M (c0 q + c2 q' + c3 q'') + C (c1 q + c4 q' + c5 q'') - sum a_c lambda_c
- sum w_s mu_s`` with ``S_p = K + c1 C + c0 M`` factorised once. The contact forces couple them to the line
only through their load vectors ``a_c`` on the panhead.

A lumped chain (a few DOFs) keeps ``S_p^-1`` dense. A 3D frame (:mod:`catsim_core.pantograph.frame3d`) solves
its predictor with the banded Cholesky factor of ``S_p`` in reverse Cuthill-McKee order, whose band is a
fraction of the frame's own numbering's: in the step's loop, where the line's passes have pushed the
pantograph's matrices out of the cache, the dense inverse took longer to read than the factor, a fifth of its
size, takes to solve (README, "Speed"). The responses to the contact forces, ``S_p^-1 a`` for an ``a`` on at
most six DOFs, are sums of a few rows of ``S_p^-1``, which for a frame is made from the same factor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse.csgraph import reverse_cuthill_mckee

from catsim_core.pantograph.model import PantographModel
from catsim_core.solver.kernels import LineKernels
from catsim_core.solver.state import PantographInputs, State
from catsim_core.solver.system import System

_DENSE_PANTOGRAPH_DOFS = 16
"""Pantographs with more DOFs than this (3D frames) keep their damping matrix sparse and, with a diagonal mass,
their ``S_p`` banded (:class:`_BandedFrame`)."""


@dataclass(frozen=True)
class _BandedFrame:
    """A frame pantograph's ``S_p`` as a banded Cholesky factor in a numbering of small bandwidth.

    Attributes
    ----------
    order : ndarray (n,) int
        The factor's numbering: its row ``k`` is the pantograph's DOF ``order[k]``.
    position : ndarray (n,) int
        The inverse: DOF ``i`` is the factor's row ``position[i]``.
    factor : ndarray (kd + 1, n)
        Upper Cholesky factor in LAPACK band storage (Fortran order, as ``dpbtrs`` reads it).
    loads : ndarray (n, 4)
        ``uplift_load``, ``head_load``, ``base_z_load``, ``base_vz_load`` side by side: ``f(t) = loads @
        (F_up - F_0, F_0, z_b, z_b')``.
    mass : ndarray (n,)
        The frame's diagonal mass (kg, kg m^2).
    damping : scipy.sparse.csr_matrix (n, n)
        (N s/m, N m s/rad).
    """

    order: np.ndarray
    position: np.ndarray
    factor: np.ndarray
    loads: np.ndarray
    mass: np.ndarray
    damping: sp.csr_matrix

    @classmethod
    def of(cls, s_p: np.ndarray, model: PantographModel, mass: np.ndarray, damping: sp.csr_matrix) -> _BandedFrame:
        """The factor of ``s_p`` (n, n) in reverse Cuthill-McKee order, with ``model``'s loads, the diagonal
        ``mass`` (n,) and the sparse ``damping`` the right-hand side needs."""
        order = reverse_cuthill_mckee(sp.csr_matrix(s_p), symmetric_mode=True).astype(np.int64)
        permuted = s_p[np.ix_(order, order)]
        rows, cols = np.nonzero(permuted)
        kd = int(np.abs(rows - cols).max())
        band = np.zeros((kd + 1, len(order)))
        for k in range(kd + 1):  # upper storage: band[kd + i - j, j] = S[i, j] for i <= j
            band[kd - k, k:] = np.diagonal(permuted, k)
        return cls(order=order, position=np.argsort(order), factor=np.asfortranarray(sla.cholesky_banded(band)),
                   loads=np.stack([model.uplift_load, model.head_load, model.base_z_load, model.base_vz_load], axis=1),
                   mass=mass, damping=damping)

    def solve_ordered(self, rhs: np.ndarray) -> np.ndarray:
        """``S_p^-1 r`` for ``rhs = r[order]`` (consumed), in the pantograph's numbering, (n,) or (n, k)."""
        x, info = lapack.dpbtrs(self.factor, rhs, overwrite_b=1)
        assert info == 0, f"dpbtrs: argument {-info} illegal"
        return x[self.position]

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``S_p^-1 rhs``, (n,) or (n, k)."""
        return self.solve_ordered(np.array(rhs[self.order], float, order="F"))


class PantographOperators:
    """The fixed matrices of every pantograph's step and the stoppers of all of them in order.

    Parameters
    ----------
    system : System
    kernels : LineKernels
        With compiled kernels a frame's right-hand side is formed in one compiled pass
        (``_compiled.pantograph_rhs``, the numpy expression's numbers to rounding).

    Attributes
    ----------
    s_inv : list of ndarray (n_q, n_q)
        ``S_p^-1`` of each pantograph.
    s_inv_t : list of ndarray (n_q, n_q)
        Its transpose, contiguous: ``S_p^-1 a`` for a load vector on a few DOFs is a combination of its rows.
    stop_pan : ndarray (n_s,) int
        Owner of each stopper.
    stop_w : list of ndarray (n_q,)
        Each stopper's relative-displacement vector; ``stop_b`` its ``S_p^-1 w``.
    stop_limit_m, stop_k : ndarray (n_s,)
    """

    def __init__(self, system: System, kernels: LineKernels):
        nm = system.plan.newmark
        self.system = system
        self._rhs_kernel = self._dense_kernels = None
        if kernels.kind == "compiled":
            from catsim_core.solver import _compiled

            self._rhs_kernel = _compiled.pantograph_rhs
            self._dense_kernels = (_compiled.dense_pantograph_predictor, _compiled.pantograph_newmark)
        self._cm = np.array([nm.c0, nm.c2, nm.c3])
        self._cd = np.array([nm.c1, nm.c4, nm.c5])
        self._c = np.array([nm.c0, nm.c1, nm.c2, nm.c3, nm.c4, nm.c5])
        # per pantograph, what the compiled kernels of a small dense one take: loads side by side as a frame's,
        # the dense mass and damping (None for a frame)
        self._dense: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = []
        self._frames: list[_BandedFrame | None] = []
        self.s_inv: list[np.ndarray] = []
        self.s_inv_t: list[np.ndarray] = []
        self._mass_diag: list[np.ndarray | None] = []
        self._damping: list[np.ndarray | sp.csr_matrix] = []
        for ps in system.pantographs:
            p = ps.model
            sp_ = p.stiffness + nm.c1 * p.damping + nm.c0 * p.mass_kg
            # a 3D frame's mass is diagonal and its damping sparse: stored so
            diag = np.diag(p.mass_kg).copy()
            self._mass_diag.append(diag if np.array_equal(p.mass_kg, np.diag(diag)) else None)
            csr = sp.csr_matrix(p.damping) if p.n_dof > _DENSE_PANTOGRAPH_DOFS else None
            self._damping.append(p.damping if csr is None else csr)
            frame = (_BandedFrame.of(sp_, p, diag, csr) if csr is not None and self._mass_diag[-1] is not None
                     else None)
            self._frames.append(frame)
            # with a factor, the responses' rows come from it too: the same operator as the predictor's
            self.s_inv.append(np.linalg.inv(sp_) if frame is None else frame.solve(np.eye(p.n_dof)))
            self.s_inv_t.append(np.ascontiguousarray(self.s_inv[-1].T))
            self._dense.append(None if frame is not None else (
                np.stack([p.uplift_load, p.head_load, p.base_z_load, p.base_vz_load], axis=1),
                np.ascontiguousarray(p.mass_kg, float), np.ascontiguousarray(p.damping, float)))
        pans = [ps.model for ps in system.pantographs]
        self.stop_pan = np.concatenate([np.full(p.n_stoppers, i, int) for i, p in enumerate(pans)]).astype(int)
        self.stop_w = [p.stopper_w[j] for p in pans for j in range(p.n_stoppers)]
        self.stop_limit_m = np.concatenate([p.stopper_limit_m for p in pans]) if len(self.stop_pan) else np.zeros(0)
        self.stop_k = np.concatenate([p.stopper_stiffness_N_m for p in pans]) if len(self.stop_pan) else np.zeros(0)
        self.stop_b = [self.s_inv[i] @ w for w, i in zip(self.stop_w, self.stop_pan)]

    def predictors(self, state: State, inputs: list[PantographInputs]) -> list[np.ndarray]:
        """Each pantograph's ``q_{n+1}`` without contact and stopper forces, ``S_p^-1 (f + Newmark terms)``."""
        nm = self.system.plan.newmark
        q_star = []
        for i, ps in enumerate(self.system.pantographs):
            pan, inp = ps.model, inputs[i]
            frame = self._frames[i]
            if frame is not None:
                scale = np.array([ps.lift_N + inp.lift_N - pan.static_uplift_N, pan.static_uplift_N, inp.base_dz_m,
                                  inp.base_vz_m_s])
                rhs = self._frame_rhs(frame, scale, state.q[i], state.qd[i], state.qdd[i])
                q_star.append(frame.solve_ordered(rhs))
                continue
            dense = self._dense[i]
            if self._dense_kernels is not None and dense is not None:
                scale = np.array([ps.lift_N + inp.lift_N - pan.static_uplift_N, pan.static_uplift_N, inp.base_dz_m,
                                  inp.base_vz_m_s])
                q_star.append(self._dense_kernels[0](dense[0], scale, dense[1], dense[2], self.s_inv[i], state.q[i],
                                                     state.qd[i], state.qdd[i], self._cm, self._cd))
                continue
            f = pan.force(ps.lift_N + inp.lift_N, inp.base_dz_m, inp.base_vz_m_s)
            mq = nm.c0 * state.q[i] + nm.c2 * state.qd[i] + nm.c3 * state.qdd[i]
            diag = self._mass_diag[i]
            rhs = (f + (diag * mq if diag is not None else pan.mass_kg @ mq)
                   + self._damping[i] @ (nm.c1 * state.q[i] + nm.c4 * state.qd[i] + nm.c5 * state.qdd[i]))
            q_star.append(self.s_inv[i] @ rhs)
        return q_star

    def _frame_rhs(self, frame: _BandedFrame, scale: np.ndarray, q: np.ndarray, qd: np.ndarray,
                   qdd: np.ndarray) -> np.ndarray:
        """A frame's Newmark right-hand side in its factor's numbering, ``r[frame.order]`` with ``r = frame.loads
        @ scale + M (cm . (q, q', q'')) + C (cd . (q, q', q''))`` (N), (n,)."""
        cm, cd, mass, damping = self._cm, self._cd, frame.mass, frame.damping
        if self._rhs_kernel is not None:
            out = np.empty(len(q))
            self._rhs_kernel(frame.loads, scale, mass, damping.indptr, damping.indices, damping.data, q, qd, qdd,
                             cm, cd, frame.order, out)
            return out
        r = (frame.loads @ scale + mass * (cm[0] * q + cm[1] * qd + cm[2] * qdd)
             + damping @ (cd[0] * q + cd[1] * qd + cd[2] * qdd))
        return r[frame.order]

    def compliance(self, owners: list[int], vectors: list[np.ndarray], responses: list[np.ndarray]) -> np.ndarray:
        """``v_k . S_p^-1 v_l`` between unknowns on the same pantograph, 0 across pantographs.

        ``owners``, ``vectors``, ``responses``: each unknown's pantograph, load vector and ``S_p^-1`` times it
        (contacts, then stoppers).
        """
        n = len(vectors)
        if len(self.system.pantographs) == 1:
            return np.array(vectors) @ np.array(responses).T if vectors else np.zeros((0, 0))
        owner = np.asarray(owners, int)
        pan_c = np.zeros((n, n))
        for i in range(len(self.system.pantographs)):
            idx = np.flatnonzero(owner == i)
            if len(idx):
                pan_c[np.ix_(idx, idx)] = (np.array([vectors[k] for k in idx])
                                           @ np.array([responses[k] for k in idx]).T)
        return pan_c

    def update(self, state: State, q_star: list[np.ndarray], response: list[np.ndarray]) -> None:
        """Newmark update of every pantograph in ``state``: ``q_{n+1} = q_star - response``."""
        nm = self.system.plan.newmark
        for i in range(len(self.system.pantographs)):
            if self._dense_kernels is not None:
                state.q[i], state.qd[i], state.qdd[i] = self._dense_kernels[1](
                    q_star[i], response[i], state.q[i], state.qd[i], state.qdd[i], self._c)
                continue
            q_new = q_star[i] - response[i]
            dq = q_new - state.q[i]
            qdd_new = nm.acceleration(dq, state.qd[i], state.qdd[i])
            state.qd[i] = nm.velocity(dq, state.qd[i], state.qdd[i])
            state.qdd[i] = qdd_new
            state.q[i] = q_new
