"""The linear pantograph as the time steppers see it: matrices, load vectors, contact elements, stoppers.

Every pantograph model (the lumped chain of :mod:`catsim_core.pantograph.lumped`, the 3D beam frame of
:mod:`catsim_core.pantograph.frame3d`) is reduced to one :class:`PantographModel`::

    M q'' + C q' + K q = f(t) - sum_c a_c lambda_c - sum_s w_s mu_s

about its static position ``q = 0``: the position in which the panhead presses on the wire with the
static uplift ``F_0`` (gravity is balanced by the uplift drive and does not appear).

- ``f(t) = g_up (F_up(t) - F_0) + g_head F_0 + g_bz z_b(t) + g_bv z_b'(t)``: the uplift change on the
  drive, the static contact force carried in the static state, and the base (roof) heave through the
  base springs and dampers.
- Contact: the panhead is a set of straight *contact elements* (collector strips and horns) between
  nodes whose static positions ``nodes_m`` are given relative to the *head reference point* (the middle
  of the panhead at the top of the strips) in the pantograph frame (x running, y lateral to the left,
  z up). A node's translation is ``q[node_dofs[k]]`` (0 where the index is -1). A contact force
  ``lambda_c`` along the unit normal ``n_c`` (pantograph frame) at ``r`` on element ``e`` loads the
  pantograph with ``-a_c lambda_c``, ``a_c = ((1 - r) T_a + r T_b)^T n_c``.
- Stoppers: a one-sided spring on the relative displacement ``d_s = w_s . q``; it carries
  ``mu_s = k_s (d_s - d_lim_s)`` while ``d_s > d_lim_s`` and nothing otherwise (the paper's panhead
  stopper: 0, then 1e5 N/m once the reference point reaches the stopper).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["PantographModel"]

STRIP = "strip"
HORN = "horn"


@dataclass(frozen=True)
class PantographModel:
    """Matrices and geometry of one linear pantograph (see module docstring).

    Attributes
    ----------
    name : str
    mass_kg : ndarray (n, n)
        Mass matrix (kg, kg m^2); diagonal for lumped models.
    stiffness : ndarray (n, n)
        (N/m, N m/rad).
    damping : ndarray (n, n)
        (N s/m).
    uplift_load : ndarray (n,)
        Generalised force of a unit uplift force of the drive (N/N).
    head_load : ndarray (n,)
        Generalised force of a unit upward force at the head reference point (N/N).
    base_z_load : ndarray (n,)
        Generalised force per metre of base heave (N/m).
    base_vz_load : ndarray (n,)
        Generalised force per m/s of base heave velocity (N s/m).
    static_uplift_N : float
    head_dof : int
        Index of the DOF reported as the panhead's vertical displacement.
    nodes_m : ndarray (n_nodes, 3)
        Static positions of the panhead's contact nodes relative to the head reference point (m).
    node_dofs : ndarray (n_nodes, 3) int
        DOF of each node's x, y, z translation; -1 where the node does not move that way.
    elements : ndarray (n_e, 2) int
        Node pairs of the contact elements.
    element_part : ndarray (n_e,) int
        Index into ``parts`` of each element.
    parts : tuple of (str, str)
        ``(name, kind)`` of each part, kind ``"strip"`` or ``"horn"``, e.g. ``("front strip", "strip")``.
    stopper_w : ndarray (n_s, n)
        Relative displacement of each stopper per unit q (m/m).
    stopper_limit_m : ndarray (n_s,)
        Travel at which the stopper is reached (m, from the static position).
    stopper_stiffness_N_m : ndarray (n_s,)
    working_half_width_m : float
        Half the length of the collector strips: the contact wire should stay within it.
    base_height_m : float
        Height of the base point above rail (m): the lever of base rotations.
    provenance : str
    """

    name: str
    mass_kg: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    uplift_load: np.ndarray
    head_load: np.ndarray
    base_z_load: np.ndarray
    base_vz_load: np.ndarray
    static_uplift_N: float
    head_dof: int
    nodes_m: np.ndarray
    node_dofs: np.ndarray
    elements: np.ndarray
    element_part: np.ndarray
    parts: tuple[tuple[str, str], ...]
    stopper_w: np.ndarray
    stopper_limit_m: np.ndarray
    stopper_stiffness_N_m: np.ndarray
    working_half_width_m: float
    base_height_m: float
    provenance: str = ""

    @property
    def n_dof(self) -> int:
        return len(self.mass_kg)

    @property
    def n_stoppers(self) -> int:
        return len(self.stopper_limit_m)

    def force(self, uplift_N: float, base_z_m: float, base_vz_m_s: float) -> np.ndarray:
        """``f(t)`` without contact and stoppers (N), shape (n,)."""
        return (self.uplift_load * (uplift_N - self.static_uplift_N) + self.head_load * self.static_uplift_N
                + self.base_z_load * base_z_m + self.base_vz_load * base_vz_m_s)

    def point_load(self, element: int, r: float, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The load vector ``a = ((1 - r) T_a + r T_b)^T n`` of a unit force along ``direction`` (pantograph
        frame) at ``r`` (0..1) on contact element ``element``, as the DOFs it touches and their weights.

        At most six entries (three translations of each end node). A DOF may appear twice (the lumped
        models' nodes share the head's DOF): the weights of a DOF add up, so ``a @ x`` is ``weights @ x[dofs]``
        and ``S^-1 a`` is ``weights @ S^-1[dofs]``, and the dense ``a`` is
        ``np.bincount(dofs, weights, minlength=n)``.

        Parameters
        ----------
        element : int
            Contact element (index into ``elements``).
        r : float
            Place of the point on it, 0 at its first node, 1 at its second.
        direction : ndarray (3,)
            Unit vector of the force in the pantograph frame (x running, y lateral, z up).

        Returns
        -------
        dofs : ndarray (k,) int
        weights : ndarray (k,)
            (N/N, or m/m as the translation of the point along ``direction`` per unit q).
        """
        d = self.node_dofs[self.elements[element]]  # (2, 3): the end nodes' x, y, z DOFs
        w = np.multiply.outer((1.0 - r, r), direction)  # (2, 3)
        keep = d >= 0
        return d[keep], w[keep]

    def base_force_N(self, q: np.ndarray, v: np.ndarray, uplift_N: float, base_z_m: float,
                     base_vz_m_s: float) -> float:
        """Downward force of the pantograph on the roof (N): the drive's reaction minus the pull of the base
        springs and dampers. Equals the static uplift in the static state.

        The base springs tie DOFs that a unit base heave moves by one unit each, so their pull is
        ``g_bz . q - sum(g_bz) z_b`` (and the same for the dampers).
        """
        spring = self.base_z_load @ q - self._base_load_sums[0] * base_z_m
        damper = self.base_vz_load @ v - self._base_load_sums[1] * base_vz_m_s
        return float(uplift_N - spring - damper)

    @cached_property
    def _base_load_sums(self) -> tuple[np.float64, np.float64]:
        """``sum(g_bz)`` and ``sum(g_bv)``, summed once: an FMU reads the base force on every step."""
        return self.base_z_load.sum(), self.base_vz_load.sum()
