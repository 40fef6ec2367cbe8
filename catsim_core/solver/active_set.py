"""Active-set solution of the piecewise-linear laws of one step: penalty contact, slack clamps, stoppers.

A step of either stepper reduces the nonlinear elements to a few unknown forces ``nu`` (1 to about 10: the
contact pairs, the slack dropper clamps, the pantograph stoppers) coupled by a small compliance matrix
``H``. Each unknown obeys a law that is linear within a state (in contact or not, approaching or not,
engaged or not); :func:`solve_laws` finds the states that agree with the forces they give.

The function is written in the subset of Python that numba compiles (plain loops, arrays, no sets or
dicts): the compiled kernels (``solver.kernels``, :mod:`catsim_core.solver.kernels`) run it as machine
code, which takes a few microseconds against about a hundred for the same arithmetic as numpy calls on
arrays of three entries, and the numpy kernels run this very source as Python. There is one law, not two.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NOT_FINITE", "NOT_SETTLED", "SETTLED", "solve_laws"]

SETTLED = 0
NOT_SETTLED = 1
NOT_FINITE = 2


# one function whatever its branches: see the docstring (numba compiles this very source)
def solve_laws(h, delta_star, rate_const, alpha, beta, dt, t_star, kc,  # noqa: C901
               stop_excess, stop_k, in_c, pen, engaged, frozen):
    """Active-set solution of the contact, slack-clamp and stopper laws for one step.

    Unknowns ``nu = [lambda (contacts), mu (slack clamps), sigma (stoppers)]`` and the compliance ``H``
    between them (line, pantograph and in-element parts). Contact ``c`` has penetration
    ``delta_c = delta*_c - (H nu)_c`` and rate ``delta_c / dt + e_c``; its force is
    ``alpha delta + beta rate`` while in contact and penetrating, ``alpha delta`` while in contact and
    separating, 0 without contact. A slack clamp carries the correction ``mu_j = T*_j + k_j (H nu)_j``.
    A stopper carries ``sigma_s = k_s (d*_s - d_lim - (H nu)_s)`` while engaged, 0 otherwise.

    The contact law jumps at ``delta = 0`` when the strip approaches (``beta rate > 0``), so the active-set
    iteration can cycle between "in" and "out"; the consistent answer is then the touching state
    ``delta = 0`` with ``0 <= lambda <= beta rate``, which is solved for directly.

    One function of about 180 lines, longer than the code's 80-line rule: the compiled kernels compile this
    very source with numba, and a compiled function can only call compiled helpers, so helpers would need
    numba (or a stand-in decorator) imported for the numpy kernels too. Kept whole, the plain-Python
    implementation stays free of numba.

    Parameters
    ----------
    h : ndarray (n_u, n_u)
        Compliance between the unknowns (m/N), ``n_u = n_c + n_sl + n_st``.
    delta_star, rate_const, alpha, beta : ndarray (n_c,)
        Penetration without the unknown forces (m), the known part of the penetration rate (m/s), the
        contact stiffness (N/m) and damping (N s/m) of each contact pair.
    dt : float
        Time step (s).
    t_star, kc : ndarray (n_sl,)
        Clamp tension without the unknown forces (N) and clamp stiffness (N/m) of each slack clamp. A tie
        (a crossing clamp kept out of the factor, ``condensation.LineCondensation._ties``) comes as one more
        slack clamp, with no static tension and ``kc = -s_stiff k`` (negative).
    stop_excess, stop_k : ndarray (n_st,)
        Stopper travel beyond its limit without the unknown forces (m) and stopper stiffness (N/m).
    in_c, pen : ndarray (n_c,) bool
        Contact states to start from: in contact, penetrating (approaching while in contact).
    engaged : ndarray (n_st,) bool
        Stopper states to start from.
    frozen : bool
        Keep the given contact states (one Newton iteration of the nonlinear mode): the returned contact
        states are the ones the solution implies. Stoppers are always iterated to consistency.

    Returns
    -------
    nu : ndarray (n_u,)
        Forces (N).
    delta : ndarray (n_c,)
        Penetrations (m).
    in_contact, penetrating : ndarray (n_c,) bool
    touching : ndarray (n_c,) bool
        Pairs solved in the touching state.
    engaged : ndarray (n_st,) bool
    iterations : int
        Linear solves made.
    touched : int
        How often the iteration cycled and turned to the touching state.
    status : int
        ``SETTLED``; ``NOT_SETTLED`` if the states did not settle; ``NOT_FINITE`` if an input is NaN or
        infinite (a diverged run; numba's and numpy's linear solvers would treat it differently). The
        caller raises.
    """
    n_c = delta_star.shape[0]
    n_sl = t_star.shape[0]
    n_st = stop_k.shape[0]
    n_u = n_c + n_sl + n_st
    if not (np.isfinite(h).all() and np.isfinite(delta_star).all() and np.isfinite(rate_const).all()
            and np.isfinite(t_star).all() and np.isfinite(stop_excess).all()):
        return (np.zeros(n_u), delta_star.copy(), in_c.copy(), pen.copy(), np.zeros(n_c, dtype=np.bool_),
                engaged.copy(), 0, 0, NOT_FINITE)
    s0 = n_c + n_sl
    in_c = in_c.copy()
    pen = pen.copy()
    engaged = engaged.copy()
    touch = np.zeros(n_c, dtype=np.bool_)
    n_key = 2 * n_c + n_st
    max_it = 4 * (n_c + n_st) + 10
    seen = np.zeros((max_it, n_key), dtype=np.bool_)
    n_seen = 0
    touched = 0
    nu = np.zeros(n_u)
    delta = delta_star.copy()
    new_in = in_c.copy()
    new_pen = pen.copy()
    new_eng = engaged.copy()
    a_mat = np.zeros((n_u, n_u))
    rhs = np.zeros(n_u)
    for it in range(max_it):
        a_mat[:, :] = 0.0
        # contact rows: lambda - kappa delta(nu) = eps, kappa and eps from the state of the pair
        for c in range(n_c):
            if touch[c]:
                # touching rows: delta(nu) = 0
                for k in range(n_u):
                    a_mat[c, k] = h[c, k]
                rhs[c] = delta_star[c]
                continue
            kappa = 0.0
            eps = 0.0
            if in_c[c]:
                kappa = alpha[c]
                if pen[c]:
                    kappa += beta[c] / dt
                    eps = beta[c] * rate_const[c]
            for k in range(n_u):
                a_mat[c, k] = kappa * h[c, k]
            a_mat[c, c] += 1.0
            rhs[c] = eps + kappa * delta_star[c]
        # slack clamp rows: mu - T(nu) = 0
        for j in range(n_c, s0):
            for k in range(n_u):
                a_mat[j, k] = -kc[j - n_c] * h[j, k]
            a_mat[j, j] += 1.0
            rhs[j] = t_star[j - n_c]
        # stopper rows: sigma + k (H nu) = k d* while engaged, sigma = 0 otherwise
        for s in range(s0, n_u):
            ke = stop_k[s - s0] if engaged[s - s0] else 0.0
            for k in range(n_u):
                a_mat[s, k] = ke * h[s, k]
            a_mat[s, s] += 1.0
            rhs[s] = ke * stop_excess[s - s0]
        if n_u:
            nu = np.linalg.solve(a_mat, rhs)
        for s in range(n_st):
            hn = 0.0
            for k in range(n_u):
                hn += h[s0 + s, k] * nu[k]
            new_eng[s] = stop_excess[s] - hn > 0.0
        any_touch = False
        for c in range(n_c):
            any_touch = any_touch or touch[c]
        if any_touch:
            for c in range(n_c):
                if touch[c]:
                    cap = beta[c] * max(rate_const[c], 0.0)
                    nu[c] = min(max(nu[c], 0.0), cap)
            # the other pairs were solved in the states they had: where the touching pairs' forces leave one
            # in another state (a second strip on the wire, a horn), iterate on with the touching pairs held
            others_settled = True
            for c in range(n_c):
                hn = 0.0
                for k in range(n_u):
                    hn += h[c, k] * nu[k]
                delta[c] = 0.0 if touch[c] else delta_star[c] - hn
                if not touch[c]:
                    now_in = delta[c] > 0.0
                    now_pen = now_in and delta[c] / dt + rate_const[c] > 0.0
                    if not frozen and (now_in != in_c[c] or now_pen != pen[c]):
                        others_settled = False
                        in_c[c] = now_in
                        pen[c] = now_pen
                new_in[c] = touch[c] or in_c[c]
                new_pen[c] = pen[c] and not touch[c]
            if others_settled:
                return nu, delta, new_in, new_pen, touch, new_eng, it + 1, touched, SETTLED
            if it == max_it - 1:  # the other pairs keep changing state: not a solution of the laws
                return nu, delta, new_in, new_pen, touch, new_eng, it + 1, touched, NOT_SETTLED
            engaged[:] = new_eng
            continue
        for c in range(n_c):
            hn = 0.0
            for k in range(n_u):
                hn += h[c, k] * nu[k]
            delta[c] = delta_star[c] - hn
            new_in[c] = delta[c] > 0.0
            new_pen[c] = new_in[c] and delta[c] / dt + rate_const[c] > 0.0
        same_eng = True
        for s in range(n_st):
            same_eng = same_eng and new_eng[s] == engaged[s]
        if frozen:
            if same_eng:
                return nu, delta, new_in, new_pen, touch, engaged, it + 1, touched, SETTLED
            engaged[:] = new_eng
            continue
        same = same_eng
        for c in range(n_c):
            same = same and new_in[c] == in_c[c] and new_pen[c] == pen[c]
        if same:
            return nu, delta, in_c, pen, touch, engaged, it + 1, touched, SETTLED
        # a state met before: the iteration cycles; settle the pairs that flip in the touching state
        key = np.empty(n_key, dtype=np.bool_)
        key[:n_c] = new_in
        key[n_c:2 * n_c] = new_pen
        key[2 * n_c:] = new_eng
        for r in range(n_seen):
            met = True
            for k in range(n_key):
                met = met and seen[r, k] == key[k]
            if met:
                for c in range(n_c):
                    touch[c] = new_in[c] != in_c[c]
                touched += 1
                break
        seen[n_seen, :] = key
        n_seen += 1
        in_c[:] = new_in
        pen[:] = new_pen
        engaged[:] = new_eng
    return nu, delta, in_c, pen, touch, engaged, max_it, touched, NOT_SETTLED
