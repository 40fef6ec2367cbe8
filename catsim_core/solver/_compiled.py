"""numba kernels behind :class:`catsim_core.solver.kernels.LineKernels` (imported only when numba is).

Each loop is written for the compiler: unit-stride inner loops, no temporaries, reassociation allowed so
that the dot products vectorise (``fastmath`` limited to ``reassoc`` and ``contract``: NaN and infinity
keep their meaning, so a diverging run still shows up as NaN). ``cache=True`` keeps the machine code in
numba's cache folder between processes (a per-user one after :func:`catsim_core.solver.kernel_cache.use_user_cache`,
which the command line and the FMU call before they import this module).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba.extending import overload

from catsim_core import contact, wire_shape
from catsim_core.solver import active_set, twisted

# fastmath for the reductions (the sweeps' dot products): reassociation lets them vectorise, contraction
# fuses multiply-adds. Kernels compiled without these flags keep IEEE order and no fused multiply-adds
# (numba contracts only under fastmath), which the predictor's bit-for-bit repeatability relies on.
_FLAGS = {"reassoc", "contract"}

# the step's active-set law solver and the contact search's crossing arithmetic, compiled from their one
# (plain Python) source; no fastmath: their comparisons decide contact states, and the compiled search
# must give the Python one's numbers bit for bit
solve_laws = nb.njit(cache=True, nogil=True)(active_set.solve_laws)
_crossing = nb.njit(cache=True, nogil=True)(contact.crossing)
_window_extent = nb.njit(cache=True, nogil=True)(twisted.window_extent)
_hermite_offsets = nb.njit(cache=True, nogil=True)(wire_shape.hermite_offsets)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _sweep(rows, dinv, rhs, work, out, reverse):  # pragma: no cover - compiled
    """Substitution row by row, the one loop of both sweeps.

    Row ``q`` solves for ``x_q = (rhs[i] - rows[q] . work[q : q + kd]) * dinv[q]`` and writes it to
    ``work[kd + q]`` (``work[:kd] = 0`` on entry), where ``i = q``, or ``i = n - 1 - q`` with ``reverse``,
    which also writes ``x_q`` to ``out[i]``.

    The three values solved last are kept in registers and their terms added apart: the vectorised part
    of the dot product then reads only values stored at least four rows before. A vector load that
    overlaps values stored just before cannot take them from the store buffer and waits for the stores
    to complete, which made the sweep 1.6 times slower at a half-bandwidth of 20 (a multiple of the
    vector width, where no scalar remainder happens to cover the newest values).
    """
    n, kd = rows.shape
    tail = min(kd, 3)
    p = kd - tail
    x1 = work[kd - 1] if kd > 0 else 0.0
    x2 = work[kd - 2] if kd > 1 else 0.0
    x3 = work[kd - 3] if kd > 2 else 0.0
    for q in range(n):
        i = n - 1 - q if reverse else q
        s = 0.0
        for m in range(p):
            s += rows[q, m] * work[q + m]
        if tail == 3:
            s += rows[q, p] * x3 + rows[q, p + 1] * x2 + rows[q, p + 2] * x1
        elif tail == 2:
            s += rows[q, p] * x2 + rows[q, p + 1] * x1
        elif tail == 1:
            s += rows[q, p] * x1
        x = (rhs[i] - s) * dinv[q]
        work[kd + q] = x
        if reverse:
            out[i] = x
        x3 = x2
        x2 = x1
        x1 = x


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def forward_sweep(rows, dinv, rhs, out):  # pragma: no cover - compiled
    """Solve ``L x = rhs`` for a unit-stride banded lower factor given by rows.

    ``rows[j, m]`` is the coefficient of ``x[j - kd + m]`` (m = 0..kd-1), ``dinv[j]`` the reciprocal of the
    diagonal. ``out`` has length ``n + kd`` with ``out[:kd] = 0`` on entry; ``x[j]`` is written to
    ``out[kd + j]``, so the dot product of row j reads ``out[j : j + kd]`` without a branch.
    """
    _sweep(rows, dinv, rhs, out, out, False)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def backward_sweep(rows_rev, dinv_rev, y, work, out):  # pragma: no cover - compiled
    """Solve ``U x = y`` with ``forward_sweep``'s arithmetic over the reversed rows of ``U``.

    ``rows_rev[q]`` and ``dinv_rev[q]`` belong to DOF ``i = n - 1 - q``; ``work`` (length ``n + kd``,
    ``work[:kd] = 0``) holds the solution in reversed order for the dot products, and ``x[i]`` is also
    written to ``out[i]``, so the caller gets it in DOF order without another pass.
    """
    _sweep(rows_rev, dinv_rev, y, work, out, True)


# -- the two-sided factor's chains (catsim_core.solver.twisted) ------------------------------------------
# Each chain is a forward substitution over its own rows, ``x_q = r_q d_q - c_q . w[q : q + K]`` with the
# rows ``c_q`` scaled by the reciprocal diagonal ``d_q`` beforehand, so that a row's newest value enters
# through one fused multiply-add: ``x_{q-1}`` is added last, the rest of the row does not wait for it. The
# four newest values stay in registers (see _sweep for why the vector part must not read them from memory).
# Rows are K = max(kd, 4) wide, zero-padded in front below kd = 4. A "direct" chain runs in DOF order and its
# work array is the solution itself; a "reversed" one has its own work array in chain order, reads its
# right-hand side backwards and writes its solution backwards into ``out``.


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def chain(c, d, rhs, work, out, reverse):  # pragma: no cover - compiled
    """One chain of rows ``c`` (n, K), ``d`` (n,): ``work[K + q] = x_q``, and ``out[L - 1 - q] = x_q`` with
    ``reverse`` (``rhs`` then read at ``L - 1 - q`` too, ``L = len(rhs)``); ``work[:K]`` holds the values
    before the chain's first row.

    Indices are cast to unsigned: numba then leaves out the negative-index wrap-around of each access, which
    made the loop about 8 % slower (it keeps more registers busy than the loop has to spare).
    """
    n, kw = c.shape
    p = kw - 4
    last = rhs.shape[0] - 1
    x1, x2, x3, x4 = work[kw - 1], work[kw - 2], work[kw - 3], work[kw - 4]
    for q in range(n):
        uq = np.uint64(q)
        s = 0.0
        for k in range(p):
            s += c[uq, k] * work[uq + np.uint64(k)]
        r = rhs[np.uint64(last - q)] if reverse else rhs[uq]
        t = r * d[uq] - s - c[uq, p] * x4 - c[uq, p + 1] * x3 - c[uq, p + 2] * x2
        x = t - c[uq, p + 3] * x1
        work[uq + np.uint64(kw)] = x
        if reverse:
            out[np.uint64(last - q)] = x
        x4, x3, x2 = x3, x2, x1
        x1 = x


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _two_chains(c_d, d_d, rhs_d, work_d, c_r, d_r, rhs_r, work_r, out_r):  # pragma: no cover - compiled
    """A direct and a reversed :func:`chain` interleaved in one loop (their rows share the loop's overhead and
    their dependent multiply-adds overlap), then the longer one's remaining rows alone."""
    kw = c_d.shape[1]
    p = kw - 4
    both = min(c_d.shape[0], c_r.shape[0])
    last = rhs_r.shape[0] - 1
    a1, a2, a3, a4 = work_d[kw - 1], work_d[kw - 2], work_d[kw - 3], work_d[kw - 4]
    b1, b2, b3, b4 = work_r[kw - 1], work_r[kw - 2], work_r[kw - 3], work_r[kw - 4]
    for q in range(both):
        uq = np.uint64(q)
        ur = np.uint64(last - q)
        sa = 0.0
        sb = 0.0
        for k in range(p):
            sa += c_d[uq, k] * work_d[uq + np.uint64(k)]
            sb += c_r[uq, k] * work_r[uq + np.uint64(k)]
        ta = rhs_d[uq] * d_d[uq] - sa - c_d[uq, p] * a4 - c_d[uq, p + 1] * a3 - c_d[uq, p + 2] * a2
        tb = rhs_r[ur] * d_r[uq] - sb - c_r[uq, p] * b4 - c_r[uq, p + 1] * b3 - c_r[uq, p + 2] * b2
        xa = ta - c_d[uq, p + 3] * a1
        xb = tb - c_r[uq, p + 3] * b1
        work_d[uq + np.uint64(kw)] = xa
        work_r[uq + np.uint64(kw)] = xb
        out_r[ur] = xb
        a4, a3, a2 = a3, a2, a1
        a1 = xa
        b4, b3, b2 = b3, b2, b1
        b1 = xb
    if c_d.shape[0] > both:
        chain(c_d[both:], d_d[both:], rhs_d[both:], work_d[both:], rhs_d, False)
    if c_r.shape[0] > both:
        chain(c_r[both:], d_r[both:], rhs_r[:last + 1 - both], work_r[both:], out_r[:last + 1 - both], True)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True, parallel=True)
def _two_chains_threaded(c_d, d_d, rhs_d, work_d, c_r, d_r, rhs_r, work_r, out_r):  # pragma: no cover
    """The chains of :func:`_two_chains` on two threads, one each (numba's thread pool)."""
    for t in nb.prange(2):
        if t == 0:
            chain(c_d, d_d, rhs_d, work_d, rhs_d, False)
        else:
            chain(c_r, d_r, rhs_r, work_r, out_r, True)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _chains(c_d, d_d, rhs_d, work_d, c_r, d_r, rhs_r, work_r, out_r, threads):  # pragma: no cover - compiled
    if threads == 2:
        _two_chains_threaded(c_d, d_d, rhs_d, work_d, c_r, d_r, rhs_r, work_r, out_r)
    else:
        _two_chains(c_d, d_d, rhs_d, work_d, c_r, d_r, rhs_r, work_r, out_r)


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def twisted_forward(fac, rhs):  # pragma: no cover - compiled
    """``y = F^-1 rhs`` with the twisted factor ``fac`` (``TwistedCholesky.compiled_arrays``); returns ``y``,
    a view of the factor's work array ``ybig[K : K + n]``.

    The top chain (direct) and the bottom chain (reversed) first, then the middle block:
    ``y_M = L_M^-1 (r_M - X_T y_T - X_B y_B)``.
    """
    f_top, d_top, f_bot, d_bot, _b_top, _db_top, _b_bot, _db_bot, x_top, x_bot, lm, ybig, w_rev, _u, m, threads = fac
    kw = f_top.shape[1]
    kd = lm.shape[0]
    n = rhs.shape[0]
    y = ybig[kw:kw + n]
    for j in range(kw):
        w_rev[j] = 0.0  # nothing before the bottom chain's first row (the backward pass leaves u_M here)
    _chains(f_top, d_top, rhs[:m], ybig[:kw + m], f_bot, d_bot, rhs[m + kd:], w_rev, y[m + kd:], threads)
    _middle_rows(x_top, x_bot, lm, rhs[m:m + kd], y[m - kd:m], y[m + kd:m + 2 * kd], y[m:m + kd])
    return y


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _middle_rows(x_top, x_bot, lm, r, y_top, y_bot, out):  # pragma: no cover - compiled
    """The middle block's rows of ``F^-1``: ``out = L_M^-1 (r - X_T y_top - X_B y_bot)`` by forward substitution,
    with the top chain's last ``kd`` values ``y_top`` and the bottom chain's first ``kd`` values ``y_bot``."""
    kd = lm.shape[0]
    for a in range(kd):
        t = r[a]
        for c in range(kd):
            t -= x_top[a, c] * y_top[c] + x_bot[a, c] * y_bot[c]
        for c in range(a):
            t -= lm[a, c] * out[c]
        out[a] = t / lm[a, a]


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def twisted_backward(fac, y):  # pragma: no cover - compiled
    """``u = F^-T y`` with the twisted factor ``fac``; returns ``u``, the factor's work array (n,).

    The middle block first, ``u_M = L_M^-T y_M``, then the bottom chain down from it (direct, its work
    array is ``u`` itself from ``m + kd - K``) and the top chain up from it (reversed, its work array starts
    with ``u_M`` reversed).
    """
    _f_top, _d_top, _f_bot, _d_bot, b_top, db_top, b_bot, db_bot, _x_top, _x_bot, lm, _ybig, w_rev, u, m, threads = fac
    kw = b_top.shape[1]
    kd = lm.shape[0]
    for a in range(kd - 1, -1, -1):
        t = y[m + a]
        for c in range(a + 1, kd):
            t -= lm[c, a] * u[m + c]
        u[m + a] = t / lm[a, a]
    # the top chain's work array before its first row (DOF m - 1): u[m + K - 1 - j], zero past the middle
    for j in range(kw):
        w_rev[j] = u[m + kw - 1 - j] if kw - 1 - j < kd else 0.0
    _chains(b_bot, db_bot, y[m + kd:], u[m + kd - kw:], b_top, db_top, y[:m], w_rev, u[:m], threads)
    return u


@nb.njit(cache=True, nogil=True)
def twisted_window(fac, dofs, weights, length):  # pragma: no cover - compiled
    """``TwistedCholesky.window`` in one call: ``(start, z)`` of the load with entries ``weights`` at ``dofs``.

    The window's bounds (``twisted.window_extent``), the load ``w`` on it (added in order, as ``np.add.at``),
    the top chain over ``[lo, top_stop)`` and the bottom chain over ``[bottom_start, hi]``, each from zero
    before its first row (the same chains, in the same order, as ``chain`` called one by one), and where the
    window holds the middle block, its rows as ``twisted_forward`` solves them (``_middle_rows``; LAPACK's
    ``dtrsv`` in the Python path: the same to rounding). ``fac`` is ``TwistedCholesky.compiled_arrays``.
    """
    f_top, d_top, f_bot, d_bot, x_top, x_bottom, lower = fac[0], fac[1], fac[2], fac[3], fac[8], fac[9], fac[10]
    m, n, kd = fac[14], fac[13].shape[0], x_top.shape[0]
    if dofs.shape[0] == 0:  # a load on constrained DOFs only: no window (dofs[0] below would read past the end)
        return 0, np.zeros(0)
    lo, hi = dofs[0], dofs[0]
    for i in range(dofs.shape[0]):
        lo, hi = min(lo, dofs[i]), max(hi, dofs[i])
    start, stop, top_stop, bottom_start, middle = _window_extent(lo, hi, length, m, kd)
    size = stop - start
    w = np.zeros(size)
    for i in range(dofs.shape[0]):
        w[dofs[i] - start] += weights[i]
    z = np.zeros(size)
    kw = f_top.shape[1]
    if top_stop > lo:  # then lo == start
        rows = top_stop - start
        work = np.zeros(kw + rows)
        chain(f_top[start:top_stop], d_top[start:top_stop], w[:rows].copy(), work, np.empty(rows), False)
        z[:rows] = work[kw:]
    if bottom_start <= hi:  # then hi == stop - 1
        rows = stop - bottom_start
        first = n - stop
        out = np.empty(rows)
        chain(f_bot[first:first + rows], d_bot[first:first + rows], w[bottom_start - start:].copy(),
              np.zeros(kw + rows), out, True)
        z[bottom_start - start:] = out
    if middle:
        # the top chain's last kd values, the middle block (zero yet) and the bottom chain's first kd values,
        # zero where they fall outside the window
        near = np.zeros(3 * kd)
        a, b = max(start, m - kd), min(stop, m + 2 * kd)
        near[a - m + kd:b - m + kd] = z[a - start:b - start]
        _middle_rows(x_top, x_bottom, lower, w[m - start:m + kd - start], near[:kd], near[2 * kd:],
                     z[m - start:m + kd - start])
    return start, z


@nb.njit(cache=True, nogil=True)
def slack_clamps(u, messenger, top, offset, k, slack, out):  # pragma: no cover - compiled
    """``out = offset + k (u[messenger] - u[top]) < 0`` (slack clamps); returns whether it differs from
    ``slack``."""
    changed = False
    for j in range(out.shape[0]):
        out[j] = offset[j] + k[j] * (u[messenger[j]] - u[top[j]]) < 0.0
        changed = changed or out[j] != slack[j]
    return changed


@nb.njit(cache=True, nogil=True)
# one compiled loop over the candidate pairs; its branches are contact.crossing's tests, in its order
def nearest_pairs(ends, strip_a, strip_b, found, element, s_out, r_out, normal, gap):  # noqa: C901 # pragma: no cover
    """``catsim_core.contact.nearest_contact_pairs`` into the given arrays, wire element i from
    ``ends[i, 0]`` to ``ends[i, 1]``: for each panhead element j the first pair
    :func:`catsim_core.contact.find_contact_pairs` gives, with its arithmetic operation for operation (no
    fastmath), so the numbers are the scalar search's bit for bit.
    """
    tol = 1e-9
    for j in range(strip_a.shape[0]):
        px, py, pz = strip_a[j, 0], strip_a[j, 1], strip_a[j, 2]
        qx, qy, qz = strip_b[j, 0] - px, strip_b[j, 1] - py, strip_b[j, 2] - pz
        best, best_g, near, near_out = -1, np.inf, -1, np.inf
        last, last_s = -2, -1.0  # the last crossing kept, for the shared-node rule
        bs = br = bnx = bny = bnz = 0.0
        ns = nr = nnx = nny = nnz = ng = 0.0
        for i in range(ends.shape[0]):
            ax, ay, az = ends[i, 0, 0], ends[i, 0, 1], ends[i, 0, 2]
            crosses, s, r, nx, ny, nz, g = _crossing(ax, ay, az, ends[i, 1, 0] - ax, ends[i, 1, 1] - ay,
                                                     ends[i, 1, 2] - az, px, py, pz, qx, qy, qz)
            if not crosses:
                continue
            sc = min(max(s, 0.0), 1.0)
            if -tol <= s <= 1.0 + tol and -tol <= r <= 1.0 + tol:
                if last == i - 1 and last_s == 1.0 and sc == 0.0:
                    continue  # the same crossing at the shared node
                last, last_s = i, sc
                if g < best_g:
                    best, best_g, bs, br, bnx, bny, bnz = i, g, sc, r, nx, ny, nz
            elif -tol <= r <= 1.0 + tol:
                out = max(-s, s - 1.0)
                if out < near_out:
                    near, near_out, ns, nr, nnx, nny, nnz, ng = i, out, sc, r, nx, ny, nz, g
        if best < 0 and near >= 0 and near_out < 0.05:
            best, best_g, bs, br, bnx, bny, bnz = near, ng, ns, nr, nnx, nny, nnz
        found[j] = best >= 0
        element[j] = best
        if best >= 0:
            s_out[j], r_out[j], gap[j] = bs, br, best_g
            normal[j, 0], normal[j, 1], normal[j, 2] = bnx, bny, bnz


@nb.njit(cache=True, nogil=True)
def _displaced_ends(cand, wire_static, wire_dofs, u):  # pragma: no cover - compiled
    """The candidate wire elements' end positions displaced by ``u``, (k, 2, 3) (m)."""
    ends = np.empty((cand.shape[0], 2, 3))
    for i in range(cand.shape[0]):
        e = cand[i]
        for a in range(2):
            for c in range(3):
                d = wire_dofs[e, a, c]
                ends[i, a, c] = wire_static[e, a, c] + (u[d] if d >= 0 else 0.0)
    return ends


@nb.njit(cache=True, nogil=True)
def _on_line(cand, wire_line, w, several):  # pragma: no cover - compiled
    """Positions in ``cand`` of the elements of OCL ``w`` (all of them unless ``several``), increasing."""
    keep = np.empty(cand.shape[0], np.bool_)
    for i in range(cand.shape[0]):
        keep[i] = not several or wire_line[cand[i]] == w
    return np.flatnonzero(keep)


@nb.njit(cache=True, nogil=True)
def _nearest_per_part(found, gap, element_part, n_parts):  # pragma: no cover - compiled
    """Per panhead part, the crossing with the smallest gap (the first of equal ones), the parts in the order of
    their first crossing: ``(count, panhead elements)``."""
    chosen = np.full(n_parts, -1, np.int64)
    order = np.empty(n_parts, np.int64)
    count = 0
    for j in range(found.shape[0]):
        if not found[j]:
            continue
        kind = element_part[j]
        held = chosen[kind]
        if held < 0:
            order[count] = kind
            count += 1
            chosen[kind] = j
        elif gap[j] < gap[held]:
            chosen[kind] = j
    return count, chosen[order[:count]]


@nb.njit(cache=True, nogil=True)
def head_nodes(origin, rot, nodes_m, node_dofs, q):  # pragma: no cover - compiled
    """``PanheadKinematics.head_nodes`` with the same arithmetic, (n_nodes, 3) (m), and the nodes' plan box
    ``(x_lo, y_lo, x_hi, y_hi)``, (4,): all NaN if a node is not finite (a diverged pantograph)."""
    k = nodes_m.shape[0]
    out = np.empty((k, 3))
    box = np.empty(4)
    finite = True
    for i in range(k):
        d0, d1, d2 = node_dofs[i, 0], node_dofs[i, 1], node_dofs[i, 2]
        l0 = nodes_m[i, 0] + (q[d0] if d0 >= 0 else 0.0)
        l1 = nodes_m[i, 1] + (q[d1] if d1 >= 0 else 0.0)
        l2 = nodes_m[i, 2] + (q[d2] if d2 >= 0 else 0.0)
        for c in range(3):
            out[i, c] = origin[c] + l0 * rot[c, 0] + l1 * rot[c, 1] + l2 * rot[c, 2]
            finite = finite and out[i, c] - out[i, c] == 0.0  # NaN and infinity fail
        if i == 0 or out[i, 0] < box[0]:
            box[0] = out[i, 0]
        if i == 0 or out[i, 1] < box[1]:
            box[1] = out[i, 1]
        if i == 0 or out[i, 0] > box[2]:
            box[2] = out[i, 0]
        if i == 0 or out[i, 1] > box[3]:
            box[3] = out[i, 1]
    if not finite:
        box[:] = np.nan
    return out, box


@nb.njit(cache=True, nogil=True)
def panhead_pairs(nodes, box, elements, element_part, near, near_lo, near_hi, wire_static, wire_dofs, wire_line, u,
                  lift, several):  # pragma: no cover - compiled
    """``ContactSearch.pairs`` after the head's nodes, in one call, operation for operation as the Python search.

    The candidates: the elements ``near`` the nodes' plan ``box`` (``WireIndex.near``, with their padded
    boxes' corners ``near_lo`` and ``near_hi``) whose box overlaps it (``WireIndex.candidates``). Their
    displaced ends; per OCL in increasing order (every candidate as one OCL unless ``several``) the nearest
    crossing of each panhead element (``nearest_pairs``), a worn wire's running-surface ``lift``
    ((n_elements, 2) m, or (0, 2) for new wires) added to its gap, and per panhead part the crossing with the
    smallest gap.

    Returns
    -------
    count, and per pair found (the first ``count`` rows): OCL, part, wire element, s, panhead element, r,
    normal (3,) and gap
    """
    keep = np.empty(near.shape[0], np.bool_)
    for i in range(near.shape[0]):
        keep[i] = (near_lo[i, 0] <= box[2]) and (near_hi[i, 0] >= box[0]) and (near_lo[i, 1] <= box[3]) \
            and (near_hi[i, 1] >= box[1])
    cand = near[keep]
    if cand.shape[0] == 0:
        no = np.empty(0, np.int64)
        return 0, no, no, no, np.empty(0), no, np.empty(0), np.empty((0, 3)), np.empty(0)
    m = elements.shape[0]
    ends = _displaced_ends(cand, wire_static, wire_dofs, u)
    head_a, head_b = np.empty((m, 3)), np.empty((m, 3))
    for j in range(m):
        head_a[j], head_b[j] = nodes[elements[j, 0]], nodes[elements[j, 1]]
    n_lines = 1 + (wire_line[cand].max() if several else 0)
    n_parts = element_part.max() + 1
    most = n_lines * n_parts
    o_line, o_part, o_elem, o_pan = (np.empty(most, np.int64), np.empty(most, np.int64), np.empty(most, np.int64),
                                     np.empty(most, np.int64))
    o_s, o_r, o_gap, o_normal = np.empty(most), np.empty(most), np.empty(most), np.empty((most, 3))
    found, element = np.empty(m, np.bool_), np.empty(m, np.int64)
    s, r, normal, gap = np.zeros(m), np.zeros(m), np.zeros((m, 3)), np.zeros(m)
    count = 0
    for w in range(n_lines):
        sel = _on_line(cand, wire_line, w, several)
        if sel.shape[0] == 0:
            continue
        nearest_pairs(ends[sel], head_a, head_b, found, element, s, r, normal, gap)
        if lift.shape[0] > 0:
            for j in range(m):
                if found[j]:
                    e = cand[sel[element[j]]]
                    gap[j] = gap[j] + ((1.0 - s[j]) * lift[e, 0] + s[j] * lift[e, 1])
        n_chosen, chosen = _nearest_per_part(found, gap, element_part, n_parts)
        for o in range(n_chosen):
            j = chosen[o]
            o_line[count], o_part[count], o_pan[count] = w, element_part[j], j
            o_elem[count] = cand[sel[element[j]]]
            o_s[count], o_r[count], o_gap[count] = s[j], r[j], gap[j]
            o_normal[count] = normal[j]
            count += 1
    return count, o_line, o_part, o_elem, o_s, o_pan, o_r, o_normal, o_gap


@nb.njit(cache=True, nogil=True)
def remove_clamp_forces(rhs, u, top, messenger, k):  # pragma: no cover - compiled
    """``LineKernels.remove_clamp_forces``: ``rhs -= K_c u`` for the clamps between ``top`` and ``messenger``."""
    for j in range(top.shape[0]):
        f = k[j] * (u[top[j]] - u[messenger[j]])
        rhs[top[j]] -= f
        rhs[messenger[j]] += f


@nb.njit(cache=True, nogil=True)
def pantograph_rhs(loads, load_scale, mass, c_ptr, c_idx, c_val, q, qd, qdd, cm, cd, order, out):  # pragma: no cover
    """``PantographOperators._frame_rhs``: a frame's right-hand side (diagonal mass, CSR damping) in one pass:
    ``out[k] = r[order[k]]`` with ``r = loads @ load_scale + mass (cm . (q, q', q'')) + C (cd . (q, q', q''))``
    (``order``: the banded factor's numbering)."""
    for k in range(order.shape[0]):
        i = order[k]
        acc = 0.0
        for p in range(c_ptr[i], c_ptr[i + 1]):
            j = c_idx[p]
            acc += c_val[p] * (cd[0] * q[j] + cd[1] * qd[j] + cd[2] * qdd[j])
        f = loads[i, 0] * load_scale[0] + loads[i, 1] * load_scale[1] + loads[i, 2] * load_scale[2] \
            + loads[i, 3] * load_scale[3]
        out[k] = f + mass[i] * (cm[0] * q[i] + cm[1] * qd[i] + cm[2] * qdd[i]) + acc


@nb.njit(cache=True, nogil=True)
def dense_pantograph_predictor(loads, load_scale, mass, damping, s_inv, q, qd, qdd, cm, cd):  # pragma: no cover
    """``PantographOperators.predictors`` of a small dense pantograph (the lumped models): ``S_p^-1 r`` with
    ``r = loads @ load_scale + M (cm . (q, q', q'')) + C (cd . (q, q', q''))``, (n,)."""
    n = q.shape[0]
    mq = np.empty(n)
    dq = np.empty(n)
    for j in range(n):
        mq[j] = cm[0] * q[j] + cm[1] * qd[j] + cm[2] * qdd[j]
        dq[j] = cd[0] * q[j] + cd[1] * qd[j] + cd[2] * qdd[j]
    r = np.empty(n)
    for i in range(n):
        acc = loads[i, 0] * load_scale[0] + loads[i, 1] * load_scale[1] + loads[i, 2] * load_scale[2] \
            + loads[i, 3] * load_scale[3]
        for j in range(n):
            acc += mass[i, j] * mq[j] + damping[i, j] * dq[j]
        r[i] = acc
    out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += s_inv[i, j] * r[j]
        out[i] = acc
    return out


@nb.njit(cache=True, nogil=True)
def pantograph_newmark(q_star, response, q, qd, qdd, c):  # pragma: no cover - compiled
    """``PantographOperators.update`` of one pantograph: ``q_{n+1} = q_star - response`` and the Newmark
    velocity and acceleration from it (``c``: c0 .. c5), as new arrays ``(q, q', q'')``."""
    n = q.shape[0]
    q_new = np.empty(n)
    qd_new = np.empty(n)
    qdd_new = np.empty(n)
    for i in range(n):
        q_new[i] = q_star[i] - response[i]
        du = q_new[i] - q[i]
        qdd_new[i] = c[0] * du - c[2] * qd[i] - c[3] * qdd[i]
        qd_new[i] = c[1] * du - c[4] * qd[i] - c[5] * qdd[i]
    return q_new, qd_new, qdd_new


# The predictor and the update are elementwise (nothing to vectorise by reassociation) and written without
# fastmath: the update forms the next step's predictor with the predictor's own expression, and without
# contraction into fused multiply-adds both give the same bits, so a run restored from a saved state (which
# forms its predictor afresh) repeats the run it was saved from exactly.
@nb.njit(cache=True, nogil=True)
def predictor(mass, u, v, a, ks_u, ks_v, ks_a, cu, cv, ca, ku, kv, ka, out):  # pragma: no cover - compiled
    """``out = mass (cu u + cv v + ca a) + ku ks_u + kv ks_v + ka ks_a`` in one pass; ``ks_a`` is not read
    when ``ka`` is zero (average acceleration), which saves streaming one line-sized array."""
    if ka == 0.0:
        for i in range(out.shape[0]):
            out[i] = mass[i] * (cu * u[i] + cv * v[i] + ca * a[i]) + ku * ks_u[i] + kv * ks_v[i]
        return
    for i in range(out.shape[0]):
        out[i] = mass[i] * (cu * u[i] + cv * v[i] + ca * a[i]) + ku * ks_u[i] + kv * ks_v[i] + ka * ks_a[i]


@nb.njit(cache=True, nogil=True)
def newmark_update(u_new, rhs, mass, s_mass, inv_s_stiff, u, v, a, ks_u, ks_v, ks_a, c0, c1, c2, c3, c4,
                   c5):  # pragma: no cover - compiled
    """Newmark update of ``u, v, a`` and ``K_s u, K_s v, K_s a``, in place and in one pass.

    See ``LineKernels.update``. Each entry is read before it is written, so updating in place is exact.
    For ``c5 = 0`` (average acceleration) the stepper uses :func:`newmark_update_predict`, which leaves
    ``K_s a`` alone and forms the next predictor too.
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


@nb.njit(cache=True, nogil=True)
def newmark_update_predict(u_new, rhs, mass, s_mass, inv_s_stiff, u, v, a, ks_u, ks_v, c0, c1, c2, c3, c4,
                           cu, cv, ca, ku, kv, out):  # pragma: no cover - compiled
    """:func:`newmark_update` for ``c5 = 0`` and, in the same pass, the next step's :func:`predictor` (with
    ``ka = 0``) into ``out``, which may be ``rhs`` itself (each entry is read before it is written): the
    predictor's pass over six line-sized arrays is saved."""
    for i in range(u_new.shape[0]):
        un = u_new[i]
        du = un - u[i]
        vi = v[i]
        u[i] = un
        an = c0 * du - c2 * vi - c3 * a[i]
        vn = c1 * du - c4 * vi
        a[i] = an
        v[i] = vn
        k = (rhs[i] - s_mass * mass[i] * un) * inv_s_stiff
        kvi = ks_v[i]
        kvn = c1 * (k - ks_u[i]) - c4 * kvi
        ks_v[i] = kvn
        ks_u[i] = k
        out[i] = mass[i] * (cu * un + cv * vn + ca * an) + ku * k + kv * kvn


@nb.njit(cache=True, nogil=True, parallel=True)
def newmark_update_predict_threaded(u_new, rhs, mass, s_mass, inv_s_stiff, u, v, a, ks_u, ks_v, c0, c1, c2, c3, c4,
                                    cu, cv, ca, ku, kv, out):  # pragma: no cover - compiled
    """:func:`newmark_update_predict` on two threads, each over half of the DOFs: elementwise, so the same bits."""
    n = u_new.shape[0]
    half = n // 2
    for t in nb.prange(2):
        lo = 0 if t == 0 else half
        hi = half if t == 0 else n
        newmark_update_predict(u_new[lo:hi], rhs[lo:hi], mass[lo:hi], s_mass, inv_s_stiff, u[lo:hi], v[lo:hi],
                               a[lo:hi], ks_u[lo:hi], ks_v[lo:hi], c0, c1, c2, c3, c4, cu, cv, ca, ku, kv, out[lo:hi])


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


@nb.njit(cache=True, nogil=True)
def newton_update(u, ends, chord_static, rest_length, ea, k_static, f_static, d_prev, r_pred, weight, d_out,
                  rhs_out):  # pragma: no cover - compiled
    """One Newton iteration's passes after its solve, in one call: ``d_out = d(u)`` (``cable_correction``), the
    weighted change ``max |d_out - d_prev| * weight`` it returns (NaN if any entry is not a number, as
    ``np.max`` gives) and the next iteration's right-hand side ``rhs_out = r_pred + d_out``: the numbers of the
    numpy expressions."""
    cable_correction(u, ends, chord_static, rest_length, ea, k_static, f_static, d_out)
    change = 0.0
    bad = False
    for i in range(d_out.shape[0]):
        x = abs(d_out[i] - d_prev[i]) * weight[i]
        bad = bad or np.isnan(x)
        change = max(change, x)
        rhs_out[i] = r_pred[i] + d_out[i]
    return np.nan if bad else change


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _window_dot(za, la, sa, zb, lb, sb):  # pragma: no cover - compiled
    """``z_a . z_b`` of two vectors given on windows (values ``z[:l]`` from DOF ``s``)."""
    lo = max(sa, sb)
    hi = min(sa + la, sb + lb)
    t = 0.0
    for i in range(lo, hi):
        t += za[i - sa] * zb[i - sb]
    return t


@nb.njit(cache=True, nogil=True)
def _tie_dot(zt, zt_len, zt_start, t, z, length, start):  # pragma: no cover - compiled
    """``z_t . z`` of tie ``t``, whose window is its b piece (row ``2t + 1`` of ``zt``) minus its a piece (row
    ``2t``), with a vector ``z`` given on a window (values ``z[:length]`` from DOF ``start``)."""
    b, a = 2 * t + 1, 2 * t
    return (_window_dot(zt[b], zt_len[b], zt_start[b], z, length, start)
            - _window_dot(zt[a], zt_len[a], zt_start[a], z, length, start))


@nb.njit(cache=True, fastmath=_FLAGS, nogil=True)
def _add_window(y, z, length, start, scale, saved_row):  # pragma: no cover - compiled
    """``y[start:start + length] += scale * z[:length]``, the values it overwrites kept in ``saved_row``."""
    for i in range(length):
        saved_row[i] = y[start + i]
        y[start + i] += scale * z[i]


def line_forward(fac, rhs):  # pragma: no cover - replaced by its overload in compiled code
    """The forward solve of the factor ``fac`` (one-sided sweep arrays or the two-sided factor), compiled only."""
    raise NotImplementedError("line_forward is called from compiled code only")


def line_backward(fac, y):  # pragma: no cover - replaced by its overload in compiled code
    """The backward solve of the factor ``fac``, compiled only; returns the solution (a work array of ``fac``)."""
    raise NotImplementedError("line_backward is called from compiled code only")


@overload(line_forward)
def _line_forward(fac, rhs):  # pragma: no cover - compiled
    if len(fac) == 7:  # the one-sided sweeps: (col, col_dinv, row_rev, row_dinv_rev, fwd, bwd, u)
        def one_sided(fac, rhs):
            forward_sweep(fac[0], fac[1], rhs, fac[4])
            return fac[4][fac[0].shape[1]:]
        return one_sided
    return lambda fac, rhs: twisted_forward(fac, rhs)


@overload(line_backward)
def _line_backward(fac, y):  # pragma: no cover - compiled
    if len(fac) == 7:
        def one_sided(fac, y):
            backward_sweep(fac[2], fac[3], y, fac[5], fac[6])
            return fac[6]
        return one_sided
    return lambda fac, y: twisted_backward(fac, y)


@nb.njit(cache=True, nogil=True)
def line_solve(fac, rhs):  # pragma: no cover - compiled
    """``S^-1 rhs``: the forward and the backward solve of the factor ``fac`` in one call (a work array)."""
    return line_backward(fac, line_forward(fac, rhs))


# the numpy solve step by step in one compiled call (see its docstring): as branched as that solve
@nb.njit(cache=True, nogil=True)
def solve_step(fac, rhs,  # noqa: C901
               zc, zc_start, zc_len, c_dofs, c_w,
               zd, zd_start, zd_len, g_dd, top, messenger, clamp_static, clamp_k, play_force, has_play, law_offset,
               zt, zt_start, zt_len, g_tt, g_td, tie_kc,
               delta_base, rate_const, alpha, beta, local, pan_c, stop_excess, stop_k, stop_engaged,
               in_c, pen, slack, dt, frozen, saved):  # pragma: no cover - compiled
    """``LinearizedStepper._solve_step`` in one compiled call: the same steps in the same order.

    Forward sweep of ``rhs``; the compliance between the unknowns (contacts ``zc``, slack clamps ``zd``,
    ties, stoppers) from window dot products, the fixed clamp and tie Gram matrices ``g_dd``, ``g_tt`` and
    ``g_td`` (ties against clamps) and the pantograph part ``pan_c``; a tie ``t`` is a slack clamp of
    stiffness ``tie_kc[t]`` whose window is ``zt[2t + 1]`` minus ``zt[2t]`` (``LineCondensation._ties``); the
    active-set laws (:func:`solve_laws`); the window adds and the backward sweep; the clamp check, and the
    step again from the same ``U^-T rhs`` with the new slack set while it changes.
    ``saved`` (at least ``n_c + n_d + 2 n_t`` rows of the window length) keeps the values the window adds
    overwrite, so that a retry restores them exactly. On success ``rhs`` holds the total right-hand side
    (nonlinear forces included) and ``u_out`` the solution.

    Returns
    -------
    nu, delta, in_contact, penetrating, engaged, slack used, new slack, active-set iterations, touching
    steps, dropper retries, status (0: solved; else the status of :func:`solve_laws`, or -1 if the slack
    set does not settle)


    About 135 lines, longer than the code's 80-line rule: it is the numpy solve
    (``condensation.LineCondensation._solve_numpy``) step by step, kept in one piece so that the two read side
    by side; its sweeps, window products and law solve are already helpers.
    """
    n_c = delta_base.shape[0]
    n_d = top.shape[0]
    n_t = tie_kc.shape[0]
    n_st = stop_k.shape[0]
    y = line_forward(fac, rhs)
    delta_rhs = np.empty(n_c)
    for c in range(n_c):
        delta_rhs[c] = delta_base[c] - _window_dot(zc[c], zc_len[c], zc_start[c], y, y.shape[0], 0)
    g_cc = np.empty((n_c, n_c))
    for c1 in range(n_c):
        for c2 in range(c1, n_c):
            g = _window_dot(zc[c1], zc_len[c1], zc_start[c1], zc[c2], zc_len[c2], zc_start[c2])
            g_cc[c1, c2] = g
            g_cc[c2, c1] = g
    slack = slack.copy()
    in_c = in_c.copy()
    pen = pen.copy()
    iterations = 0
    touched = 0
    retries = 0
    saved_start = np.empty(n_c + n_d + 2 * n_t, np.int64)
    saved_len = np.empty(n_c + n_d + 2 * n_t, np.int64)
    for _retry in range(n_d + 2):
        n_saved = 0
        n_sl = 0
        for j in range(n_d):
            if slack[j]:
                n_sl += 1
        sl = np.empty(n_sl, np.int64)
        k = 0
        n_short = 0
        for j in range(n_d):
            if slack[j]:
                sl[k] = j
                k += 1
            elif has_play[j]:
                # a taut dropper that was slack statically: its play's k * play acts as a known force
                saved_start[n_saved], saved_len[n_saved] = zd_start[j], zd_len[j]
                _add_window(y, zd[j], zd_len[j], zd_start[j], play_force[j], saved[n_saved])
                n_saved += 1
                n_short += 1
        delta_star = delta_rhs.copy()
        if n_short:
            for c in range(n_c):
                delta_star[c] = delta_base[c] - _window_dot(zc[c], zc_len[c], zc_start[c], y, y.shape[0], 0)
        t0 = n_c + n_sl  # the ties start here, the stoppers at s1
        s1 = t0 + n_t
        n_u = s1 + n_st
        h = np.zeros((n_u, n_u))
        for c1 in range(n_c):
            for c2 in range(n_c):
                h[c1, c2] = g_cc[c1, c2] + pan_c[c1, c2]
            h[c1, c1] += local[c1]
            for jj in range(n_sl):
                j = sl[jj]
                g = _window_dot(zc[c1], zc_len[c1], zc_start[c1], zd[j], zd_len[j], zd_start[j])
                h[c1, n_c + jj] = g
                h[n_c + jj, c1] = g
            for t in range(n_t):
                g = _tie_dot(zt, zt_len, zt_start, t, zc[c1], zc_len[c1], zc_start[c1])
                h[c1, t0 + t] = g
                h[t0 + t, c1] = g
            for s in range(n_st):
                h[c1, s1 + s] = pan_c[c1, n_c + s]
                h[s1 + s, c1] = pan_c[n_c + s, c1]
        for j1 in range(n_sl):
            for j2 in range(n_sl):
                h[n_c + j1, n_c + j2] = g_dd[sl[j1], sl[j2]]
            for t in range(n_t):
                h[n_c + j1, t0 + t] = g_td[t, sl[j1]]
                h[t0 + t, n_c + j1] = g_td[t, sl[j1]]
        for t1 in range(n_t):
            for t2 in range(n_t):
                h[t0 + t1, t0 + t2] = g_tt[t1, t2]
        for s in range(n_st):
            for s2 in range(n_st):
                h[s1 + s, s1 + s2] = pan_c[n_c + s, n_c + s2]
        t_star = np.empty(n_sl + n_t)
        kc = np.empty(n_sl + n_t)
        for jj in range(n_sl):
            j = sl[jj]
            t_star[jj] = clamp_static[j] + clamp_k[j] * _window_dot(zd[j], zd_len[j], zd_start[j], y, y.shape[0], 0)
            kc[jj] = clamp_k[j]
        for t in range(n_t):
            t_star[n_sl + t] = tie_kc[t] * _tie_dot(zt, zt_len, zt_start, t, y, y.shape[0], 0)
            kc[n_sl + t] = tie_kc[t]
        nu, delta, new_in, new_pen, _touch, engaged, its, tch, status = solve_laws(
            h, delta_star, rate_const, alpha, beta, dt, t_star, kc, stop_excess, stop_k, in_c, pen, stop_engaged,
            frozen)
        iterations += its
        touched += tch
        if status != 0:
            return nu, delta, new_in, new_pen, engaged, slack, slack.copy(), iterations, touched, retries, status
        for q in range(n_c):
            saved_start[n_saved], saved_len[n_saved] = zc_start[q], zc_len[q]
            _add_window(y, zc[q], zc_len[q], zc_start[q], nu[q], saved[n_saved])
            n_saved += 1
        for jj in range(n_sl):
            j = sl[jj]
            saved_start[n_saved], saved_len[n_saved] = zd_start[j], zd_len[j]
            _add_window(y, zd[j], zd_len[j], zd_start[j], nu[n_c + jj], saved[n_saved])
            n_saved += 1
        for p in range(2 * n_t):  # -f on a tie's DOF a (row 2t), +f on b (row 2t + 1)
            f = nu[t0 + p // 2] if p % 2 else -nu[t0 + p // 2]
            saved_start[n_saved], saved_len[n_saved] = zt_start[p], zt_len[p]
            _add_window(y, zt[p], zt_len[p], zt_start[p], f, saved[n_saved])
            n_saved += 1
        u_out = line_backward(fac, y)
        new_slack = np.empty(n_d, np.bool_)
        changed = slack_clamps(u_out, messenger, top, law_offset, clamp_k, slack, new_slack)
        if frozen or not changed:
            for c in range(n_c):
                for i in range(c_dofs.shape[1]):
                    if c_dofs[c, i] >= 0:
                        rhs[c_dofs[c, i]] += nu[c] * c_w[c, i]
            for jj in range(n_sl):
                j = sl[jj]
                rhs[top[j]] -= nu[n_c + jj]
                rhs[messenger[j]] += nu[n_c + jj]
            for j in range(n_d):
                if has_play[j] and not slack[j]:
                    rhs[top[j]] -= play_force[j]
                    rhs[messenger[j]] += play_force[j]
            return nu, delta, new_in, new_pen, engaged, slack, new_slack, iterations, touched, retries, 0
        for q in range(n_saved - 1, -1, -1):
            for i in range(saved_len[q]):
                y[saved_start[q] + i] = saved[q, i]
        slack = new_slack
        in_c = new_in.copy()
        pen = new_pen.copy()
        retries += 1
    return nu, delta, in_c, pen, engaged, slack, slack.copy(), iterations, touched, retries, -1


# ------------------------------------------------------------------------------------------------ wire points
# The per-point geometry a step reads several times per contact pair (the cubic's offset from its chord, the
# smooth wire of the damper's rate, the contact point): as plain Python floats these cost 10-20 us a call,
# mostly numpy's per-call overhead. Each kernel does the arithmetic of its Python original
# (wire_shape.offset_from_chord, wire_shape.smooth_offset, LineSystem.wire_point_m) in the same order and
# without fastmath, with the Hermite offsets compiled from wire_shape.hermite_offsets itself, so it gives the
# same numbers bit for bit (tests/test_wire_points.py).


@nb.njit(cache=True, nogil=True)
def _nodal(dofs, u, out):  # pragma: no cover - compiled
    """``out[i] = u[dofs[i]]``, 0 where ``dofs[i] < 0`` (a constrained DOF)."""
    for i in range(dofs.shape[0]):
        k = dofs[i]
        out[i] = u[k] if k >= 0 else 0.0


@nb.njit(cache=True, nogil=True)
def cubic_offset(node_dofs, axis, length, bend, element, s, u, static):  # pragma: no cover - compiled
    """:meth:`WireShape.offset_m` (``static``) or :meth:`WireShape.displacement_offset_m` (not ``static``):
    the cubic's point at ``s`` on ``element`` minus the displaced chord's (m), (3,)."""
    d = np.empty(12)
    _nodal(node_dofs[element], u, d)
    h10, h11, phi = _hermite_offsets(s)
    e0, e1, e2 = axis[element, 0], axis[element, 1], axis[element, 2]
    length_m = length[element]
    du0, du1, du2 = d[0] - d[6], d[1] - d[7], d[2] - d[8]
    along = du0 * e0 + du1 * e1 + du2 * e2
    r0 = length_m * (h10 * d[3] + h11 * d[9])
    r1 = length_m * (h10 * d[4] + h11 * d[10])
    r2 = length_m * (h10 * d[5] + h11 * d[11])
    b0 = b1 = b2 = c0 = c1 = c2 = 0.0
    if static:
        b0, b1, b2 = bend[element, 0, 0], bend[element, 0, 1], bend[element, 0, 2]
        c0, c1, c2 = bend[element, 1, 0], bend[element, 1, 1], bend[element, 1, 2]
    out = np.empty(3)
    out[0] = h10 * b0 + h11 * c0 + phi * (du0 - along * e0) + r1 * e2 - r2 * e1
    out[1] = h10 * b1 + h11 * c1 + phi * (du1 - along * e1) + r2 * e0 - r0 * e2
    out[2] = h10 * b2 + h11 * c2 + phi * (du2 - along * e2) + r0 * e1 - r1 * e0
    return out


@nb.njit(cache=True, nogil=True)
def _smooth_offset(s, ends, lengths):  # pragma: no cover - compiled
    """:func:`catsim_core.wire_shape.smooth_offset` for ``ends`` (3, 2, 3) and ``lengths`` (3,), (3,)."""
    h10, h11, _ = _hermite_offsets(s)
    h_l, h, h_r = lengths[0], lengths[1], lengths[2]
    out = np.zeros(3)
    left = True
    right = True
    for k in range(3):
        left = left and np.isfinite(ends[0, 1, k] - ends[0, 0, k])
        right = right and np.isfinite(ends[2, 1, k] - ends[2, 0, k])
    if left:
        w_l, w = h * h / (h_l * (h_l + h)), h_l / (h_l + h)
        for k in range(3):
            out[k] = out[k] + h10 * (w_l * (ends[0, 1, k] - ends[0, 0, k]) + (w - 1.0) * (ends[1, 1, k] - ends[1, 0, k]))
    if right:
        w, w_r = h_r / (h + h_r), h * h / (h_r * (h + h_r))
        for k in range(3):
            out[k] = out[k] + h11 * ((w - 1.0) * (ends[1, 1, k] - ends[1, 0, k]) + w_r * (ends[2, 1, k] - ends[2, 0, k]))
    return out


@nb.njit(cache=True, nogil=True)
def sliding_offset(dofs3, static3, lengths3, node_dofs, axis, length, bend, element, s, u, cubic):  # pragma: no cover
    """:meth:`LineSystem.sliding_offset_m` (``cubic``: the line has a :class:`WireShape`, whose arrays
    ``node_dofs``, ``axis``, ``length``, ``bend`` are given), from its ``_sliding_tables`` ``dofs3``, ``static3``,
    ``lengths3`` (m), (3,)."""
    ends = np.empty((3, 2, 3))
    for i in range(3):
        for j in range(2):
            for k in range(3):
                d = dofs3[element, i, j, k]
                disp = u[d] if d >= 0 else 0.0
                x = static3[element, i, j, k]
                if cubic:
                    ends[i, j, k] = np.nan if np.isnan(x) else disp
                else:
                    ends[i, j, k] = x + disp
    out = _smooth_offset(s, ends, lengths3[element])
    if cubic:
        out = out - cubic_offset(node_dofs, axis, length, bend, element, s, u, False)
    return out


@nb.njit(cache=True, nogil=True)
def wire_point(wire_dofs, wire_static, node_dofs, axis, length, bend, element, s, u, cubic):  # pragma: no cover
    """:meth:`LineSystem.wire_point_m` without the worn wire's flat: the chord's point at ``s`` on
    ``element``, displaced by ``u``, plus the cubic's offset when the line has one (``cubic``) (m), (3,)."""
    point = np.empty(3)
    for k in range(3):
        da, db = wire_dofs[element, 0, k], wire_dofs[element, 1, k]
        xa = wire_static[element, 0, k] + (u[da] if da >= 0 else 0.0)
        xb = wire_static[element, 1, k] + (u[db] if db >= 0 else 0.0)
        point[k] = (1.0 - s) * xa + s * xb
    if cubic:
        point = point + cubic_offset(node_dofs, axis, length, bend, element, s, u, True)
    return point


@nb.njit(cache=True, nogil=True)
def cubic_unit_load(node_dofs, axis, length, element, s, normal):  # pragma: no cover - compiled
    """:meth:`LineSystem.contact_element_vector` on the cubic (:func:`catsim_core.wire_shape.unit_load` with
    the constrained DOFs left out): the reduced DOFs (k,) and weights (k,) of a unit force along ``normal``
    at ``s`` on ``element``."""
    r = 1.0 - s
    h10, h11, phi = _hermite_offsets(s)
    n0, n1, n2 = normal[0], normal[1], normal[2]
    e0, e1, e2 = axis[element, 0], axis[element, 1], axis[element, 2]
    length_m = length[element]
    along = n0 * e0 + n1 * e1 + n2 * e2
    a0, a1, a2 = n0 - along * e0, n1 - along * e1, n2 - along * e2
    m0, m1, m2 = (length_m * (e1 * n2 - e2 * n1), length_m * (e2 * n0 - e0 * n2), length_m * (e0 * n1 - e1 * n0))
    w = np.empty(12)
    w[0], w[1], w[2] = r * n0 + phi * a0, r * n1 + phi * a1, r * n2 + phi * a2
    w[3], w[4], w[5] = h10 * m0, h10 * m1, h10 * m2
    w[6], w[7], w[8] = s * n0 - phi * a0, s * n1 - phi * a1, s * n2 - phi * a2
    w[9], w[10], w[11] = h11 * m0, h11 * m1, h11 * m2
    dofs = node_dofs[element]
    k = 0
    for i in range(12):
        if dofs[i] >= 0:
            k += 1
    kept_dofs = np.empty(k, np.int64)
    kept_w = np.empty(k)
    k = 0
    for i in range(12):
        if dofs[i] >= 0:
            kept_dofs[k] = dofs[i]
            kept_w[k] = w[i]
            k += 1
    return kept_dofs, kept_w


@nb.njit(cache=True, nogil=True)
def cubic_load_window(node_dofs, axis, length, element, s, normal, fac, window):  # pragma: no cover - compiled
    """A contact's line vectors in one call: :func:`cubic_unit_load` (the reduced DOFs and weights of a unit
    force along ``normal`` at ``s`` on the cubic of ``element``) and :func:`twisted_window` of that load for the
    window length ``window``, ``(start, z)`` with ``z = F^-1 w`` on its window (``TwistedCholesky.window``).
    Returns ``dofs, weights, start, z``: the numbers of the two calls one after the other."""
    dofs, w = cubic_unit_load(node_dofs, axis, length, element, s, normal)
    start, z = twisted_window(fac, dofs, w, window)
    return dofs, w, start, z


@nb.njit(cache=True, nogil=True)
def pantograph_point_response(node_dofs, elements, s_inv_t, element, r, direction):  # pragma: no cover - compiled
    """A contact's pantograph vectors in one call: the load vector ``a`` (n,) of a unit force along
    ``direction`` (pantograph frame) at ``r`` on panhead element ``element``, and ``b = S_p^-1 a`` (n,).

    ``a`` is :meth:`PantographModel.point_load` added up as ``np.bincount`` adds it (a DOF two nodes share
    gets its weights in the nodes' order); ``b`` is the weights times the rows of ``s_inv_t`` (``S_p^-1``
    transposed, C order) they touch, summed in the same order.
    """
    n = s_inv_t.shape[0]
    a = np.zeros(n)
    b = np.zeros(n)
    for e in range(2):
        coef = 1.0 - r if e == 0 else r
        node = elements[element, e]
        for k in range(3):
            dof = node_dofs[node, k]
            if dof >= 0:
                w = coef * direction[k]
                a[dof] += w
                row = s_inv_t[dof]
                for j in range(n):
                    b[j] += w * row[j]
    return a, b


@nb.njit(cache=True, nogil=True)
def support_uplift_and_dropper_force(u, support, messenger, top, offset, k):  # pragma: no cover - compiled
    """The outputs' line-wide part: ``u`` at each support's DOF (0 where constrained), and each dropper's force
    ``max(offset + k (u[messenger] - u[top]), 0)`` (:meth:`LineSystem.clamp_tension_N`)."""
    uplift = np.empty(support.shape[0])
    for i in range(support.shape[0]):
        uplift[i] = u[support[i]] if support[i] >= 0 else 0.0
    force = np.empty(offset.shape[0])
    for j in range(offset.shape[0]):
        f = offset[j] + k[j] * (u[messenger[j]] - u[top[j]])
        force[j] = 0.0 if f < 0.0 else f  # noqa: FURB136 - as np.maximum(f, 0): NaN stays NaN (a diverged run)
    return uplift, force
