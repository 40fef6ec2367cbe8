"""Penalty contact between contact-wire elements and the panhead's collector strip, searched in 3D.

Contact law (Koyama et al. 2021, eq. 1): ``F = alpha x_r + beta x_r'`` along the contact normal, with the
penetration ``x_r`` (m, positive when the strip is inside the wire). ``alpha`` applies while in contact
(0 on loss); ``beta`` applies only while in contact and moving into the wire (``x_r' > 0``); the force is
never tensile. A step solves the law together with the dropper clamps and the stoppers, in
:func:`catsim_core.solver.active_set.solve_laws`.

Contact pair search (paper, section 3.1, Fig. 5): for a wire element (chord direction ``t_t'``) and a
strip element (chord ``t_p'``) the provisional normal is ``n' = t_t' x t_p'``; both segments are projected
onto the plane normal to ``n'`` and are a contact pair if the projections intersect. The intersection
solves ``A + s (B - A) - (P + r (Q - P)) = g n'`` for the parameters ``s`` (on the wire), ``r`` (on the
strip) and the signed distance ``g`` (wire above strip positive) along ``n'``, oriented upwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactPair:
    """A wire element crossing the strip in projection.

    Attributes
    ----------
    element : int
        Index into the candidate list passed to :func:`find_contact_pairs`.
    s : float
        Position along the wire element, 0..1.
    r : float
        Position along the strip, 0..1.
    normal : ndarray (3,)
        Unit contact normal, pointing from the strip to the wire (upwards).
    gap_m : float
        Signed distance along the normal, wire minus strip: negative means penetration.
    """

    element: int
    s: float
    r: float
    normal: np.ndarray
    gap_m: float


def crossing(ax: float, ay: float, az: float, wx: float, wy: float, wz: float, px: float, py: float, pz: float,
             qx: float, qy: float, qz: float) -> tuple[bool, float, float, float, float, float, float]:
    """The crossing in projection of a wire element (from ``a``, chord ``w``) and a strip element (from ``p``,
    chord ``q``), in scalars (m): ``(crosses, s, r, nx, ny, nz, g)``.

    With ``n`` the unit normal to both chords (upwards), ``g = n . (a - p)`` and the in-plane part gives a
    2x2 system for the positions ``s`` along the wire element and ``r`` along the strip (unclamped).
    ``crosses`` is False for parallel chords (then the rest is meaningless). The one arithmetic of both
    the Python search and the compiled one (``solver._compiled.nearest_pairs`` compiles this function).
    """
    dp2 = qx * qx + qy * qy + qz * qz
    nx, ny, nz = wy * qz - wz * qy, wz * qx - wx * qz, wx * qy - wy * qx
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    dw2 = wx * wx + wy * wy + wz * wz
    if norm <= 1e-12 * math.sqrt(dw2 * dp2):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if nz < 0.0:
        norm = -norm
    nx, ny, nz = nx / norm, ny / norm, nz / norm
    ex, ey, ez = ax - px, ay - py, az - pz
    g = nx * ex + ny * ey + nz * ez
    dx, dy, dz = ex - g * nx, ey - g * ny, ez - g * nz
    # s dw - r dp = -d, projected on dw and dp
    wp = wx * qx + wy * qy + wz * qz
    det = -dw2 * dp2 + wp * wp
    rw = -(dx * wx + dy * wy + dz * wz)
    rp = -(dx * qx + dy * qy + dz * qz)
    return True, (-rw * dp2 + wp * rp) / det, (dw2 * rp - wp * rw) / det, nx, ny, nz, g


def find_contact_pairs(
    wire_a: np.ndarray, wire_b: np.ndarray, strip_a: np.ndarray, strip_b: np.ndarray
) -> list[ContactPair]:
    """All wire elements whose projection crosses the strip's (see module docstring).

    Parameters
    ----------
    wire_a, wire_b : ndarray (k, 3)
        End positions of candidate wire elements (m). Called every step with a handful of candidates, so
        the work is scalar: with ``n`` normal to both chords, ``g = n . (A - P)`` and the in-plane part
        gives a 2x2 system for ``s`` and ``r``.
    strip_a, strip_b : ndarray (3,)
        End positions of the strip element (m).

    Returns
    -------
    list of ContactPair
        Sorted by gap; an intersection exactly at a shared node is reported once.
    """
    px, py, pz = (float(v) for v in strip_a)
    qx, qy, qz = (float(v) - w for v, w in zip(strip_b, (px, py, pz)))
    tol = 1e-9
    pairs: list[ContactPair] = []
    nearest: tuple[float, ContactPair] | None = None
    # Python floats: the loop is scalar, and numpy scalars are several times slower in it
    for i, ((ax, ay, az), (bx, by, bz)) in enumerate(zip(np.asarray(wire_a, float).tolist(),
                                                         np.asarray(wire_b, float).tolist())):
        crosses, s, r, nx, ny, nz, g = crossing(ax, ay, az, bx - ax, by - ay, bz - az, px, py, pz, qx, qy, qz)
        if not crosses:
            continue  # parallel: no crossing in projection
        pair = ContactPair(i, min(max(s, 0.0), 1.0), r, np.array([nx, ny, nz]), g)
        if -tol <= s <= 1.0 + tol and -tol <= r <= 1.0 + tol:
            if pairs and pairs[-1].element == i - 1 and pairs[-1].s == 1.0 and pair.s == 0.0:
                continue  # the same crossing at the shared node
            pairs.append(pair)
        elif -tol <= r <= 1.0 + tol:
            out = max(-s, s - 1.0)
            if nearest is None or out < nearest[0]:
                nearest = (out, pair)
    if not pairs and nearest is not None and nearest[0] < 0.05:
        # At a kinked node the projection planes of the two elements differ, so their intersections can
        # miss each other by a hair: the strip passes "between" the elements. Take the nearest one.
        pairs.append(nearest[1])
    pairs.sort(key=lambda p: p.gap_m)
    return pairs


@dataclass(frozen=True)
class NearestPairs:
    """For each panhead element, the crossing with the smallest gap among the candidate wire elements.

    What :func:`find_contact_pairs` gives first for each panhead element, found for all of them at once.

    Attributes
    ----------
    found : ndarray (m,) bool
        Whether the panhead element has a crossing (or a near miss at a kinked node).
    element : ndarray (m,) int
        Index of the wire element into the candidate list (-1 where not found).
    s, r : ndarray (m,)
        Positions along the wire element (clamped to 0..1) and along the panhead element.
    normal : ndarray (m, 3)
        Unit contact normals, upwards.
    gap_m : ndarray (m,)
        Signed distances along the normals, wire minus panhead element.
    """

    found: np.ndarray
    element: np.ndarray
    s: np.ndarray
    r: np.ndarray
    normal: np.ndarray
    gap_m: np.ndarray


def nearest_contact_pairs(wire_a: np.ndarray, wire_b: np.ndarray, strip_a: np.ndarray,
                          strip_b: np.ndarray) -> NearestPairs:
    """The first pair of :func:`find_contact_pairs` for every panhead element, vectorised.

    The same construction as :func:`find_contact_pairs`, evaluated on the ``(k, m)`` grid of candidate
    wire elements and panhead elements: the search of a 3D panhead with dozens of strip and horn elements
    against a few tens of wire elements then costs a few array operations instead of a Python loop over
    every combination.

    Parameters
    ----------
    wire_a, wire_b : ndarray (k, 3)
        End positions of the candidate wire elements (m).
    strip_a, strip_b : ndarray (m, 3)
        End positions of the panhead contact elements (m).

    Returns
    -------
    NearestPairs
    """
    if len(strip_a) * len(wire_a) <= _SCALAR_SEARCH_MAX:
        return _nearest_by_loop(wire_a, wire_b, strip_a, strip_b)
    tol = 1e-9
    w = (wire_b - wire_a)[:, None, :]  # (k, 1, 3)
    q = (strip_b - strip_a)[None, :, :]  # (1, m, 3)
    n = np.cross(w, q)  # (k, m, 3)
    norm = np.sqrt(np.einsum("kmi,kmi->km", n, n))
    dw2 = np.einsum("kxi,kxi->kx", w, w)  # (k, 1)
    dp2 = np.einsum("xmi,xmi->xm", q, q)  # (1, m)
    crossing = norm > 1e-12 * np.sqrt(dw2 * dp2)  # not parallel
    norm = np.where(n[..., 2] < 0.0, -norm, norm)
    n = n / np.where(crossing, norm, 1.0)[..., None]
    e = wire_a[:, None, :] - strip_a[None, :, :]
    g = np.einsum("kmi,kmi->km", n, e)
    d = e - g[..., None] * n
    wp = np.einsum("kxi,xmi->km", w, q)
    det = -dw2 * dp2 + wp * wp
    det = np.where(crossing, det, 1.0)
    rw = -np.einsum("kmi,kxi->km", d, w)
    rp = -np.einsum("kmi,xmi->km", d, q)
    s = (-rw * dp2 + wp * rp) / det
    r = (dw2 * rp - wp * rw) / det
    r_in = crossing & (r >= -tol) & (r <= 1.0 + tol)
    valid = r_in & (s >= -tol) & (s <= 1.0 + tol)
    # first choice: the valid crossing with the smallest gap (the first of equal ones, as a stable sort)
    best = np.argmin(np.where(valid, g, np.inf), axis=0)
    has_valid = valid.any(axis=0)
    # else the near miss at a kinked node: the strip passes between two elements' projections
    out = np.where(r_in & ~valid, np.maximum(-s, s - 1.0), np.inf)
    near = np.argmin(out, axis=0)
    cols = np.arange(q.shape[1])
    near_ok = ~has_valid & (out[near, cols] < 0.05)
    element = np.where(has_valid, best, np.where(near_ok, near, -1))
    found = has_valid | near_ok
    pick = np.maximum(element, 0)
    return NearestPairs(
        found=found,
        element=element,
        s=np.clip(s[pick, cols], 0.0, 1.0),
        r=r[pick, cols],
        normal=n[pick, cols],
        gap_m=g[pick, cols],
    )


# Below this many (wire, panhead) element combinations the scalar loop beats the array expressions,
# whose fixed cost is a few tens of numpy calls (a lumped strip against ten wire elements, say).
_SCALAR_SEARCH_MAX = 48


def _nearest_by_loop(wire_a: np.ndarray, wire_b: np.ndarray, strip_a: np.ndarray,
                     strip_b: np.ndarray) -> NearestPairs:
    m = len(strip_a)
    found = np.zeros(m, bool)
    element = np.full(m, -1)
    s, r, gap = np.zeros(m), np.zeros(m), np.zeros(m)
    normal = np.zeros((m, 3))
    for j in range(m):
        pairs = find_contact_pairs(wire_a, wire_b, strip_a[j], strip_b[j])
        if pairs:
            p = pairs[0]
            found[j], element[j], s[j], r[j], normal[j], gap[j] = True, p.element, p.s, p.r, p.normal, p.gap_m
    return NearestPairs(found, element, s, r, normal, gap)


class WireIndex:
    """Spatial index of contact-wire elements in plan, for the contact search of every step.

    The static plan bounding box of each element, padded by ``pad_m`` (more than the wire ever moves), is
    registered in a uniform grid of ``cell_m`` cells; a query returns the elements whose padded box overlaps
    the query box. Built once per model; its only mutable part is a small cache of cell unions, derived
    data that a query may refill at any time.

    Parameters
    ----------
    ends_m : ndarray (n_e, 2, 3)
        Static end positions of the elements (m).
    cell_m, pad_m : float
    """

    def __init__(self, ends_m: np.ndarray, cell_m: float = 2.0, pad_m: float = 0.5):
        lo = ends_m[:, :, :2].min(axis=1) - pad_m
        hi = ends_m[:, :, :2].max(axis=1) + pad_m
        self._lo, self._hi, self._cell = lo, hi, cell_m
        cells: dict[tuple[int, int], list[int]] = {}
        i_lo = np.floor(lo / cell_m).astype(int)
        i_hi = np.floor(hi / cell_m).astype(int)
        for e in range(len(ends_m)):
            for ix in range(i_lo[e, 0], i_hi[e, 0] + 1):
                for iy in range(i_lo[e, 1], i_hi[e, 1] + 1):
                    cells.setdefault((ix, iy), []).append(e)
        self._cells = {k: np.array(v, int) for k, v in cells.items()}
        # the union over a range of cells, for the last ranges queried: a panhead stays in the same cells
        # for many steps (this cache is the only mutable part and holds derived data only)
        self._unions: dict[tuple[int, int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def near(self, box_lo: np.ndarray, box_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The elements registered in the cells that ``[box_lo, box_hi]`` (x, y) touches, sorted, (k,), with
        their padded plan boxes' corners, (k, 2) each: :meth:`candidates` before the boxes' own test (which
        the compiled contact search runs itself). The arrays are cached for the last cell ranges: not to be
        changed."""
        c = self._cell
        span = (math.floor(box_lo[0] / c), math.floor(box_hi[0] / c), math.floor(box_lo[1] / c),
                math.floor(box_hi[1] / c))
        hit = self._unions.get(span)
        if hit is None:
            found = [cell for ix in range(span[0], span[1] + 1) for iy in range(span[2], span[3] + 1)
                     if (cell := self._cells.get((ix, iy))) is not None]
            if not found:
                e = np.zeros(0, int)
            else:
                e = np.unique(np.concatenate(found)) if len(found) > 1 else found[0]
            if len(self._unions) > 16:
                self._unions.clear()
            # with the union its elements' boxes, gathered once for the many queries that fall in it
            hit = self._unions[span] = (e, self._lo[e], self._hi[e])
        return hit

    def candidates(self, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
        """Sorted indices of the elements whose padded plan box overlaps ``[box_lo, box_hi]`` (x, y), (k,)."""
        e, lo, hi = self.near(box_lo, box_hi)
        if len(e) == 0:
            return e
        keep = (lo[:, 0] <= box_hi[0]) & (hi[:, 0] >= box_lo[0]) & (lo[:, 1] <= box_hi[1]) & (hi[:, 1] >= box_lo[1])
        return e[keep]
