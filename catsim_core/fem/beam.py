"""Three-dimensional two-node beam element with 6 DOF per node, vectorised over elements.

Degrees of freedom, per node and in this order: ``ux, uy, uz, rx, ry, rz`` (translations in m,
rotations in rad, right-handed, global axes X running, Y lateral, Z vertical). An element's 12 DOFs are
node ``i``'s six followed by node ``j``'s six.

The element splits its internal force in two parts (the usual "cable + beam" split for pre-tensioned
wires):

* **Axial (cable) action, geometrically exact.** The axial force is
  ``N = EA (l - L0) / L0`` with ``l`` the current chord length and ``L0`` the unstressed length, acting
  along the current chord. Its tangent is ``EA/L0 e e^T + N/l (I - e e^T)``; the second term is the
  geometric (tension) stiffness that makes a taut wire a string.
* **Bending and torsion, linear** about the element's reference frame (Euler-Bernoulli, no shear
  deformation): the standard 12x12 stiffness with ``EA`` removed. Valid for the small rotations of
  contact lines (slopes below about 0.1 rad).

The chord carries the tension's stiffness on the translations only, so a tensioned element's rotations
would feel EI alone. :func:`tension_rotation_stiffness_local` is the rest of the consistent geometric
stiffness (the axial force on the element's cubic); the line's operators add it, linear about the static
state, as a beam-column's (``solver.tension_stiffness``; catsim_core/fem/model.py).

Mass is lumped (diagonal): half the element mass on each node's translations, ``m L^2 / 78`` on each
bending rotation (HRZ lumping of the consistent matrix) and ``m r_p^2 / 2`` on torsion, where
``r_p^2 = I_p / A``. A diagonal mass makes the per-step products with M free.

Reference: Przemieniecki, *Theory of Matrix Structural Analysis* (1968), ch. 5 (beam stiffness);
Hinton, Rock and Zienkiewicz, Earthquake Eng. Struct. Dyn. 4 (1976) (HRZ lumping).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "bar_forces",
    "bar_tangent",
    "bending_torsion_stiffness_global",
    "bending_torsion_stiffness_local",
    "element_frames",
    "lumped_mass",
    "point_interpolation",
    "tension_rotation_stiffness_local",
    "to_global",
]


def element_frames(x_i: np.ndarray, x_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chord length and local frame of each element.

    Parameters
    ----------
    x_i, x_j : ndarray, shape (n, 3)
        Node positions (m).

    Returns
    -------
    length : ndarray, shape (n,)
        Chord length (m).
    frame : ndarray, shape (n, 3, 3)
        Rows are the local axes e1 (along the chord), e2, e3. e3 is the component of global Z normal to
        e1 (so e3 points "up" for wires); for elements within 25 degrees of vertical (droppers) the
        global X axis is used instead, so e3 then points along the running direction and e2 sideways.
    """
    d = x_j - x_i
    length = np.linalg.norm(d, axis=1)
    e1 = d / length[:, None]
    ref = np.tile(np.array([0.0, 0.0, 1.0]), (len(d), 1))
    steep = np.abs(e1[:, 2]) > np.cos(np.radians(25.0))
    ref[steep] = np.array([1.0, 0.0, 0.0])
    e3 = ref - np.sum(ref * e1, axis=1)[:, None] * e1
    e3 /= np.linalg.norm(e3, axis=1)[:, None]
    e2 = np.cross(e3, e1)
    return length, np.stack([e1, e2, e3], axis=1)


def bending_torsion_stiffness_local(
    length: np.ndarray, ei_2: np.ndarray, ei_3: np.ndarray, gj: np.ndarray
) -> np.ndarray:
    """Local 12x12 stiffness of bending (two planes) and torsion, axial terms excluded.

    Parameters
    ----------
    length : ndarray, shape (n,)
        Element length (m).
    ei_2, ei_3 : ndarray, shape (n,)
        Bending stiffness (N m^2) about local axis e2 (deflection along e3) and about e3 (deflection
        along e2).
    gj : ndarray, shape (n,)
        Torsional stiffness (N m^2).

    Returns
    -------
    ndarray, shape (n, 12, 12)
        Local stiffness (N/m, N, N m) for local DOFs ``u1 u2 u3 r1 r2 r3`` of node i then node j.
    """
    n = len(length)
    L = length
    k = np.zeros((n, 12, 12))
    # Deflection along e2 with rotation about e3 (DOFs 1, 5, 7, 11).
    a = 12 * ei_3 / L**3
    b = 6 * ei_3 / L**2
    c = 4 * ei_3 / L
    d = 2 * ei_3 / L
    idx = (1, 5, 7, 11)
    block = np.array([[a, b, -a, b], [b, c, -b, d], [-a, -b, a, -b], [b, d, -b, c]])
    for p in range(4):
        for q in range(4):
            k[:, idx[p], idx[q]] = block[p, q]
    # Deflection along e3 with rotation about e2 (DOFs 2, 4, 8, 10); the sign of the coupling flips
    # because a positive rotation about e2 turns e3 towards e1 (dw/dx = -r2).
    a = 12 * ei_2 / L**3
    b = 6 * ei_2 / L**2
    c = 4 * ei_2 / L
    d = 2 * ei_2 / L
    idx = (2, 4, 8, 10)
    block = np.array([[a, -b, -a, -b], [-b, c, b, d], [-a, b, a, b], [-b, d, b, c]])
    for p in range(4):
        for q in range(4):
            k[:, idx[p], idx[q]] = block[p, q]
    t = gj / L
    k[:, 3, 3] = t
    k[:, 9, 9] = t
    k[:, 3, 9] = -t
    k[:, 9, 3] = -t
    return k


def tension_rotation_stiffness_local(n_ax: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Local 12x12 stiffness of an axial force on the element's cubic, less the chord's part (the string's).

    The consistent geometric stiffness of a beam under axial force ``N`` (the variation of
    ``N / 2 int w'^2 dx`` over the cubic shape functions) is, per bending plane and for the DOFs
    ``(w_i, theta_i, w_j, theta_j)`` with ``theta = dw/dx``,

        N / (30 L) [[36, 3L, -36, 3L], [3L, 4L^2, -3L, -L^2], [-36, -3L, 36, -3L], [3L, -L^2, -3L, 4L^2]].

    The chord's tangent (:func:`bar_tangent`) already holds the string's ``N / L`` on the translations, which
    is the matrix's 30 of 36; this returns the rest, which ties the rotations to the tension. Without it a
    mesh of tensioned beams is more compliant than the beam-column by an amount that falls as ``h^2``
    (tests/test_physics_beam.py). Torsion's Wagner term (``N I_p / (A L)``) is left out: on the EN 50318
    contact wire it is 0.3 % of GJ / L (20 kN, ``I_p / A`` = 2.2e-5 m^2, GJ 150 N m^2).

    Parameters
    ----------
    n_ax : ndarray, shape (n,)
        Axial force (N, tension positive).
    length : ndarray, shape (n,)
        Element length (m).

    Returns
    -------
    ndarray, shape (n, 12, 12)
        Local stiffness (N/m, N, N m) for local DOFs ``u1 u2 u3 r1 r2 r3`` of node i then node j; the plane of
        e3 and ``r2`` has its coupling terms' signs flipped as in :func:`bending_torsion_stiffness_local`.
    """
    L = length
    k = np.zeros((len(L), 12, 12))
    c = n_ax / (30.0 * L)
    for idx, sign in (((1, 5, 7, 11), 1.0), ((2, 4, 8, 10), -1.0)):
        b = sign * 3.0 * L
        six = np.full_like(L, 6.0)
        block = np.array([[six, b, -six, b], [b, 4.0 * L**2, -b, -(L**2)], [-six, -b, six, -b],
                          [b, -(L**2), -b, 4.0 * L**2]])
        for p in range(4):
            for q in range(4):
                k[:, idx[p], idx[q]] = c * block[p, q]
    return k


def bending_torsion_stiffness_global(
    x_i: np.ndarray, x_j: np.ndarray, ei_2: np.ndarray, ei_3: np.ndarray, gj: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chord length, local frame and global bending + torsion stiffness of elements from ``x_i`` to ``x_j``:
    :func:`element_frames`, :func:`bending_torsion_stiffness_local` and :func:`to_global` in one.

    Returns
    -------
    length : ndarray, shape (n,)
    frame : ndarray, shape (n, 3, 3)
    k_global : ndarray, shape (n, 12, 12)
    """
    length, frame = element_frames(x_i, x_j)
    return length, frame, to_global(bending_torsion_stiffness_local(length, ei_2, ei_3, gj), frame)


def to_global(k_local: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Rotate element matrices from local to global axes: ``T^T k T`` with ``T = diag(R, R, R, R)``.

    Parameters
    ----------
    k_local : ndarray, shape (n, 12, 12)
    frame : ndarray, shape (n, 3, 3)
        Rows e1, e2, e3 (the rotation R from global to local components).

    Returns
    -------
    ndarray, shape (n, 12, 12)
    """
    n = len(frame)
    t = np.zeros((n, 12, 12))
    for b in range(4):
        t[:, 3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = frame
    return np.einsum("nki,nkl,nlj->nij", t, k_local, t, optimize=True)


def bar_forces(
    chord: np.ndarray, rest_length: np.ndarray, ea: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axial force of the geometrically exact bar part.

    Parameters
    ----------
    chord : ndarray, shape (n, 3)
        Current chord vector from node i to node j (m). Callers form it as the reference chord plus the
        difference of the nodal displacements, never as a difference of absolute positions: far from the
        origin the rounding of absolute coordinates would leave a force of ``|X| eps EA / L0``.
    rest_length : ndarray, shape (n,)
        Unstressed length L0 (m).
    ea : ndarray, shape (n,)
        Axial stiffness (N).

    Returns
    -------
    axial_force : ndarray, shape (n,)
        N (N), tension positive.
    direction : ndarray, shape (n, 3)
        Unit chord vector e from i to j.
    length : ndarray, shape (n,)
        Current chord length (m).

    Notes
    -----
    The internal force on node j is ``-N e`` and on node i ``+N e`` (tension pulls the ends together).
    """
    length = np.sqrt(np.einsum("ij,ij->i", chord, chord))
    e = chord / length[:, None]
    axial_force = ea * (length - rest_length) / rest_length
    return axial_force, e, length


def bar_tangent(
    axial_force: np.ndarray, direction: np.ndarray, length: np.ndarray, rest_length: np.ndarray, ea: np.ndarray
) -> np.ndarray:
    """3x3 tangent block ``K_b = EA/L0 e e^T + N/l (I - e e^T)`` of the bar part.

    The element's translational tangent is ``[[K_b, -K_b], [-K_b, K_b]]``.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        (N/m).
    """
    eet = direction[:, :, None] * direction[:, None, :]
    eye = np.eye(3)[None]
    return (ea / rest_length)[:, None, None] * eet + (axial_force / length)[:, None, None] * (eye - eet)


def lumped_mass(
    length: np.ndarray, frame: np.ndarray, mass_per_length: np.ndarray, polar_radius_sq: np.ndarray
) -> np.ndarray:
    """Diagonal lumped mass of each element's two nodes, in global axes.

    Parameters
    ----------
    length : ndarray, shape (n,)
        (m)
    frame : ndarray, shape (n, 3, 3)
        Local axes as rows.
    mass_per_length : ndarray, shape (n,)
        (kg/m)
    polar_radius_sq : ndarray, shape (n,)
        I_p / A (m^2), torsional radius of gyration squared.

    Returns
    -------
    ndarray, shape (n, 6)
        Diagonal mass of one node (kg, kg m^2); both nodes receive the same values.

    Notes
    -----
    The rotational inertia tensor ``J_b (I - e1 e1^T) + J_t e1 e1^T`` is reduced to its diagonal in
    global axes to keep M diagonal; for wires along X this is exact to the square of their slope.
    """
    m = mass_per_length * length
    out = np.empty((len(length), 6))
    out[:, :3] = (0.5 * m)[:, None]
    j_bend = m * length**2 / 78.0
    j_tors = 0.5 * m * polar_radius_sq
    e1 = frame[:, 0, :]
    out[:, 3:] = j_bend[:, None] * (1.0 - e1**2) + j_tors[:, None] * e1**2
    return out


def point_interpolation(frame: np.ndarray, length: float, xi: float) -> np.ndarray:
    """Global displacement of a point inside one element from its 12 nodal DOFs.

    Axial displacement is interpolated linearly, transverse displacements with Hermite cubics that use
    the nodal rotations, so a contact point moves consistently with the element's bending.

    Parameters
    ----------
    frame : ndarray, shape (3, 3)
        Local axes of the element (rows).
    length : float
        Element length (m).
    xi : float
        Position along the element, 0 at node i, 1 at node j.

    Returns
    -------
    ndarray, shape (3, 12)
        Matrix P with ``u_point = P @ d_element`` (global components). ``P.T @ f`` is the consistent
        nodal load of a point force ``f`` (forces and moments).
    """
    n1 = 1 - 3 * xi**2 + 2 * xi**3
    n2 = (xi - 2 * xi**2 + xi**3) * length
    n3 = 3 * xi**2 - 2 * xi**3
    n4 = (-(xi**2) + xi**3) * length
    phi = np.zeros((3, 12))
    phi[0, 0] = 1 - xi
    phi[0, 6] = xi
    # local 2: v = N1 v_i + N2 r3_i + N3 v_j + N4 r3_j
    phi[1, 1], phi[1, 5], phi[1, 7], phi[1, 11] = n1, n2, n3, n4
    # local 3: w = N1 w_i - N2 r2_i + N3 w_j - N4 r2_j
    phi[2, 2], phi[2, 4], phi[2, 8], phi[2, 10] = n1, -n2, n3, -n4
    t = np.zeros((12, 12))
    for b in range(4):
        t[3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = frame
    return frame.T @ phi @ t
