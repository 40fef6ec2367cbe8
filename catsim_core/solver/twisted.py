"""Two-sided ("twisted", burn-at-both-ends) banded Cholesky factorisation of the effective matrix.

The one-sided factor ``S = U^T U`` eliminates the DOFs from the first to the last, so each substitution is
one chain of n dependent rows. The twisted factor eliminates from both ends towards a middle block
``M = [m, m + kd)`` of ``kd`` DOFs (the half-bandwidth), which separates the top ``T = [0, m)`` from the
bottom ``B = [m + kd, n)``: ``S_TB = 0``. With rows ordered ``T, M, B``::

        | L_T   0    0  |                                    S_TT = L_T L_T^T      (top down)
    F = | X_T  L_M  X_B |       S = F F^T,                   S_BB = U_B U_B^T      (bottom up)
        |  0    0   U_B |                                    X_T = S_MT L_T^-T,  X_B = S_MB U_B^-T
                                                              L_M L_M^T = S_MM - X_T X_T^T - X_B X_B^T

``L_T`` is lower and ``U_B`` upper triangular: ``L_T^T`` is the first m rows of the one-sided factor ``U``
of ``S`` (a leading block of a Cholesky factor depends only on the leading block of the matrix), and
``U_B = J V_BB^T J`` with ``V`` the one-sided factor of the reversed matrix ``J S J`` (``J`` reverses the
DOFs). ``X_T`` and ``X_B`` are the rows of ``U`` and ``V`` that couple the last kd DOFs of each side to the
middle, and ``L_M`` is the dense (kd, kd) Cholesky factor of the middle's Schur complement.

A solve ``S u = r`` is then ``F y = r`` and ``F^T u = y``:

1. ``y_T = L_T^-1 r_T`` (top down) and ``y_B = U_B^-1 r_B`` (bottom up): two independent chains;
2. ``y_M = L_M^-1 (r_M - X_T y_T - X_B y_B)``, a (kd, kd) triangular solve;
3. ``u_M = L_M^-T y_M``;
4. ``u_T = L_T^-T (y_T - X_T^T u_M)`` (from the middle up) and ``u_B = U_B^-T (y_B - X_B^T u_M)`` (from the
   middle down): two independent chains again.

The condensation's compliances are exact with this factor as with the one-sided one:
``w_k^T S^-1 w_l = (F^-1 w_k)^T (F^-1 w_l) = z_k . z_l``. The window ``z = F^-1 w`` of a load is what the
forward solve makes non-zero: a load in the top half spreads down the top chain towards the middle (and is
exactly zero above its first DOF and in the whole bottom part), a load in the bottom half up the bottom chain,
and a load that reaches the middle block, or whose chain reaches it, fills the middle block and stops there.
:meth:`TwistedCholesky.window` computes exactly that part (the chain's tail beyond ``length`` rows from the
load is dropped, as the one-sided windows drop theirs).

This module holds the factor and a reference implementation of its solves and windows on LAPACK
(``dtbtrs`` on the chains' band slices); the compiled kernels (``_compiled.twisted_forward`` and
``twisted_backward``) read the arrays of :meth:`TwistedCholesky.compiled_arrays` and are tested against it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack, solve_triangular

from catsim_core.solver.banded import influence_length

__all__ = ["TwistedCholesky", "reversed_band"]


def reversed_band(ab: np.ndarray) -> np.ndarray:
    """Upper band storage of ``J A J`` (DOFs reversed) from the upper band storage ``ab`` (kd + 1, n) of A."""
    kd = ab.shape[0] - 1
    out = np.zeros_like(ab, order="F")
    # (J A J)[j - d, j] = A[n - 1 - j + d, n - 1 - j] = A[n - 1 - j, n - 1 - j + d] = ab[kd - d, n - 1 - j + d]
    for d in range(kd + 1):
        out[kd - d, d:] = ab[kd - d, d:][::-1]
    return out


def _chain_rows(ab: np.ndarray, rows: int, kw: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first ``rows`` rows of a one-sided factor ``U`` (LAPACK band ``ab``) as chain rows ``kw`` wide.

    Returns ``col`` (rows, kw), the coefficients of ``x[i - kw .. i - 1]`` in row i of ``U^T`` (forward:
    ``U[i - kd + k, i]`` at ``kw - kd + k``), ``row`` (rows, kw), those of ``x[i + kw .. i + 1]`` in row i of
    ``U`` (backward: ``U[i, i + kd - k]`` at ``kw - kd + k``), both scaled by ``1 / U[i, i]``, and that
    reciprocal ``d`` (rows,).
    """
    kd = ab.shape[0] - 1
    band = np.array(ab, order="C")
    for k in range(kd):
        band[k, :kd - k] = 0.0  # outside the matrix, not referenced by LAPACK
    d = 1.0 / band[kd, :rows]
    col = np.zeros((rows, kw))
    row = np.zeros((rows, kw))
    col[:, kw - kd:] = band[:kd, :rows].T
    for k in range(kd):
        row[:, kw - kd + k] = band[k, kd - k:kd - k + rows]
    return col * d[:, None], row * d[:, None], d


def _band(matrix: sp.spmatrix, kd: int) -> np.ndarray:
    """LAPACK upper band storage (kd + 1, n) of a symmetric sparse matrix."""
    a = sp.triu(sp.csr_matrix(matrix)).tocoo()
    ab = np.zeros((kd + 1, matrix.shape[0]), order="F")
    np.add.at(ab, (kd + a.row - a.col, a.col), a.data)
    return ab


def window_extent(lo: int, hi: int, length: int, m: int, kd: int) -> tuple[int, int, int, int, bool]:
    """Where the window of a load on DOFs ``lo..hi`` (inclusive) lives, for a factor with its middle block at
    ``m .. m + kd`` (plain Python, also compiled for the compiled window).

    Returns
    -------
    start, stop : int
        The window ``[start, stop)``.
    top_stop : int
        The top chain runs over ``[lo, top_stop)`` (empty if the load has no top DOF).
    bottom_start : int
        The bottom chain runs over ``[bottom_start, hi]`` (empty if the load has no bottom DOF).
    middle : bool
        Whether the middle block is part of the window.
    """
    b0 = m + kd
    top_stop = (m if hi >= m else min(lo + length, m)) if lo < m else lo
    bottom_start = (b0 if lo < b0 else max(hi + 1 - length, b0)) if hi >= b0 else hi + 1
    middle = (lo < m and top_stop == m) or (hi >= b0 and bottom_start == b0) or (lo < b0 and hi >= m)
    start = lo if lo < m else (m if middle else bottom_start)
    stop = hi + 1 if hi >= b0 else (b0 if middle else top_stop)
    return start, stop, top_stop, bottom_start, middle


class TwistedCholesky:
    """Twisted factor ``S = F F^T`` of an SPD banded matrix (module docstring).

    Parameters
    ----------
    matrix : sparse matrix (n, n)
        Symmetric positive definite, half-bandwidth ``kd``.
    upper : ndarray (kd + 1, n)
        Its one-sided upper band Cholesky factor ``U`` (LAPACK storage), whose first rows are the top chain.

    Attributes
    ----------
    n, kd : int
    m : int
        First DOF of the middle block ``[m, m + kd)``; the top chain has ``m`` rows, the bottom one
        ``n - m - kd``, the same or one fewer.
    upper : ndarray (kd + 1, m + kd)
        ``U``'s columns up to the end of the middle block: rows ``< m`` are ``L_T^T`` and ``X_T^T``.
    reverse : ndarray (kd + 1, n - m)
        The one-sided factor ``V`` of ``J S J`` up to the middle block: rows ``< n - m - kd`` are the bottom
        chain and ``X_B``.
    x_top, x_bottom : ndarray (kd, kd)
        ``X_T[a, c]`` couples middle DOF ``m + a`` to top DOF ``m - kd + c``, ``X_B[a, c]`` to bottom DOF
        ``m + kd + c``.
    middle : ndarray (kd, kd)
        ``L_M``, lower triangular.
    reverse_full : ndarray (kd + 1, n)
        ``V`` over the whole line (kept for the influence length of bottom-up windows, see
        :meth:`influence_length`).
    """

    def __init__(self, matrix: sp.spmatrix, upper: np.ndarray):
        kd, n = upper.shape[0] - 1, upper.shape[1]
        if n < self.min_dofs(kd):
            raise ValueError(f"a two-sided factor of half-bandwidth {kd} needs at least {self.min_dofs(kd)} DOFs, not {n}")
        self.n, self.kd = n, kd
        m = (n - kd + 1) // 2
        self.m = m
        rev, info = lapack.dpbtrf(reversed_band(_band(matrix, kd)), lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrf of the reversed matrix: info {info}")
        self.reverse_full = np.asfortranarray(rev)
        # views, not copies: a column slice of a Fortran-ordered band is Fortran-contiguous
        self.upper = np.asfortranarray(upper)[:, :m + kd]
        self.reverse = self.reverse_full[:, :n - m]
        nb = n - m - kd
        x_top = np.zeros((kd, kd))
        x_bottom = np.zeros((kd, kd))
        for a in range(kd):
            for c in range(kd):
                # U[i, j] = upper[kd + i - j, j] for 0 <= j - i <= kd
                i, j = m - kd + c, m + a
                if i >= 0 and j - i <= kd:
                    x_top[a, c] = self.upper[kd + i - j, j]
                # W[m + a, m + kd + c] = V[nb - 1 - c, nb + kd - 1 - a] (V's index p = n - 1 - DOF)
                p, q = nb - 1 - c, nb + kd - 1 - a
                if q - p <= kd:
                    x_bottom[a, c] = self.reverse[kd + p - q, q]
        self.x_top, self.x_bottom = x_top, x_bottom
        s_mm = sp.csr_matrix(matrix)[m:m + kd, m:m + kd].toarray()
        self.middle = np.linalg.cholesky(s_mm - x_top @ x_top.T - x_bottom @ x_bottom.T)

    @staticmethod
    def min_dofs(kd: int) -> int:
        """The fewest DOFs a two-sided factor of half-bandwidth ``kd`` takes: two chains and the middle."""
        return 3 * max(kd, 4) + 2

    @property
    def nbytes(self) -> int:
        """Memory of the factor the solves read (bytes)."""
        return self.upper.nbytes + self.reverse.nbytes + 3 * self.middle.nbytes

    # ------------------------------------------------------------------------------------------ reference
    def forward(self, rhs: np.ndarray) -> np.ndarray:
        """``y = F^-1 rhs``, (n,), on LAPACK."""
        m, kd, nb = self.m, self.kd, self.n - self.m - self.kd
        y = np.empty(self.n)
        y[:m] = lapack.dtbtrs(self.upper[:, :m], rhs[:m, None], uplo="U", trans="T")[0][:, 0]
        y[m + kd:] = lapack.dtbtrs(self.reverse[:, :nb], rhs[:m + kd - 1:-1, None], uplo="U",
                                   trans="T")[0][::-1, 0]
        y[m:m + kd] = self._middle_rows(rhs[m:m + kd], y[m - kd:m], y[m + kd:m + 2 * kd])
        return y

    def _middle_rows(self, r: np.ndarray, y_top: np.ndarray, y_bottom: np.ndarray) -> np.ndarray:
        """The middle block's rows of ``F^-1``: ``L_M^-1 (r - X_T y_top - X_B y_bottom)``, (kd,), with the top
        chain's last and the bottom chain's first ``kd`` values (``_compiled._middle_rows`` compiled)."""
        return solve_triangular(self.middle, r - self.x_top @ y_top - self.x_bottom @ y_bottom, lower=True)

    def backward(self, y: np.ndarray) -> np.ndarray:
        """``u = F^-T y``, (n,), on LAPACK."""
        m, kd, nb = self.m, self.kd, self.n - self.m - self.kd
        u = np.empty(self.n)
        u_m = solve_triangular(self.middle, y[m:m + kd], lower=True, trans="T")
        u[m:m + kd] = u_m
        top = y[:m].copy()
        top[m - kd:] -= self.x_top.T @ u_m
        u[:m] = lapack.dtbtrs(self.upper[:, :m], top[:, None], uplo="U", trans="N")[0][:, 0]
        bottom = y[m + kd:].copy()
        bottom[:kd] -= self.x_bottom.T @ u_m
        u[m + kd:] = lapack.dtbtrs(self.reverse[:, :nb], bottom[::-1, None], uplo="U", trans="N")[0][::-1, 0]
        return u

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``S^-1 rhs``."""
        return self.backward(self.forward(rhs))

    # ------------------------------------------------------------------------------------------ windows
    def window_extent(self, lo: int, hi: int, length: int) -> tuple[int, int, int, int, bool]:
        """Where the window of a load on DOFs ``lo..hi`` (inclusive) lives: :func:`window_extent` of this factor."""
        return window_extent(lo, hi, length, self.m, self.kd)

    def window_capacity(self, length: int) -> int:
        """The longest window :meth:`window` gives for ``length``, for a load spanning at most kd + 1 DOFs."""
        return min(length + 3 * self.kd + 1, self.n)

    def window(self, dofs: np.ndarray, weights: np.ndarray, length: int,
               compiled: tuple | None = None) -> tuple[int, np.ndarray]:
        """``z = F^-1 w`` on its window, for ``w`` with entries ``weights`` at ``dofs``: ``(start, z)``.

        Exact inside the window; outside it ``z`` is zero but for the tail of a chain more than ``length``
        rows from the load (see the module docstring). The chains run on LAPACK, or with ``compiled`` (the
        arrays of :meth:`compiled_arrays`) the whole window is one call of ``_compiled.twisted_window``.
        """
        if compiled is not None:
            # in one compiled call: the Python steps below cost more than the chains themselves
            from catsim_core.solver import _compiled

            return _compiled.twisted_window(compiled, dofs, weights, length)
        m, kd, n = self.m, self.kd, self.n
        lo, hi = int(dofs.min()), int(dofs.max())
        start, stop, top_stop, bottom_start, middle = self.window_extent(lo, hi, length)
        w = np.zeros(stop - start)
        np.add.at(w, dofs - start, weights)
        z = np.zeros(stop - start)
        if top_stop > lo:  # then lo == start
            z[:top_stop - start] = self._chain(True, lo, top_stop, w[:top_stop - start])
        if bottom_start <= hi:  # then hi == stop - 1
            z[bottom_start - start:] = self._chain(False, n - 1 - hi, n - bottom_start, w[bottom_start - start:])
        if middle:
            near = np.zeros(3 * kd)  # the top chain's last kd values, the middle, the bottom chain's first kd
            a, b = max(start, m - kd), min(stop, m + 2 * kd)
            near[a - m + kd:b - m + kd] = z[a - start:b - start]
            z[m - start:m + kd - start] = self._middle_rows(w[m - start:m + kd - start], near[:kd], near[2 * kd:])
        return start, z

    def _chain(self, top: bool, first: int, stop: int, rhs: np.ndarray) -> np.ndarray:
        """Rows ``first:stop`` of the top chain (DOF order) or of the bottom chain (its own order, DOF
        ``n - 1 - q``) for the right-hand side ``rhs`` in DOF order, from zero before the first row (LAPACK)."""
        band = self.upper if top else self.reverse
        seg = rhs if top else rhs[::-1]
        x = lapack.dtbtrs(band[:, first:stop], seg[:, None], uplo="U", trans="T")[0][:, 0]
        return x if top else x[::-1]

    # ------------------------------------------------------------------------------------------ compiled
    def compiled_arrays(self, threads: int) -> tuple:
        """The factor as ``_compiled.twisted_forward`` and ``twisted_backward`` read it, with their work arrays.

        ``(f_top, d_top, f_bot, d_bot, b_top, db_top, b_bot, db_bot, x_top, x_bottom, middle, ybig, w_rev, u, m,
        threads)``: the chains' rows (K = max(kd, 4) wide, scaled by their reciprocal diagonal) and
        reciprocal diagonals, forward (``f``) and backward (``b``), each in its chain's order; the middle
        block's coupling and factor; the work arrays.
        """
        kd, n, m = self.kd, self.n, self.m
        nb = n - m - kd
        kw = max(kd, 4)
        col_t, row_t, d_t = _chain_rows(self.upper, m, kw)
        col_b, row_b, d_b = _chain_rows(self.reverse, nb, kw)
        c = np.ascontiguousarray
        return (col_t, d_t, col_b, d_b, c(row_t[::-1]), c(d_t[::-1]), c(row_b[::-1]), c(d_b[::-1]),
                c(self.x_top), c(self.x_bottom), c(self.middle), np.zeros(kw + n), np.zeros(max(m, nb) + kw),
                np.zeros(n), m, threads)

    def influence_length(self, upper_full: np.ndarray, dofs: np.ndarray, tol: float) -> int:
        """The longer reach of the two chains for unit loads at ``dofs``: the top-down ``U^-T e_k`` from
        ``min(dofs)`` (``upper_full``: the one-sided factor over the whole line) and the bottom-up one from
        ``max(dofs)`` (the reversed factor, kept for this), as ``kernels.influence_length`` measures."""
        mirrored = self.n - 1 - np.asarray(dofs)
        return max(influence_length(upper_full, np.asarray(dofs), tol), influence_length(self.reverse_full, mirrored, tol))
