"""Banded Cholesky factorisation of a symmetric positive-definite sparse matrix (LAPACK dpbtrf/dpbtrs).

Numbering the DOFs station by station along the line gives a half-bandwidth of a few tens whatever the
line length, so a banded Cholesky factor is small and its solve streams memory once forwards and once
backwards: the cheapest exact solve available in plain scipy. LAPACK is called directly to avoid
scipy's input checks on every step. Callers should pin BLAS to one thread
(:class:`catsim_core.solver.blas.OneBlasThread`, as the steppers do) around many small solves: a second thread
makes them slower.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack


class BandedCholesky:
    """Cholesky factor ``A = U^T U`` of an SPD matrix stored in LAPACK upper band form.

    Parameters
    ----------
    matrix : sparse matrix (n, n)
        Symmetric positive definite.

    Attributes
    ----------
    n : int
    bandwidth : int
        Half-bandwidth kd (number of super-diagonals).
    """

    def __init__(self, matrix: sp.spmatrix):
        a = sp.triu(sp.csr_matrix(matrix)).tocoo()
        self.n = matrix.shape[0]
        kd = int(np.max(a.col - a.row)) if a.nnz else 0
        self.bandwidth = kd
        ab = np.zeros((kd + 1, self.n), order="F")
        # upper storage: ab[kd + i - j, j] = A[i, j] for i <= j
        np.add.at(ab, (kd + a.row - a.col, a.col), a.data)
        factor, info = lapack.dpbtrf(ab, lower=0)
        if info > 0:
            raise np.linalg.LinAlgError(
                f"matrix is not positive definite (leading minor {info} of {self.n}); "
                "the structure is probably under-constrained"
            )
        if info < 0:
            raise ValueError(f"dpbtrf: illegal argument {-info}")
        self._factor = np.asfortranarray(factor)

    @property
    def nbytes(self) -> int:
        """Memory held by the factor (bytes)."""
        return self._factor.nbytes

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``A x = rhs`` for one (n,) or several (n, k) right-hand sides."""
        x, info = lapack.dpbtrs(self._factor, rhs, lower=0)
        if info != 0:
            raise ValueError(f"dpbtrs: illegal argument {-info}")
        return x


def influence_length(ab: np.ndarray, dofs: np.ndarray, tol: float, reach: int = 8000) -> int:
    """Rows from ``min(dofs)`` holding every entry of ``U^-T e_k`` above ``tol * peak`` for each ``k`` in
    ``dofs``, with ``U`` the upper band factor ``ab`` (the forward solve's reach, within ``reach`` rows)."""
    n = ab.shape[1]
    start = int(dofs.min())
    stop = min(start + reach, n)
    length = 1
    for k in dofs:
        rhs = np.zeros((stop - start, 1))
        rhs[k - start, 0] = 1.0
        z = lapack.dtbtrs(ab[:, start:stop], rhs, uplo="U", trans="T")[0][:, 0]
        above = np.flatnonzero(np.abs(z) > tol * np.abs(z).max())
        length = max(length, int(above[-1]) + 1)
    return length
