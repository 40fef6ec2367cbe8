"""The contact wire as the panhead slides on it: the beams' cubic between nodes, smooth across them
(``solver.contact_interpolation = "hermite"``, the default), and the smooth wire of the damper's rate.

The alternative (``"chord"``) moves the contact point with the element's chord, the linear interpolation of
the nodal translations (:meth:`catsim_core.solver.system.LineSystem.contact_element_vector`). Here the contact
point's position and velocity come from the elements' shape functions, as the paper describes (Koyama et al.
2021, section 3.1). The contact point lies at ``s`` (0..1) on a contact-wire
element from node ``a`` to node ``b``. Its position is the static shape plus the displacement, both
interpolated with cubic Hermite functions:

* **Displacement**: the beam element's own interpolation (:func:`catsim_core.fem.beam.point_interpolation`):
  linear along the element's axis ``e``, Hermite cubics across it that use the nodal rotations,

      u(s) = (1 - s) u_a + s u_b + phi(s) (I - e e^T)(u_a - u_b) + h [H10(s) theta_a + H11(s) theta_b] x e,

  with ``H10 = s (1 - s)^2``, ``H11 = -s^2 (1 - s)``, ``phi = H10 + H11`` and ``h`` the element length. A
  unit force along the normal ``n`` at ``s`` therefore loads both nodes with forces *and moments*
  (:func:`unit_load`); the same weights make up the point's displacement along ``n`` (virtual work), so
  contact and structure see one shape.
* **Static shape**: the beams' own static cubic (:func:`beam_bends`). A contact wire comes off the drum
  straight (``line.contact_wire_rest_shape = "straight"``, the default), so in the design polyline, whose
  chords meet at corners (about 0.01 rad at a steady arm), every element is bent by the rotations from its
  chord to the wire's tangent at its ends (:func:`rest_rotations`; at a joint the derivative of the parabola
  through the node and its two neighbours). That bending is a load on the installed line
  (:func:`straightening_load`), and the static solve rounds the corners over ``sqrt(EI / T)`` (0.1 m for a
  20 kN contact wire) as far as the mesh resolves it: the wire's tangent at a node is the design joint
  tangent turned by the static nodal rotation. With ``"installed"`` the polyline itself is free of bending,
  and the static shape takes, at every node that joins two contact-wire elements, the parabola's tangent on
  the static polyline (:func:`static_bends`): the corner is then rounded over the two elements beside the
  node, so its curvature doubles when the mesh is halved, and the contact damper answers it (EN 50318's raw
  maximum after a steady arm grew by 25 % from 0.25 to 0.125 m, by 3.6 % with the straight wire; see the
  README's convergence table).

Both parts are a chord (on which the contact search runs) plus an offset that vanishes at the nodes
(:func:`offset_from_chord`), so the search finds the element and ``s`` on chords and the gap is corrected by
the offset along the normal.

**The in-element compliance.** Statically the cubic carries a point force inside the element through the
nodal moments: on the EN 50318 line the point compliance along a 0.25 m element follows the straight line
between its nodes' values to 0.02-0.12 % (``tests/test_wire_shape.py``). Dynamically it does not: the
rotations have next to no inertia, so mid-element the pair sees the wire's quasi-static flexibility, and at
a node only the node's lumped mass. That is the chord's problem with the pointwise string kink (see
:meth:`~catsim_core.solver.system.LineSystem.contact_local_compliance`): the contact damper
(``beta / dt`` = 1e7 N/m) holds the strip on a node's bare mass, and the force chatters near the supports
(session 3's cubic without it: 10 % contact loss on the crossing case, EN 50318's loss not converging).
So the cubic gets the same series compliance as the chord, the element mean of the string's kink
``h / (6 T)``, and the static point compliance is then high by about that (2e-6 m/N for 0.25 m at 20 kN,
against elasticities of about 5e-4 m/N), an error that goes as ``h``.

**The damper's rate** along the contact's path (``solver.contact_rate = "path"``) needs the strip's sliding
along the wire, and takes it on a wire smooth across the nodes: its static part the cubic's, its
displacement the parabola rule on the nodes' translations alone (:func:`smooth_offset`; the rule on the static
nodes would be off the beams' static cubic by up to 4e-5 m on EN 50318). The beam's cubic holds, inside the
element under the force, a bend that stays on the element while the force moves, which would make the rate
ripple along every element.

The contact normal is the chords' (the search's); at a node it turns by the chords' corner, which changes
the force's direction by that angle (about 0.01 rad at a steady arm) but not its size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from catsim_core.fem import beam
from catsim_core.fem.model import beam_dofs

__all__ = ["WireShape", "beam_bends", "hermite_offsets", "joint_neighbours", "offset_from_chord", "rest_rotations",
           "smooth_offset", "static_bends", "straightening_load", "unit_load"]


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
    n0, n1, n2 = normal.tolist()
    e0, e1, e2 = axis.tolist()
    along = n0 * e0 + n1 * e1 + n2 * e2
    a0, a1, a2 = n0 - along * e0, n1 - along * e1, n2 - along * e2  # the normal's part across the element
    # n . (theta x e) = theta . (e x n): the moments' weights
    m0, m1, m2 = (length_m * (e1 * n2 - e2 * n1), length_m * (e2 * n0 - e0 * n2), length_m * (e0 * n1 - e1 * n0))
    r = 1.0 - s
    return np.array([r * n0 + phi * a0, r * n1 + phi * a1, r * n2 + phi * a2, h10 * m0, h10 * m1, h10 * m2,
                     s * n0 - phi * a0, s * n1 - phi * a1, s * n2 - phi * a2, h11 * m0, h11 * m1, h11 * m2])


def offset_from_chord(s: float, bend_m: np.ndarray, axis: np.ndarray, length_m: float,
                      disp: np.ndarray) -> np.ndarray:
    """Position of the point at ``s`` minus the displaced chord's point at ``s`` (m), (3,).

    Parameters
    ----------
    s : float
    bend_m : ndarray (2, 3)
        The static shape's end derivatives minus the static chord, at node a and node b (m;
        :func:`beam_bends` for a straight wire, :func:`static_bends` for ``"installed"``).
    axis : ndarray (3,)
        The element's reference axis.
    length_m : float
        Its reference length (m).
    disp : ndarray (12,)
        The element's nodal DOFs (m, rad): ``ux uy uz rx ry rz`` of node a, then of node b.
    """
    # plain floats: this runs per contact pair several times a step, where numpy's per-call cost dominates
    h10, h11, phi = hermite_offsets(s)
    d = disp.tolist()
    e0, e1, e2 = axis.tolist()
    du0, du1, du2 = d[0] - d[6], d[1] - d[7], d[2] - d[8]
    along = du0 * e0 + du1 * e1 + du2 * e2
    r0, r1, r2 = (length_m * (h10 * d[3 + k] + h11 * d[9 + k]) for k in range(3))
    (b0, b1, b2), (c0, c1, c2) = bend_m.tolist()
    return np.array([h10 * b0 + h11 * c0 + phi * (du0 - along * e0) + r1 * e2 - r2 * e1,
                     h10 * b1 + h11 * c1 + phi * (du1 - along * e1) + r2 * e0 - r0 * e2,
                     h10 * b2 + h11 * c2 + phi * (du2 - along * e2) + r0 * e1 - r1 * e0])


def joint_neighbours(nodes: np.ndarray) -> np.ndarray:
    """Per element, the element that ends at its node a and the one that starts at its node b, (n_e, 2) int;
    -1 where that node is not a joint of exactly one element ending and one starting there (a wire's end, a
    node where wires branch).

    Parameters
    ----------
    nodes : ndarray (n_e, 2) int
        Node indices of the elements, from node a to node b.
    """
    n_nodes = int(nodes.max()) + 1 if len(nodes) else 0
    starts = np.bincount(nodes[:, 0], minlength=n_nodes)
    ends = np.bincount(nodes[:, 1], minlength=n_nodes)
    simple = (starts == 1) & (ends == 1)
    first = np.full(n_nodes, -1)
    first[nodes[:, 0]] = np.arange(len(nodes))
    last = np.full(n_nodes, -1)
    last[nodes[:, 1]] = np.arange(len(nodes))
    out = np.full((len(nodes), 2), -1)
    a, b = nodes[:, 0], nodes[:, 1]
    out[:, 0] = np.where(simple[a], last[a], -1)
    out[:, 1] = np.where(simple[b], first[b], -1)
    return out


def smooth_offset(s: float, ends_m: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """The smooth wire through the nodes' positions at ``s`` minus the chord's point there (m), (3,).

    The wire is the cubic through the nodes whose tangent at a joint is the parabola's through the joint and
    its two neighbours (:func:`static_bends`'s rule, here for any positions): it uses translations only, so a
    contact force's own bend inside its element (which the beam's cubic carries through the nodal rotations)
    is not part of it.

    Parameters
    ----------
    s : float
        Position on the element (0..1).
    ends_m : ndarray (3, 2, 3)
        End positions of the element on the left of node a, of the element, and of the element on the right
        of node b (m); a row of NaN where there is no such neighbour (the end keeps the chord's tangent).
    lengths_m : ndarray (3,)
        Their reference lengths (m), which weigh the tangents (fixed, so the offset is affine in the positions).
    """
    h10, h11, _ = hermite_offsets(s)
    chord = (ends_m[:, 1] - ends_m[:, 0]).tolist()
    h_l, h, h_r = lengths_m.tolist()
    mid = chord[1]
    out = [0.0, 0.0, 0.0]
    if all(math.isfinite(x) for x in chord[0]):  # the tangent at node a, with the element on its left
        w_l, w = h * h / (h_l * (h_l + h)), h_l / (h_l + h)
        out = [o + h10 * (w_l * cl + (w - 1.0) * c) for o, cl, c in zip(out, chord[0], mid)]
    if all(math.isfinite(x) for x in chord[2]):  # the tangent at node b, with the element on its right
        w, w_r = h_r / (h + h_r), h * h / (h_r * (h + h_r))
        out = [o + h11 * ((w - 1.0) * c + w_r * cr) for o, c, cr in zip(out, mid, chord[2])]
    return np.array(out)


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
    after = joint_neighbours(nodes)[:, 1]
    left = np.flatnonzero(after >= 0)  # every joint once: the element ending there and the one starting there
    right = after[left]
    h_l, h_r = length[left][:, None], length[right][:, None]
    tangent = (h_r * chord[left] / h_l + h_l * chord[right] / h_r) / (h_l + h_r)
    bend[left, 1] = h_l * tangent - chord[left]
    bend[right, 0] = h_r * tangent - chord[right]
    return bend


def rest_rotations(nodes: np.ndarray, positions_m: np.ndarray) -> np.ndarray:
    """Per element, the rotation from its chord to the wire's tangent at both ends in the design state, (n_e, 2, 3)
    (rad, global components): ``e x t`` with ``e`` the chord's direction and ``t`` :func:`static_bends`'s joint
    tangent; zero at a wire's end or where wires branch.

    A straight wire (``line.contact_wire_rest_shape = "straight"``) carries in the design state the bending of
    these end rotations: :func:`straightening_load`.

    Parameters
    ----------
    nodes : ndarray (n_e, 2) int
    positions_m : ndarray (n_e, 2, 3)
        Design positions of both ends (m).
    """
    chord = positions_m[:, 1] - positions_m[:, 0]
    length = np.linalg.norm(chord, axis=1)[:, None]
    # the chord's own part of the tangent (e x e) drops out; what is left is the bend across the element
    return np.cross((chord / length)[:, None, :], static_bends(nodes, positions_m)) / length[:, :, None]


def straightening_load(nodes: np.ndarray, positions_m: np.ndarray, ei_2_Nm2: np.ndarray, ei_3_Nm2: np.ndarray,
                       gj_Nm2: np.ndarray, n_dof: int) -> np.ndarray:
    """The nodal load that makes a wire's bending-free shape straight instead of its design polyline, (n_dof,)
    (N, N m).

    The beams' bending is linear in the displacement from the design state, in which every element is straight
    along its chord (:mod:`catsim_core.fem.beam`): by itself, that makes the design polyline, corners included,
    free of bending. A wire comes off the drum straight, so in the design state each element is bent by the
    rotations from its chord to the wire's tangent at its ends (:func:`rest_rotations`), and its bending
    forces are ``-K_b (u + d)`` with ``d`` those rotations: the constant part ``-K_b d``, summed over the
    elements, is this load. It sums to no net force or moment (each element's is in equilibrium by itself);
    under it the static solve rounds the corners at steady arms and droppers over about ``sqrt(EI / T)``, as
    far as the mesh resolves it. Which common tangent a joint takes does not matter: the joint's rotation
    takes up the difference.

    Parameters
    ----------
    nodes : ndarray (n_e, 2) int
        The wire's elements, from node a to node b (global node numbers).
    positions_m : ndarray (n_e, 2, 3)
        Design positions of both ends (m).
    ei_2_Nm2, ei_3_Nm2, gj_Nm2 : ndarray (n_e,)
        Bending and torsional stiffness (N m^2).
    n_dof : int
    """
    _, _, k = beam.bending_torsion_stiffness_global(positions_m[:, 0], positions_m[:, 1], ei_2_Nm2, ei_3_Nm2, gj_Nm2)
    d = np.zeros((len(nodes), 12))
    rot = rest_rotations(nodes, positions_m)
    d[:, 3:6], d[:, 9:12] = rot[:, 0], rot[:, 1]
    out = np.zeros(n_dof)
    np.add.at(out, beam_dofs(nodes).ravel(), -np.einsum("nij,nj->ni", k, d).ravel())
    return out


def beam_bends(rotations: np.ndarray, axis: np.ndarray, length_m: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """The beams' own static shape as :func:`static_bends` gives it, for a straight wire: end derivatives minus
    the static chord, (n_e, 2, 3) (m).

    With the design tangent's rotation ``d`` (:func:`rest_rotations`) and the static displacement's nodal
    rotation ``theta`` and translations ``u``, the beam's cubic has at each end the derivative (with respect to
    ``s``) of the chord plus ``h (d + theta) x e - (I - e e^T)(u_b - u_a)`` (:func:`offset_from_chord`'s
    displacement part, differentiated at ``s = 0`` and ``s = 1``).

    Parameters
    ----------
    rotations : ndarray (n_e, 2, 3)
        :func:`rest_rotations` (rad).
    axis : ndarray (n_e, 3)
        The elements' reference axes (unit).
    length_m : ndarray (n_e,)
        Their reference lengths (m).
    disp : ndarray (n_e, 12)
        The static displacement of their nodal DOFs (m, rad).
    """
    du = disp[:, 6:9] - disp[:, 0:3]
    across = du - np.sum(du * axis, axis=1)[:, None] * axis
    theta = rotations + np.stack([disp[:, 3:6], disp[:, 9:12]], axis=1)
    return length_m[:, None, None] * np.cross(theta, axis[:, None, :]) - across[:, None, :]


@dataclass(frozen=True)
class WireShape:
    """The contact wires' cubic, per contact-wire element (the order of ``LineSystem.wire_dofs``).

    Attributes
    ----------
    node_dofs : ndarray (n_e, 12) int
        Reduced DOFs (``ux uy uz rx ry rz`` of node a, then node b) of every element (-1 where constrained).
    axis : ndarray (n_e, 3)
        Reference axis of every element (unit; the beam's local ``e1``).
    length_m : ndarray (n_e,)
        Reference length of every element (m): the length of its shape functions.
    bend_m : ndarray (n_e, 2, 3)
        The static shape's end derivatives minus the static chord at both ends (m; :func:`beam_bends` for a
        straight wire, :func:`static_bends` for ``"installed"``; ``model._contact_wire_bends``).
    """

    node_dofs: np.ndarray
    axis: np.ndarray
    length_m: np.ndarray
    bend_m: np.ndarray

    def unit_load(self, element: int, s: float, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reduced DOFs and weights of a unit force along ``normal`` at ``s`` on ``element`` (:func:`unit_load`,
        constrained DOFs left out): (k,) int and (k,) (N/N, N m/N)."""
        w = unit_load(s, normal, self.axis[element], float(self.length_m[element]))
        dofs = self.node_dofs[element]
        keep = dofs >= 0
        return dofs[keep], w[keep]

    def offset_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """The wire's point at ``s`` minus the displaced chord's point there (m), (3,), for the line
        displacement ``u`` (n,)."""
        return self._offset(element, s, u, self.bend_m[element])

    def displacement_offset_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """:meth:`offset_m` less its static part: the displacement's own cubic offset from its chord (m), (3,)."""
        return self._offset(element, s, u, _NO_BEND)

    def _offset(self, element: int, s: float, u: np.ndarray, bend_m: np.ndarray) -> np.ndarray:
        d = self.node_dofs[element]
        disp = np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
        return offset_from_chord(s, bend_m, self.axis[element], float(self.length_m[element]), disp)


_NO_BEND = np.zeros((2, 3))
