"""The finite-element structure: plain arrays of nodes, beams, springs and masses, and its assembly.

A :class:`Structure` is immutable. Node ``k`` owns global DOFs ``6k .. 6k+5`` (``ux uy uz rx ry rz``);
the layout that builds a structure numbers nodes station by station along the line, so the assembled
matrices are banded in node order; :meth:`Structure.band_equations` gives the equation order the
solvers use, the same with each dropper top's DOFs split around its station for a narrower band.

Sign convention: :func:`element_forces` returns the forces the beams and springs exert **on** the nodes,
so the equation of motion reads ``M a + C v = f_elements(u) + f_external`` and the tangent stiffness is
``K = -d f_elements / d u``. Displacements ``u`` are measured from the reference (design) positions.

Springs join node ``a`` to node ``b`` (or to the ground when ``b == -1``) with three translational
stiffnesses in global axes. The force on ``a`` is ``k (u_b - u_a) + preload``; ``preload`` is the force
the spring carries in the reference configuration (a dropper clamp's tension, a support's reaction).
Springs flagged ``slack_z`` carry no vertical force once that force would turn negative (dropper clamps
that lift off the messenger); they are linear elsewhere, and the solvers treat the slack part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from catsim_core.fem import beam

DOF_PER_NODE = 6


@dataclass(frozen=True)
class BeamSet:
    """Beam elements, all arrays of length n_beams (SI units).

    Attributes
    ----------
    nodes : ndarray (n, 2) int
    rest_length_m : ndarray (n,)
        Unstressed length L0 of the axial (cable) part.
    ea_N, ei_2_Nm2, ei_3_Nm2, gj_Nm2 : ndarray (n,)
        Axial, bending (about local e2, e3) and torsional stiffness.
    mass_per_length_kg_m : ndarray (n,)
    polar_radius_sq_m2 : ndarray (n,)
        I_p / A for torsional inertia.
    group : ndarray (n,) int
        Index into :attr:`Structure.group_names` (which wire or fitting the element belongs to).
    """

    nodes: np.ndarray
    rest_length_m: np.ndarray
    ea_N: np.ndarray
    ei_2_Nm2: np.ndarray
    ei_3_Nm2: np.ndarray
    gj_Nm2: np.ndarray
    mass_per_length_kg_m: np.ndarray
    polar_radius_sq_m2: np.ndarray
    group: np.ndarray


@dataclass(frozen=True)
class SpringSet:
    """Linear translational springs with preload, arrays of length n_springs.

    Attributes
    ----------
    node_a, node_b : ndarray (n,) int
        ``node_b == -1`` ties node a to the ground.
    stiffness_N_m : ndarray (n, 3)
        Stiffness along the spring's own axes (``axes``): running, lateral, vertical.
    preload_N : ndarray (n, 3)
        Force on node a in the reference configuration (global components).
    slack_z : ndarray (n,) bool
        Vertical part is tension-only (force on a along +Z must stay >= 0).
    axes : ndarray (n, 3, 3) or None
        Each spring's axes as rows in global components, turned about the vertical only (the third row is
        +Z): a steady arm is stiff across the track and free along it, whatever the track's heading. None:
        the global X, Y, Z for every spring.
    """

    node_a: np.ndarray
    node_b: np.ndarray
    stiffness_N_m: np.ndarray
    preload_N: np.ndarray
    slack_z: np.ndarray
    axes: np.ndarray | None = None

    @staticmethod
    def empty() -> SpringSet:
        return SpringSet(
            np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool)
        )

    def axes_or_global(self) -> np.ndarray:
        """``axes``, or the global axes for every spring where there are none, (n, 3, 3)."""
        if self.axes is not None:
            return self.axes
        return np.broadcast_to(np.eye(3), (len(self.node_a), 3, 3))

    def blocks(self, slack: np.ndarray | None = None) -> np.ndarray | None:
        """Each spring's 3x3 stiffness in global components, ``A^T diag(k) A`` for its axes ``A``, with the
        vertical stiffness of the ``slack`` ones left out; None when every spring is along the global axes
        (its stiffness is then the diagonal ``stiffness_N_m``)."""
        if self.axes is None:
            return None
        k = self.stiffness_N_m.copy()
        if slack is not None:
            k[slack, 2] = 0.0
        return np.einsum("nki,nk,nkj->nij", self.axes, k, self.axes)


@dataclass(frozen=True)
class Structure:
    """An assembled-ready finite-element structure.

    Attributes
    ----------
    positions_m : ndarray (n_nodes, 3)
        Reference (design) node positions.
    beams : BeamSet
    springs : SpringSet
    point_mass : ndarray (n_nodes, 6)
        Extra diagonal nodal mass (kg, kg m^2): clamps, steady arms, support masses.
    fixed_dofs : ndarray (k,) int
        Constrained global DOFs (zero displacement).
    external_load_N : ndarray (n_dof,)
        Constant nodal loads: gravity and the tension of compensated terminations.
    group_names : tuple[str, ...]
        Names of beam groups (e.g. "contact_wire", "messenger", "dropper").
    """

    positions_m: np.ndarray
    beams: BeamSet
    springs: SpringSet
    point_mass: np.ndarray
    fixed_dofs: np.ndarray
    external_load_N: np.ndarray
    group_names: tuple[str, ...]

    @property
    def n_nodes(self) -> int:
        return len(self.positions_m)

    @property
    def n_dof(self) -> int:
        return DOF_PER_NODE * self.n_nodes

    def free_dofs(self) -> np.ndarray:
        """Global indices of the unconstrained DOFs, ascending (keeps the band)."""
        mask = np.ones(self.n_dof, bool)
        mask[self.fixed_dofs] = False
        return np.flatnonzero(mask)

    def coupled_nodes(self, off_band: np.ndarray | None = None) -> np.ndarray:
        """Pairs of nodes joined by a beam or a spring (springs to the ground left out, and the springs
        ``off_band``, spring indices), (k, 2) int."""
        sp_ = self.springs
        tied = sp_.node_b >= 0
        if off_band is not None:
            tied[off_band] = False
        return np.concatenate([self.beams.nodes, np.stack([sp_.node_a[tied], sp_.node_b[tied]], 1)])

    def band_equations(self, split: np.ndarray, off_band: np.ndarray | None = None) -> np.ndarray:
        """The free DOFs in equation order for a narrow band: node by node, except the ``split`` nodes.

        A node in ``split`` (a dropper top, between the contact wire and messenger nodes of its station)
        lies inside both wires' couplings across its station: in node order its six DOFs widen both, to a
        half-bandwidth of 23 on a simple catenary instead of 17. Here the first half of its free DOFs come
        just before its lowest-numbered neighbour and the rest just after its highest-numbered one, which
        widens each coupling by three only (20). The order is kept only if it gives a narrower band than
        :meth:`free_dofs`, which is returned otherwise.

        Parameters
        ----------
        split : ndarray (k,) int
            Nodes whose DOFs are split.
        off_band : ndarray (m,) int, optional
            Springs the band need not hold (the crossing clamps a linearized step solves as ties).

        Returns
        -------
        ndarray (n_free,) int
            Global DOF of each equation.
        """
        free = self.free_dofs()
        node = free // DOF_PER_NODE
        pairs = self.coupled_nodes(off_band)
        key = node.astype(float)
        for t in np.unique(split):
            mine = np.flatnonzero(node == t)
            near = np.concatenate([pairs[pairs[:, 0] == t, 1], pairs[pairs[:, 1] == t, 0]])
            if len(mine) < 2 or len(near) == 0:
                continue
            half = len(mine) // 2
            key[mine[:half]] = near.min() - 0.5
            key[mine[half:]] = near.max() + 0.5
        order = free[np.argsort(key, kind="stable")]  # a node's DOFs keep their order
        return order if _half_bandwidth(order, pairs) < _half_bandwidth(free, pairs) else free


def _half_bandwidth(equations: np.ndarray, pairs: np.ndarray) -> int:
    """Half-bandwidth of the matrix of nodes coupled in ``pairs`` ((k, 2) nodes, every DOF of one to every
    DOF of the other) with DOF ``equations[i]`` as equation ``i``."""
    node = equations // DOF_PER_NODE
    n_nodes = int(max(node.max(initial=0), pairs.max(initial=0))) + 1
    first = np.full(n_nodes, np.iinfo(np.int64).max)
    last = np.full(n_nodes, -1)
    eq = np.arange(len(equations))
    np.minimum.at(first, node, eq)
    np.maximum.at(last, node, eq)
    a, b = pairs[:, 0], pairs[:, 1]
    ok = (last[a] >= 0) & (last[b] >= 0)
    a, b = a[ok], b[ok]
    own = int(np.max(last[node] - first[node], initial=0))
    return max(own, int(np.max(np.maximum(last[a] - first[b], last[b] - first[a]), initial=0)))


def beam_dofs(nodes: np.ndarray) -> np.ndarray:
    """Global DOF indices of each beam, shape (n, 12)."""
    base = DOF_PER_NODE * nodes
    return np.concatenate([base[:, :1] + np.arange(6), base[:, 1:] + np.arange(6)], axis=1)


@dataclass(frozen=True)
class BeamOperators:
    """Configuration-independent parts of the beams, computed once per structure.

    Attributes
    ----------
    dofs : ndarray (n, 12) int
    k_bend_global : ndarray (n, 12, 12)
        Linear bending + torsion stiffness in global axes (reference frames).
    frames : ndarray (n, 3, 3)
        Reference local axes.
    length_m : ndarray (n,)
        Reference chord length.
    """

    dofs: np.ndarray
    k_bend_global: np.ndarray
    frames: np.ndarray
    length_m: np.ndarray


def beam_operators(structure: Structure) -> BeamOperators:
    """Precompute the reference frames and the bending/torsion stiffness of every beam."""
    b = structure.beams
    x = structure.positions_m
    length, frames, k = beam.bending_torsion_stiffness_global(x[b.nodes[:, 0]], x[b.nodes[:, 1]], b.ei_2_Nm2,
                                                               b.ei_3_Nm2, b.gj_Nm2)
    return BeamOperators(beam_dofs(b.nodes), k, frames, length)


def lumped_mass_diagonal(structure: Structure, ops: BeamOperators) -> np.ndarray:
    """Diagonal of the lumped mass matrix, shape (n_dof,) (kg, kg m^2)."""
    b = structure.beams
    m_node = beam.lumped_mass(ops.length_m, ops.frames, b.mass_per_length_kg_m, b.polar_radius_sq_m2)
    diag = structure.point_mass.reshape(-1).copy()
    for end in (0, 1):
        idx = DOF_PER_NODE * b.nodes[:, end][:, None] + np.arange(6)
        np.add.at(diag, idx, m_node)
    return diag


def element_forces(
    structure: Structure,
    ops: BeamOperators,
    u: np.ndarray,
    slack: np.ndarray | None = None,
) -> np.ndarray:
    """Forces exerted on the nodes by beams and springs at displacement ``u``.

    Parameters
    ----------
    u : ndarray (n_dof,)
        Displacement from the reference positions (m, rad).
    slack : ndarray (n_springs,) bool, optional
        Springs whose vertical part is treated as slack (no vertical force). Default: none.

    Returns
    -------
    ndarray (n_dof,)
        (N, N m).
    """
    b = structure.beams
    n_ax, e, _ = beam.bar_forces(_chords(structure, u), b.rest_length_m, b.ea_N)
    f = np.zeros(structure.n_dof)
    fe = -np.einsum("nij,nj->ni", ops.k_bend_global, u[ops.dofs])
    fe[:, 0:3] += n_ax[:, None] * e
    fe[:, 6:9] -= n_ax[:, None] * e
    np.add.at(f, ops.dofs.ravel(), fe.ravel())
    f += spring_forces(structure.springs, u, structure.n_dof, slack)
    return f


def spring_forces(
    springs: SpringSet, u: np.ndarray, n_dof: int, slack: np.ndarray | None = None
) -> np.ndarray:
    """Nodal forces of the springs (see module docstring), shape (n_dof,)."""
    f = np.zeros(n_dof)
    if len(springs.node_a) == 0:
        return f
    un = u.reshape(-1, DOF_PER_NODE)[:, :3]
    ua = un[springs.node_a]
    ub = np.where((springs.node_b >= 0)[:, None], un[springs.node_b], 0.0)
    blocks = springs.blocks()
    stretch = ub - ua
    fa = (springs.stiffness_N_m * stretch if blocks is None else np.einsum("nij,nj->ni", blocks, stretch)) \
        + springs.preload_N
    if slack is not None:
        fa[slack, 2] = 0.0  # the axes turn about Z only: the vertical part is the spring's own
    ia = DOF_PER_NODE * springs.node_a[:, None] + np.arange(3)
    np.add.at(f, ia.ravel(), fa.ravel())
    tied = springs.node_b >= 0
    ib = DOF_PER_NODE * springs.node_b[tied][:, None] + np.arange(3)
    np.add.at(f, ib.ravel(), -fa[tied].ravel())
    return f


def tangent_stiffness(
    structure: Structure,
    ops: BeamOperators,
    u: np.ndarray,
    slack: np.ndarray | None = None,
    include_springs: bool = True,
) -> sp.csr_matrix:
    """Tangent stiffness ``K = -d f_elements / d u`` at ``u``, sparse (n_dof, n_dof)."""
    b = structure.beams
    n_ax, e, length = beam.bar_forces(_chords(structure, u), b.rest_length_m, b.ea_N)
    kb = beam.bar_tangent(n_ax, e, length, b.rest_length_m, b.ea_N)
    ke = ops.k_bend_global.copy()
    ke[:, 0:3, 0:3] += kb
    ke[:, 6:9, 6:9] += kb
    ke[:, 0:3, 6:9] -= kb
    ke[:, 6:9, 0:3] -= kb
    k = _assembled(ops, ke, structure.n_dof)
    if include_springs:
        k = k + spring_stiffness(structure.springs, structure.n_dof, slack)
    return k.tocsr()


def tension_rotation_stiffness(structure: Structure, ops: BeamOperators, u: np.ndarray) -> sp.csr_matrix:
    """The beams' axial forces at ``u`` on their cubics, less the chords' part, sparse (n_dof, n_dof).

    :func:`beam.tension_rotation_stiffness_local` in the reference frames. It is not part of
    :func:`element_forces` or :func:`tangent_stiffness`: the line's operators add it about the static state
    (``solver.tension_stiffness``), a linear term like the bending, so that the mesh's rotations feel the
    tension as a beam-column's do. Tension only: a beam in compression gets none. The members that can be
    (a slack dropper, about -0.6 N on the EN 50318 line 30 K cold, EI 0.01 N m^2 over 1 m) would otherwise have
    their rotations' stiffness, ``4 EI / l`` less ``2 |N| l / 15``, turn negative, and the linearized line would
    buckle them: a dropper carries no compression, and the clamp's slack law already holds it.
    """
    n_ax = np.maximum(beam_axial_forces(structure, u), 0.0)
    ke = beam.to_global(beam.tension_rotation_stiffness_local(n_ax, ops.length_m), ops.frames)
    return _assembled(ops, ke, structure.n_dof).tocsr()


def _assembled(ops: BeamOperators, ke: np.ndarray, n_dof: int) -> sp.coo_matrix:
    """The element matrices ``ke`` (n, 12, 12) summed into a sparse (n_dof, n_dof) at the beams' DOFs."""
    rows = np.repeat(ops.dofs, 12, axis=1).ravel()
    cols = np.tile(ops.dofs, (1, 12)).ravel()
    return sp.coo_matrix((ke.ravel(), (rows, cols)), shape=(n_dof, n_dof))


def spring_stiffness(springs: SpringSet, n_dof: int, slack: np.ndarray | None = None) -> sp.csr_matrix:
    """Stiffness matrix of the springs, sparse (n_dof, n_dof)."""
    blocks = springs.blocks(slack)
    if blocks is not None:
        return _spring_block_stiffness(springs, blocks, n_dof)
    k = springs.stiffness_N_m.copy()
    if slack is not None:
        k[slack, 2] = 0.0
    ia = DOF_PER_NODE * springs.node_a[:, None] + np.arange(3)
    rows = [ia.ravel()]
    cols = [ia.ravel()]
    vals = [k.ravel()]
    tied = springs.node_b >= 0
    ib = DOF_PER_NODE * springs.node_b[tied][:, None] + np.arange(3)
    kt = k[tied].ravel()
    rows += [ib.ravel(), ia[tied].ravel(), ib.ravel()]
    cols += [ib.ravel(), ib.ravel(), ia[tied].ravel()]
    vals += [kt, -kt, -kt]
    return sp.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_dof, n_dof)
    ).tocsr()


def _spring_block_stiffness(springs: SpringSet, blocks: np.ndarray, n_dof: int) -> sp.csr_matrix:
    """:func:`spring_stiffness` of springs with axes of their own: each spring's 3x3 block ``blocks``, (n, 3, 3),
    on node a's translations, and for a spring between two nodes also on b's and, negated, between them. Zero
    entries are left out, so that a spring along the global axes adds no entries beyond the diagonal ones."""
    ia = DOF_PER_NODE * springs.node_a[:, None] + np.arange(3)
    tied = springs.node_b >= 0
    ib = DOF_PER_NODE * springs.node_b[tied][:, None] + np.arange(3)
    bt = blocks[tied]
    parts = [(ia, ia, blocks), (ib, ib, bt), (ia[tied], ib, -bt), (ib, ia[tied], -bt)]
    rows = np.concatenate([np.broadcast_to(r[:, :, None], b.shape).ravel() for r, _c, b in parts])
    cols = np.concatenate([np.broadcast_to(c[:, None, :], b.shape).ravel() for _r, c, b in parts])
    vals = np.concatenate([b.ravel() for _r, _c, b in parts])
    keep = vals != 0.0
    return sp.coo_matrix((vals[keep], (rows[keep], cols[keep])), shape=(n_dof, n_dof)).tocsr()


def spring_clamp_forces(springs: SpringSet, u: np.ndarray) -> np.ndarray:
    """Vertical force of each spring on its node a (N), as if no spring were slack, shape (n_springs,).

    For a dropper clamp this is the dropper's pull on the messenger: negative means it would push.
    """
    un = u.reshape(-1, DOF_PER_NODE)
    ua = un[springs.node_a, 2]
    ub = np.where(springs.node_b >= 0, un[springs.node_b, 2], 0.0)
    return springs.stiffness_N_m[:, 2] * (ub - ua) + springs.preload_N[:, 2]


def beam_axial_forces(structure: Structure, u: np.ndarray) -> np.ndarray:
    """Axial force of every beam at ``u`` (N, tension positive), shape (n_beams,)."""
    b = structure.beams
    return beam.bar_forces(_chords(structure, u), b.rest_length_m, b.ea_N)[0]


def _chords(structure: Structure, u: np.ndarray) -> np.ndarray:
    """Current chord vectors of the beams, reference chord plus displacement difference, shape (n, 3)."""
    nodes = structure.beams.nodes
    x = structure.positions_m
    un = u.reshape(-1, DOF_PER_NODE)[:, :3]
    return (x[nodes[:, 1]] - x[nodes[:, 0]]) + (un[nodes[:, 1]] - un[nodes[:, 0]])
