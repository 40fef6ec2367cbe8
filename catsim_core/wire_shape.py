"""The contact wire as the panhead slides on it: the beams' cubic between nodes, smooth across them.

The contact point of a pair lies at ``s`` (0..1) on a contact-wire element from node ``a`` to node ``b``.
Its position is the static shape plus the displacement, both interpolated with cubic Hermite functions
(Koyama et al. 2021 take the contact point's position and velocity from the elements' shape functions):

* **Displacement**: the beam element's own interpolation (:func:`catsim_core.fem.beam.point_interpolation`):
  linear along the element's axis ``e``, Hermite cubics across it that use the nodal rotations,

      u(s) = (1 - s) u_a + s u_b + phi(s) (I - e e^T)(u_a - u_b) + h [H10(s) theta_a + H11(s) theta_b] x e,

  with ``H10 = s (1 - s)^2``, ``H11 = -s^2 (1 - s)``, ``phi = H10 + H11`` and ``h`` the element length. A
  unit force along the normal ``n`` at ``s`` therefore loads both nodes with forces *and moments*
  (:func:`unit_load`); the same weights make up the point's displacement along ``n`` (virtual work), so
  contact and structure see one shape.
* **Static shape**: the nodes' static positions ``X`` with, at every node that joins two contact-wire
  elements, one tangent for both (the derivative of the parabola through the node and its two
  neighbours). The line's unstressed shape is the polyline through its nodes (its design heights and the
  droppers' pull at dropper points, the steady arms' pull at supports), so the elements meet at corners:
  at a steady arm the slope changes by about 0.01 rad. A real wire rounds such a corner off over about
  ``sqrt(EI / T)`` (0.1 m for a 20 kN contact wire); the common tangent rounds it over the two
  elements beside the node, which is as fine as the mesh can show, and converges with it. Without it a
  panhead crossing a node meets a jump of the wire's slope, that is of its own vertical speed (``V``
  times the corner), once per element: a force ripple at the element-passing frequency ``V / h``.

Both parts are a chord (the linear interpolation of the nodes, on which the contact search runs) plus an
offset that vanishes at the nodes (:func:`offset_from_chord`), so the search finds the element and ``s``
on chords and the gap is corrected by the offset along the normal.

Why no in-element compliance is added: the beam's cubic already carries a point force inside the element
through the nodal moments. On the EN 50318 line the static point compliance along a 0.25 m element departs
from the straight line between its nodes' values by 0.02-0.12 % with these weights, against 0.23-0.42 %
for the chord with a taut string's kink ``s (1 - s) h / T`` and 0.46-0.86 % for the chord alone
(``tests/test_wire_shape.py``): either would make the contact stiffness ripple at ``V / h``.

The contact normal is the chords' (the search's); at a node it turns by the chords' corner, which changes
the force's direction by that angle (about 0.01 rad at a steady arm) but not its size.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hermite_offsets", "offset_from_chord", "static_bends", "unit_load"]


def hermite_offsets(s: float) -> tuple[float, float, float]:
    """The cubic's offsets from the chord at ``s``: ``(H10, H11, phi)`` (dimensionless, see the module)."""
    r = 1.0 - s
    h10 = s * r * r
    h11 = -s * s * r
    return h10, h11, h10 + h11


def unit_load(s: float, normal: np.ndarray, axis: np.ndarray, length_m: float) -> np.ndarray:
    """Nodal loads of a unit force along ``normal`` at ``s`` on an element with axis ``axis``, (12,).

    Parameters
    ----------
    s : float
        Position on the element (0 at node a, 1 at node b).
    normal, axis : ndarray (3,)
        Unit force direction and the element's reference axis (global components).
    length_m : float
        The element's reference length (m).

    Returns
    -------
    ndarray (12,)
        Forces (N/N) on ``ux, uy, uz`` and moments (N m/N) on ``rx, ry, rz`` of node a, then node b: the
        consistent load of :func:`catsim_core.fem.beam.point_interpolation` (``P^T n``). They are also the
        weights with which the nodal DOFs make up the point's displacement along ``normal``.
    """
    h10, h11, phi = hermite_offsets(s)
    across = normal - (normal @ axis) * axis
    moment = np.cross(axis, normal) * length_m  # n . (theta x e) = theta . (e x n)
    out = np.empty(12)
    out[0:3] = (1.0 - s) * normal + phi * across
    out[3:6] = h10 * moment
    out[6:9] = s * normal - phi * across
    out[9:12] = h11 * moment
    return out


def offset_from_chord(s: float, bend_m: np.ndarray, axis: np.ndarray, length_m: float,
                      disp: np.ndarray) -> np.ndarray:
    """Position of the point at ``s`` minus the displaced chord's point at ``s`` (m), (3,).

    Parameters
    ----------
    s : float
    bend_m : ndarray (2, 3)
        The static shape's end derivatives minus the static chord, at node a and node b (m;
        :func:`static_bends`).
    axis : ndarray (3,)
        The element's reference axis.
    length_m : float
        Its reference length (m).
    disp : ndarray (12,)
        The element's nodal DOFs (m, rad): ``ux uy uz rx ry rz`` of node a, then of node b.
    """
    h10, h11, phi = hermite_offsets(s)
    du = disp[0:3] - disp[6:9]
    across = du - (du @ axis) * axis
    rot = length_m * (h10 * disp[3:6] + h11 * disp[9:12])
    return h10 * bend_m[0] + h11 * bend_m[1] + phi * across + np.cross(rot, axis)


def static_bends(nodes: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    """Per element, the static shape's end derivatives (with respect to ``s``) minus the chord, (n_e, 2, 3).

    At a node shared by exactly one element ending there and one starting there, both take the tangent of
    the parabola through the node and its neighbours, ``t = (h_r c_l / h_l + h_l c_r / h_r) / (h_l + h_r)``
    with the chords ``c`` and lengths ``h`` on the left and right; the end derivative of an element is its
    length times ``t``. Elsewhere (a wire's end, a node where wires branch) the element keeps its chord
    there (offset 0).

    Parameters
    ----------
    nodes : ndarray (n_e, 2) int
        Node indices of the elements, from node a to node b.
    positions_m : ndarray (n_e, 2, 3)
        Static positions of both ends (m).
    """
    chord = positions_m[:, 1] - positions_m[:, 0]
    length = np.linalg.norm(chord, axis=1)
    bend = np.zeros((len(nodes), 2, 3))
    n_nodes = int(nodes.max()) + 1 if len(nodes) else 0
    starts = np.bincount(nodes[:, 0], minlength=n_nodes)
    ends = np.bincount(nodes[:, 1], minlength=n_nodes)
    first = np.full(n_nodes, -1)
    first[nodes[:, 0]] = np.arange(len(nodes))
    last = np.full(n_nodes, -1)
    last[nodes[:, 1]] = np.arange(len(nodes))
    joint = np.flatnonzero((starts == 1) & (ends == 1))
    left, right = last[joint], first[joint]
    h_l, h_r = length[left][:, None], length[right][:, None]
    tangent = (h_r * chord[left] / h_l + h_l * chord[right] / h_r) / (h_l + h_r)
    bend[left, 1] = h_l * tangent - chord[left]
    bend[right, 0] = h_r * tangent - chord[right]
    return bend
