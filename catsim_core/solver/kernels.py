"""The per-step passes over the whole line (Newmark predictor, banded triangular sweeps, Newmark update)
and the small per-step solvers that run with them (active-set laws, nearest contact pairs, clamp checks).

A linearized step touches every line DOF a handful of times: it forms the Newmark right-hand side, runs
one forward and one backward substitution with the banded Cholesky factor ``S = U^T U``, and updates
displacement, velocity and acceleration. Everything else in the step works on a few hundred DOFs near
the pantographs. These passes therefore set the speed of a run, and this module gives them two
implementations with the same interface:

``"numpy"``
    LAPACK ``dtbtrs`` for the sweeps and numpy expressions for the rest. Always available.
``"compiled"``
    numba kernels (``pip install catsim[fast]``): one fused loop each for the predictor and the update,
    and substitutions written as short dot products along rows of the factor, which the compiler
    vectorises. The backward sweep runs over a reversed copy of the factor, so that in both sweeps the
    values solved last enter the dot product last, from registers: the rest of the row's product does
    not wait for them, and the loop is not bound by the latency of one multiply-add chain. On the
    project's machine they take about 55 % of the time of the LAPACK sweeps (0.19 + 0.20 ms against
    0.35 + 0.36 ms for 29,336 DOF, half-bandwidth 20; ``catsim bench`` prints the figures of a whole run,
    and ``line_passes_s_per_step``, the time of these passes alone). The step's small problems are
    compiled too: :meth:`LineKernels.solve_step` runs a linearized step's whole solve (sweeps, window
    compliances, the active-set laws of :mod:`catsim_core.solver.active_set`, dropper re-solves) as one
    call, :meth:`LineKernels.nearest` the contact search's crossings, and the update forms the next step's
    predictor in its pass. As numpy calls on arrays of a few entries, the active-set solve alone took
    about 0.12 ms of a 1.2 ms step; compiled, 0.02 ms.

``solver.factor = "two_sided"`` (the default) sweeps the two-sided factor of
:class:`catsim_core.solver.twisted.TwistedCholesky` instead of ``U``: two chains from the ends towards a middle
block, interleaved in one compiled loop on one thread, or one per thread with ``solver.threads = 2``; its
windows (:meth:`LineKernels.window`) stop at the middle block. The one-sided sweeps above stay selectable
(``"one_sided"``), so that ``catsim bench`` times both in one run.

The two give the same results to rounding (the dot products are summed in another order), not bit for bit;
each is bit-reproducible on its own. ``solver.kernels = "auto"`` (the default) takes the compiled kernels
when numba is importable. Compiled code is cached on disk by numba (``cache=True``), so only the first run
on a machine pays the compilation, a few seconds.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from catsim_core.accelerators import compiled_available
from catsim_core.contact import NearestPairs, nearest_contact_pairs
from catsim_core.solver import active_set
from catsim_core.solver.banded import influence_length
from catsim_core.solver.twisted import TwistedCholesky

__all__ = ["FactorChoice", "LineKernels", "compiled_available", "resolve_kernels"]

KernelChoice = Literal["auto", "compiled", "numpy"]
FactorChoice = Literal["one_sided", "two_sided"]


def resolve_kernels(choice: KernelChoice) -> Literal["compiled", "numpy"]:
    """The implementation that ``solver.kernels = choice`` selects on this interpreter.

    Raises
    ------
    ValueError
        If ``"compiled"`` is asked for and numba is not installed.
    """
    if choice == "auto":
        return "compiled" if compiled_available() else "numpy"
    if choice == "compiled" and not compiled_available():
        raise ValueError("solver.kernels = 'compiled' needs numba, which is not installed: "
                         "pip install 'catsim[fast]', or use 'auto' or 'numpy'")
    return choice


class LineKernels:
    """The line-wide passes of a linearized step for one factorised effective matrix.

    Parameters
    ----------
    ab : ndarray (kd + 1, n)
        Upper band Cholesky factor ``U`` of ``S`` in LAPACK storage (``ab[kd + i - j, j] = U[i, j]``).
    kind : {"compiled", "numpy"}
        Implementation (see the module docstring and :func:`resolve_kernels`).
    factor : {"one_sided", "two_sided"}
        The sweeps' factor: ``U`` itself, or the two-sided factor ``F`` of
        :class:`catsim_core.solver.twisted.TwistedCholesky` built from ``matrix`` and ``U`` (one-sided
        below :meth:`TwistedCholesky.min_dofs`).
    threads : {1, 2}
        2: the two-sided factor's chains and the Newmark update on two threads (compiled kernels only).
    matrix : sparse matrix (n, n), optional
        ``S`` itself, needed for the two-sided factor.

    Attributes
    ----------
    n : int
        Number of DOFs.
    kd : int
        Half-bandwidth.
    kind : str
    layout : {"one_sided", "two_sided"}
        The factor in use.
    threads : int
    twisted : TwistedCholesky or None
        The two-sided factor, if in use.
    solve_laws : callable
        :func:`catsim_core.solver.active_set.solve_laws`, compiled with the compiled kernels.
    """

    def __init__(self, ab: np.ndarray, kind: Literal["compiled", "numpy"], factor: FactorChoice = "one_sided",
                 threads: int = 1, matrix: sp.spmatrix | None = None):
        self.kind = kind
        self.kd = ab.shape[0] - 1
        self.n = ab.shape[1]
        if factor == "two_sided" and self.n < TwistedCholesky.min_dofs(self.kd):
            factor, threads = "one_sided", 1  # too few DOFs for two chains and a middle block: one chain it is
        self.layout = factor
        self.threads = threads
        if threads not in (1, 2) or (threads == 2 and (factor != "two_sided" or kind != "compiled")):
            raise ValueError(f"threads = {threads}: 1, or 2 with the two-sided factor on the compiled kernels")
        self._ab = np.asfortranarray(ab)
        self.next_predictor: np.ndarray | None = None  # see update()
        # the step's law solver (:func:`catsim_core.solver.active_set.solve_laws`) in the same implementation
        self.solve_laws = active_set.solve_laws
        self.twisted: TwistedCholesky | None = None
        if factor == "two_sided":
            if matrix is None:
                raise ValueError("the two-sided factor is built from the matrix itself: pass matrix")
            self.twisted = TwistedCholesky(matrix, ab)
        if kind == "compiled":
            from catsim_core.solver import _compiled

            self._c = _compiled
            self.solve_laws = _compiled.solve_laws
            self._r = np.empty(self.n)
            self._fac: tuple = self.twisted.compiled_arrays(threads) if self.twisted is not None \
                else _one_sided_sweeps(ab)
            self._u = self._fac[-3] if self.twisted is not None else self._fac[-1]  # the solution's work array
            _warm_up(_compiled, self.twisted is not None)

    @property
    def factor(self) -> np.ndarray:
        """The factor ``U`` in LAPACK band storage, (kd + 1, n)."""
        return self._ab

    # ------------------------------------------------------------------------------------------------
    def forward(self, rhs: np.ndarray) -> np.ndarray:
        """``U^-T rhs`` (one-sided) or ``F^-1 rhs`` (two-sided) over the whole line, (n,); valid until the next
        call (it may be a work array)."""
        if self.kind == "numpy":
            if self.twisted is not None:
                return self.twisted.forward(rhs)
            return lapack.dtbtrs(self._ab, rhs[:, None], uplo="U", trans="T")[0][:, 0]
        if self.twisted is not None:
            return self._c.twisted_forward(self._fac, rhs)
        self._c.forward_sweep(self._fac[0], self._fac[1], rhs, self._fac[4])
        return self._fac[4][self.kd:]

    def forward_window(self, start: int, rhs: np.ndarray) -> np.ndarray:
        """``U^-T w`` of the one-sided factor on the window ``start : start + len(rhs)`` for a ``w`` that is
        zero before ``start``.

        Forward substitution needs nothing before the first non-zero, so the window's rows alone give the
        exact values inside it; the caller chooses the window long enough that what lies beyond is
        negligible.
        """
        stop = start + len(rhs)
        if self.kind == "numpy" or self.twisted is not None:
            return lapack.dtbtrs(self._ab[:, start:stop], rhs[:, None], uplo="U", trans="T")[0][:, 0]
        out = np.zeros(len(rhs) + self.kd)
        self._c.forward_sweep(self._fac[0][start:stop], self._fac[1][start:stop], rhs, out)
        return out[self.kd:]

    def window(self, dofs: np.ndarray, weights: np.ndarray, length: int) -> tuple[int, np.ndarray]:
        """The forward solve of a load with entries ``weights`` at ``dofs`` where it is not negligible:
        ``(start, z)``, ``z`` on ``start : start + len(z)``.

        One-sided: ``U^-T w`` on ``length`` rows from the load's first DOF (:meth:`forward_window`).
        Two-sided: ``F^-1 w``, which spreads from the load towards the middle block and stops there
        (:meth:`TwistedCholesky.window`); at most :meth:`window_capacity` long.
        """
        if len(dofs) == 0:  # a load on constrained DOFs only (an element held at both ends): no window
            return 0, np.zeros(0)
        if self.twisted is not None:
            return self.twisted.window(dofs, weights, length, self._fac if self.kind == "compiled" else None)
        start = int(dofs.min())
        stop = min(start + length, self.n)
        rhs = np.zeros(stop - start)
        rhs[dofs - start] = weights
        return start, self.forward_window(start, rhs)

    def window_capacity(self, length: int) -> int:
        """The longest window :meth:`window` gives for ``length``."""
        return length if self.twisted is None else self.twisted.window_capacity(length)

    def influence_length(self, dofs: np.ndarray, tol: float) -> int:
        """Rows from the first of ``dofs`` that hold every entry of the forward solve of a unit load at any of
        them above ``tol`` of its peak (in both directions the two-sided factor eliminates)."""
        if self.twisted is not None:
            return self.twisted.influence_length(self._ab, dofs, tol)
        return influence_length(self._ab, dofs, tol)

    def backward(self, y: np.ndarray) -> np.ndarray:
        """``U^-1 y`` (one-sided) or ``F^-T y`` (two-sided) over the whole line, (n,); valid until the next call
        (it may be a work array)."""
        if self.kind == "numpy":
            if self.twisted is not None:
                return self.twisted.backward(y)
            return lapack.dtbtrs(self._ab, y[:, None], uplo="U", trans="N")[0][:, 0]
        if self.twisted is not None:
            return self._c.twisted_backward(self._fac, y)
        self._c.backward_sweep(self._fac[2], self._fac[3], y, self._fac[5], self._u)
        return self._u

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``S^-1 rhs`` over the whole line: :meth:`forward` then :meth:`backward`, as one compiled call with
        the compiled kernels (as a step's solve is); valid until the next call (it may be a work array)."""
        if self.kind == "numpy":
            return self.backward(self.forward(rhs))
        return self._c.line_solve(self._fac, rhs)

    def solve_step(self, rhs: np.ndarray, *problem) -> tuple:
        """A whole linearized step's solve as one compiled call (compiled kernels only): ``_compiled.solve_step``
        with this factor's sweeps and work arrays; ``problem`` are its arguments after ``rhs``.

        Returns
        -------
        tuple
            The solution ``u`` (a work array, valid until the next call), then what ``_compiled.solve_step``
            returns.
        """
        out = self._c.solve_step(self._fac, rhs, *problem)
        return (self._u, *out)

    @property
    def compiled_factor(self) -> tuple:
        """The factor's arrays as the compiled sweeps and windows take them (compiled kernels only)."""
        return self._fac

    def nearest(self, ends: np.ndarray, strip_a: np.ndarray, strip_b: np.ndarray) -> NearestPairs:
        """:func:`catsim_core.contact.nearest_contact_pairs` of the wire elements ``ends[i, 0] -> ends[i, 1]``
        ((k, 2, 3), m) and the panhead elements ``strip_a -> strip_b`` ((m, 3), m)."""
        if self.kind == "numpy":
            return nearest_contact_pairs(ends[:, 0], ends[:, 1], strip_a, strip_b)
        m = len(strip_a)
        found, element = np.empty(m, bool), np.empty(m, np.int64)
        s, r, normal, gap = np.zeros(m), np.zeros(m), np.zeros((m, 3)), np.zeros(m)
        self._c.nearest_pairs(ends, strip_a, strip_b, found, element, s, r, normal, gap)
        return NearestPairs(found, element, s, r, normal, gap)

    def slack_clamps(self, u: np.ndarray, law: tuple[np.ndarray, ...], slack: np.ndarray
                     ) -> tuple[np.ndarray, bool]:
        """Which dropper clamps the displacement ``u`` leaves slack, and whether that differs from ``slack``.

        ``law = (messenger, top, offset_N, k_N_m)``: a clamp between the DOFs ``messenger`` and ``top`` is
        slack where its tension ``offset + k (u[messenger] - u[top])`` would be negative.
        """
        messenger, top, offset, k = law
        if self.kind == "compiled":
            out = np.empty(len(offset), bool)
            changed = self._c.slack_clamps(u, messenger, top, offset, k, slack, out)
            return out, bool(changed)
        out = offset + k * (u[messenger] - u[top]) < 0.0
        return out, not np.array_equal(out, slack)

    # ------------------------------------------------------------------------------------------------
    def predictor(self, mass: np.ndarray, u: np.ndarray, v: np.ndarray, a: np.ndarray, ks_u: np.ndarray,
                  ks_v: np.ndarray, ks_a: np.ndarray, coefficients: tuple[float, ...],
                  out: np.ndarray | None = None) -> np.ndarray:
        """Newmark right-hand side ``mass (cu u + cv v + ca a) + ku K_s u + kv K_s v + ka K_s a`` (N), (n,).

        ``coefficients = (cu, cv, ca, ku, kv, ka)``: the Newmark constants merged with the Rayleigh
        coefficients by the stepper. The compiled kernel writes into ``out`` (default: a work array, valid
        until the next call); the numpy one returns a new array.
        """
        cu, cv, ca, ku, kv, ka = coefficients
        if self.kind == "compiled":
            r = self._r if out is None else out
            self._c.predictor(mass, u, v, a, ks_u, ks_v, ks_a, cu, cv, ca, ku, kv, ka, r)
            return r
        r = cu * u
        r += cv * v
        r += ca * a
        r *= mass
        r += ku * ks_u
        r += kv * ks_v
        if ka != 0.0:
            r += ka * ks_a
        return r

    def remove_clamp_forces(self, rhs: np.ndarray, u: np.ndarray, top: np.ndarray, messenger: np.ndarray,
                            k: np.ndarray) -> None:
        """``rhs -= K_c u`` in place for the dropper clamps' springs ``k`` between ``top`` and ``messenger``.

        ``S = s_stiff K_s + K_c + s_mass M`` (the ties' springs in ``K_s``: the solved right-hand side leaves
        their forces out, ``condensation.LineCondensation._total_rhs``): with the clamps' forces taken out of
        it, :meth:`update` gets ``K_s u_{n+1} = (rhs - s_mass M u_{n+1}) / s_stiff`` exactly.
        Each node has one clamp, so no DOF repeats.
        """
        if self.kind == "compiled":
            self._c.remove_clamp_forces(rhs, u, top, messenger, k)
            return
        f = k * (u[top] - u[messenger])
        rhs[top] -= f
        rhs[messenger] += f

    def update(self, u_new: np.ndarray, rhs: np.ndarray, mass: np.ndarray, s_mass: float, s_stiff: float,
               state: tuple[np.ndarray, ...], newmark: tuple[float, ...], track_ks_a: bool,
               predictor: tuple[float, ...] | None = None, out: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """Newmark update of ``u, v, a`` and of ``K_s u, K_s v, K_s a`` after a solved step.

        ``K_s u_{n+1} = (rhs - s_mass M u_{n+1}) / s_stiff``: ``rhs`` is the step's right-hand side without
        the clamps' forces (:meth:`remove_clamp_forces`).

        Parameters
        ----------
        u_new : ndarray (n,)
            Solution of ``S u_{n+1} = rhs``.
        state : tuple of ndarray (n,)
            ``(u, v, a, ks_u, ks_v, ks_a)`` at step n. The compiled kernel overwrites these arrays with
            the new values (in place, one pass); the numpy one leaves them alone.
        newmark : tuple of float
            ``(c0, c1, c2, c3, c4, c5)``.
        track_ks_a : bool
            Whether ``K_s a`` is needed (it only enters through ``c5``, zero for average acceleration);
            the compiled kernel decides from ``c5`` itself.
        predictor : tuple of float, optional
            The coefficients of :meth:`predictor`: with them the compiled kernels form the next step's
            predictor in the same pass when ``c5 = 0`` (into the array :meth:`predictor` returns; then
            ``next_predictor`` is that array, else None), which saves the predictor's own pass. The predictor
            formed so has the same bits as :meth:`predictor` gives for the new state.
        out : ndarray (n,), optional
            Where that predictor goes (default: the work array of :meth:`predictor`); it may be ``rhs``
            itself (each entry is read before it is written).

        Returns
        -------
        tuple of ndarray (n,)
            ``(u, v, a, ks_u, ks_v, ks_a)`` at step n + 1.
        """
        u, v, a, ks_u, ks_v, ks_a = state
        c0, c1, c2, c3, c4, c5 = newmark
        self.next_predictor = None
        if self.kind == "compiled":
            if predictor is not None and c5 == 0.0:
                cu, cv, ca, ku, kv, _ka = predictor
                r = self._r if out is None else out
                fused = self._c.newmark_update_predict_threaded if self.threads == 2 else self._c.newmark_update_predict
                fused(u_new, rhs, mass, s_mass, 1.0 / s_stiff, u, v, a, ks_u, ks_v, c0, c1, c2, c3, c4, cu, cv, ca, ku, kv, r)
                self.next_predictor = r
            else:
                self._c.newmark_update(u_new, rhs, mass, s_mass, 1.0 / s_stiff, u, v, a, ks_u, ks_v, ks_a,
                                       c0, c1, c2, c3, c4, c5)
            return state
        du = u_new - u
        a_new = c0 * du - c2 * v - c3 * a
        v_new = c1 * du - c4 * v - c5 * a
        k_new = (s_mass * mass) * u_new
        np.subtract(rhs, k_new, out=k_new)
        k_new /= s_stiff
        dk = k_new - ks_u
        ka_new = c0 * dk - c2 * ks_v - c3 * ks_a if track_ks_a else ks_a
        kv_new = c1 * dk - c4 * ks_v - c5 * ks_a
        return u_new.copy(), v_new, a_new, k_new, kv_new, ka_new


def _one_sided_sweeps(ab: np.ndarray) -> tuple:
    """The compiled sweeps' rows of the one-sided factor ``U`` (band ``ab``) and their work arrays:
    ``(col, col_dinv, row_rev, row_dinv_rev, fwd, bwd, u)``, as ``_compiled.line_forward`` reads them."""
    kd, n = ab.shape[0] - 1, ab.shape[1]
    band = np.array(ab, order="C")
    # entries of the band storage outside the matrix are not referenced by LAPACK: make them zero
    for k in range(kd):
        band[k, : kd - k] = 0.0
    diag = band[kd].copy()
    # forward sweep, row j of U^T: the column j of U above the diagonal, U[j - kd + m, j], m = 0..kd-1
    col = np.ascontiguousarray(band[:kd].T)
    # backward sweep over reversed DOFs q = n - 1 - i: row q holds U[i, i + kd - m], m = 0..kd-1
    # (the superdiagonal k = kd - m of row i, which is band[kd - k, i + k])
    row = np.zeros((n, kd))
    for k in range(1, kd + 1):
        row[: n - k, kd - k] = band[kd - k, k:]
    # work arrays reused every step: a fresh 0.2 MB array per pass costs more in page faults than
    # the pass itself; the first kd entries stay zero (the padding the sweeps read)
    return (col, 1.0 / diag, np.ascontiguousarray(row[::-1]), np.ascontiguousarray(1.0 / diag[::-1]),
            np.zeros(n + kd), np.zeros(n + kd), np.empty(n))


def _warm_up(compiled, two_sided: bool) -> None:
    """Compile (or load from numba's cache) every kernel for the argument types of a run, on tiny arrays.

    numba compiles a kernel on its first call; done here, the cost falls into the model's set-up instead of
    its first time step: 5-8 s the first time on a machine (most of it the active-set solver), then about
    0.4 s to load them from the per-user cache (see :mod:`catsim_core.solver.kernel_cache`).
    """
    z = np.zeros(2)
    rows = np.zeros((2, 1))
    compiled.forward_sweep(rows, np.ones(2), z, np.zeros(3))
    compiled.backward_sweep(rows, np.ones(2), z, np.zeros(3), np.zeros(2))
    idx, no = np.zeros(1, np.int64), np.zeros(1, bool)
    compiled.slack_clamps(z, idx, idx, z[:1], z[:1], no, no.copy())
    e3 = np.zeros((1, 3))
    compiled.nearest_pairs(np.zeros((1, 2, 3)), e3, e3, no.copy(), idx.copy(), z[:1].copy(), z[:1].copy(), e3.copy(),
                           z[:1].copy())
    frozen_frame = np.eye(3)
    frozen_frame.flags.writeable = False  # PanheadKinematics caches its frames read-only: another numba type
    for frame in (np.eye(3), frozen_frame):
        compiled.head_nodes(np.zeros(3), frame, np.zeros((2, 3)), np.full((2, 3), -1, np.int64), z)
    compiled.panhead_pairs(np.zeros((2, 3)), np.zeros(4), np.array([[0, 1]]), idx, idx, np.zeros((1, 2)),
                           np.zeros((1, 2)), np.zeros((1, 2, 3)), np.full((1, 2, 3), -1, np.int64), idx, z,
                           np.zeros((0, 2)), False)
    compiled.remove_clamp_forces(z.copy(), z, idx, idx, z[:1])
    compiled.pantograph_rhs(np.zeros((2, 4)), np.zeros(4), z, np.zeros(3, np.int32), np.zeros(0, np.int32), z[:0], z, z,
                            z, np.zeros(3), np.zeros(3), np.arange(2, dtype=np.int64), np.zeros(2))
    compiled.newmark_update_predict(z, z, z, 0.0, 1.0, *(np.zeros(2) for _ in range(5)), *(0.0,) * 10, np.zeros(2))
    m2 = np.eye(2)
    compiled.dense_pantograph_predictor(np.zeros((2, 4)), np.zeros(4), m2, m2, m2, z, z, z, np.zeros(3), np.zeros(3))
    compiled.pantograph_newmark(z, z, z, z, z, np.zeros(6))
    i1, f1, b1 = np.zeros(1, np.int64), np.ones(1), np.zeros(1, bool)
    fac = (rows, np.ones(2), rows, np.ones(2), np.zeros(3), np.zeros(3), np.zeros(2))
    rhs = np.zeros(2)
    if two_sided:  # the two-sided factor of a small SPD matrix, for its sweeps' argument types
        s = sp.diags([np.full(13, -1.0), np.full(14, 4.0), np.full(13, -1.0)], [-1, 0, 1], format="csr")
        band = np.zeros((2, 14), order="F")
        band[0, 1:], band[1] = -1.0, 4.0
        fac = TwistedCholesky(s, lapack.dpbtrf(band, lower=0)[0]).compiled_arrays(1)
        compiled.twisted_backward(fac, compiled.twisted_forward(fac, np.ones(14)).copy())
        compiled.twisted_window(fac, np.array([0, 1]), np.ones(2), 4)
        compiled.newmark_update_predict_threaded(z, z, z, 0.0, 1.0, *(np.zeros(2) for _ in range(5)), *(0.0,) * 10,
                                                 np.zeros(2))
        rhs = np.zeros(14)
    compiled.line_solve(fac, rhs)
    compiled.solve_step(fac, rhs,
                        np.ones((1, 2)), i1, i1 + 2, i1.reshape(1, 1), f1.reshape(1, 1),
                        np.ones((1, 2)), i1, i1 + 2, 0.5 * f1.reshape(1, 1), i1, i1 + 1, f1, f1, 0.0 * f1, b1, f1,
                        np.ones((2, 2)), np.zeros(2, np.int64), np.ones(2, np.int64), 0.5 * f1.reshape(1, 1),
                        0.1 * f1.reshape(1, 1), -f1,
                        0.0 * f1, 0.0 * f1, f1, 0.0 * f1, f1, np.eye(2), 0.0 * f1, f1, b1, b1, b1, b1, 1.0, False,
                        np.zeros((4, 2)))
    compiled.predictor(z, z, z, z, z, z, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(2))
    # the wire points (LineSystem.compiled_points), with and without the cubic, on one element
    cubic = (np.full((1, 12), -1, np.int64), np.ones((1, 3)), np.ones(1), np.zeros((1, 2, 3)))
    for with_cubic in (True, False):
        compiled.cubic_offset(*cubic, 0, 0.5, z, with_cubic)
        compiled.sliding_offset(np.full((1, 3, 2, 3), -1, np.int64), np.zeros((1, 3, 2, 3)), np.ones((1, 3)), *cubic,
                                0, 0.5, z, with_cubic)
        compiled.wire_point(np.full((1, 2, 3), -1, np.int64), np.zeros((1, 2, 3)), *cubic, 0, 0.5, z, with_cubic)
    compiled.cubic_unit_load(*cubic[:3], 0, 0.5, np.ones(3))
    if two_sided:  # a contact pair's vectors in two calls (PairVectors, the two-sided factor only), on the small
        # factor above (every DOF inside it)
        every_dof = np.arange(12, dtype=np.int64).reshape(1, 12)
        compiled.cubic_load_window(every_dof, *cubic[1:3], 0, 0.5, np.ones(3), fac, 4)
        compiled.pantograph_point_response(np.zeros((2, 3), np.int64), np.array([[0, 1]], np.int64), np.eye(1), 0,
                                           0.5, np.ones(3))
    compiled.support_uplift_and_dropper_force(z, idx, idx, idx, z[:1], z[:1])
    compiled.newmark_update(z, z, z, 0.0, 1.0, *(np.zeros(2) for _ in range(6)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    one, yes = np.ones(1), np.ones(1, bool)
    compiled.solve_laws(0.5 * np.eye(3), one, one, one, one, 1.0, one, one, one, one, yes, yes, yes, False)
