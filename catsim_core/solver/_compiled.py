"""numba kernels behind :class:`catsim_core.solver.kernels.LineKernels` (imported only when numba is).

Each loop is written for the compiler: unit-stride inner loops, no temporaries, reassociation allowed so
that the dot products vectorise (``fastmath`` limited to ``reassoc`` and ``contract``: NaN and infinity
keep their meaning, so a diverging run still shows up as NaN). ``cache=True`` keeps the machine code in
numba's cache folder between processes.
"""

from __future__ import annotations

import numba as nb

from catsim_core.solver import active_set

_FLAGS = {"reassoc", "contract"}

# the step's active-set law solver, compiled from its one (plain Python) source; no fastmath: its
# comparisons decide contact states
solve_laws = nb.njit(cache=True, nogil=True)(active_set.solve_laws)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def forward_sweep(rows, dinv, rhs, out):  # pragma: no cover - compiled
    """Solve ``L x = rhs`` for a unit-stride banded lower factor given by rows.

    ``rows[j, m]`` is the coefficient of ``x[j - kd + m]`` (m = 0..kd-1), ``dinv[j]`` the reciprocal of the
    diagonal. ``out`` has length ``n + kd`` with ``out[:kd] = 0`` on entry; ``x[j]`` is written to
    ``out[kd + j]``, so the dot product of row j reads ``out[j : j + kd]`` without a branch.
    """
    n, kd = rows.shape
    for j in range(n):
        s = 0.0
        for m in range(kd):
            s += rows[j, m] * out[j + m]
        out[kd + j] = (rhs[j] - s) * dinv[j]


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def backward_sweep(rows_rev, dinv_rev, y, work, out):  # pragma: no cover - compiled
    """Solve ``U x = y`` with ``forward_sweep``'s arithmetic over the reversed rows of ``U``.

    ``rows_rev[q]`` and ``dinv_rev[q]`` belong to DOF ``i = n - 1 - q``; ``work`` (length ``n + kd``,
    ``work[:kd] = 0``) holds the solution in reversed order for the dot products, and ``x[i]`` is also
    written to ``out[i]``, so the caller gets it in DOF order without another pass.
    """
    n, kd = rows_rev.shape
    for q in range(n):
        s = 0.0
        for m in range(kd):
            s += rows_rev[q, m] * work[q + m]
        x = (y[n - 1 - q] - s) * dinv_rev[q]
        work[kd + q] = x
        out[n - 1 - q] = x


@nb.njit(cache=True, nogil=True)
def slack_clamps(u, messenger, top, offset, k, slack, out):  # pragma: no cover - compiled
    """``out = offset + k (u[messenger] - u[top]) < 0`` (slack clamps); returns whether it differs from
    ``slack``."""
    changed = False
    for j in range(out.shape[0]):
        out[j] = offset[j] + k[j] * (u[messenger[j]] - u[top[j]]) < 0.0
        changed = changed or out[j] != slack[j]
    return changed


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def predictor(mass, u, v, a, ks_u, ks_v, ks_a, cu, cv, ca, ku, kv, ka, out):  # pragma: no cover - compiled
    """``out = mass (cu u + cv v + ca a) + ku ks_u + kv ks_v + ka ks_a`` in one pass."""
    for i in range(out.shape[0]):
        out[i] = mass[i] * (cu * u[i] + cv * v[i] + ca * a[i]) + ku * ks_u[i] + kv * ks_v[i] + ka * ks_a[i]


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def newmark_update(u_new, rhs, mass, s_mass, inv_s_stiff, u, v, a, ks_u, ks_v, ks_a, c0, c1, c2, c3, c4,
                   c5):  # pragma: no cover - compiled
    """Newmark update of ``u, v, a`` and ``K_s u, K_s v, K_s a``, in place and in one pass.

    See ``LineKernels.update``. Each entry is read before it is written, so updating in place is exact.
    """
    for i in range(u_new.shape[0]):
        un = u_new[i]
        du = un - u[i]
        vi = v[i]
        ai = a[i]
        u[i] = un
        a[i] = c0 * du - c2 * vi - c3 * ai
        v[i] = c1 * du - c4 * vi - c5 * ai
        k = (rhs[i] - s_mass * mass[i] * un) * inv_s_stiff
        dk = k - ks_u[i]
        kvi = ks_v[i]
        kai = ks_a[i]
        ks_u[i] = k
        ks_v[i] = c1 * dk - c4 * kvi - c5 * kai
        ks_a[i] = c0 * dk - c2 * kvi - c3 * kai


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def cable_correction(u, ends, chord_static, rest_length, ea, k_static, f_static, out):  # pragma: no cover
    """Nonlinear correction ``d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s)`` in one pass over the beams.

    Per beam with end translations ``d_i, d_j`` (``ends[b, e, k]``: reduced DOF, -1 when constrained) and
    ``D = d_j - d_i``: the chord ``c = c_s + D``, the exact axial force ``N = EA (|c| - L0) / L0`` along
    ``e = c / |c|``, and ``g = N e - N_s e_s - K_b D`` with the static tangent block ``K_b`` and static bar
    force ``N_s e_s`` (``k_static``, ``f_static``); node i gets ``+g``, node j ``-g``. ``out`` is zeroed
    here.
    """
    out[:] = 0.0
    for b in range(ends.shape[0]):
        dx = 0.0
        dy = 0.0
        dz = 0.0
        for k in range(3):
            ia = ends[b, 0, k]
            ib = ends[b, 1, k]
            dk = (u[ib] if ib >= 0 else 0.0) - (u[ia] if ia >= 0 else 0.0)
            if k == 0:
                dx = dk
            elif k == 1:
                dy = dk
            else:
                dz = dk
        cx = chord_static[b, 0] + dx
        cy = chord_static[b, 1] + dy
        cz = chord_static[b, 2] + dz
        length = (cx * cx + cy * cy + cz * cz) ** 0.5
        n_ax = ea[b] * (length - rest_length[b]) / rest_length[b]
        s = n_ax / length
        kb = k_static[b]
        gx = s * cx - f_static[b, 0] - (kb[0, 0] * dx + kb[0, 1] * dy + kb[0, 2] * dz)
        gy = s * cy - f_static[b, 1] - (kb[1, 0] * dx + kb[1, 1] * dy + kb[1, 2] * dz)
        gz = s * cz - f_static[b, 2] - (kb[2, 0] * dx + kb[2, 1] * dy + kb[2, 2] * dz)
        for k in range(3):
            g = gx if k == 0 else (gy if k == 1 else gz)
            ia = ends[b, 0, k]
            ib = ends[b, 1, k]
            if ia >= 0:
                out[ia] += g
            if ib >= 0:
                out[ib] -= g
