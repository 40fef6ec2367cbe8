"""Lumped-mass pantograph: a vertical chain of masses on springs and dampers, head first.

DOFs ``q_0 .. q_{n-1}`` are the vertical displacements of the masses (m, up positive) from their static
position: the position in which the head presses on the undeflected wire with the static uplift force.
Mass ``i`` is joined to mass ``i+1`` by ``k_i``, ``c_i``; the last mass is joined to the base (the roof)
by ``k_{n-1}``, ``c_{n-1}``. The static uplift and the aerodynamic lift act on the last mass (the frame),
as in the EN 50318 model; gravity is balanced by the uplift mechanism and does not appear. The base
moves by ``z_b(t)`` (the car body's roof motion) through the last spring and damper::

    M q'' + C q' + K q = e_last (F_up(t) - F_0) - e_0 (F_c - F_0) + e_last (k_last z_b + c_last z_b')

with ``F_c`` the contact force on the head. In the static position the head suspension is compressed by
``F_0`` and the base spring carries nothing.

The panhead carries a collector strip of width ``collector_width_m`` across the track (along Y), so the
contact search is three-dimensional: the wire may touch the strip anywhere along its length. The strip
moves vertically with the head mass only (no roll, no pitch): that is the lumped model's assumption.
"""

from __future__ import annotations

import numpy as np

from catsim_core.pantograph.model import STRIP, PantographModel
from catsim_core.scenario import PantographParams


def chain_matrices(masses_kg, stiffnesses_N_m, dampings_Ns_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, stiffness and damping matrices of the chain, shapes (n, n)."""
    n = len(masses_kg)
    k = np.zeros((n, n))
    c = np.zeros((n, n))
    for i in range(n):
        ki, ci = stiffnesses_N_m[i], dampings_Ns_m[i]
        k[i, i] += ki
        c[i, i] += ci
        if i + 1 < n:
            k[i + 1, i + 1] += ki
            k[i, i + 1] -= ki
            k[i + 1, i] -= ki
            c[i + 1, i + 1] += ci
            c[i, i + 1] -= ci
            c[i + 1, i] -= ci
    return np.diag(np.asarray(masses_kg, float)), k, c


def build_pantograph(p: PantographParams) -> PantographModel:
    """The chain described by ``p`` as a :class:`PantographModel` (one strip, no stoppers)."""
    n = len(p.masses_kg)
    m, k, c = chain_matrices(p.masses_kg, p.stiffnesses_N_m, p.dampings_Ns_m)
    last = np.zeros(n)
    last[-1] = 1.0
    head = np.zeros(n)
    head[0] = 1.0
    half = 0.5 * p.collector_width_m
    return PantographModel(
        name=p.name,
        mass_kg=m,
        stiffness=k,
        damping=c,
        uplift_load=last,
        head_load=head,
        base_z_load=p.stiffnesses_N_m[-1] * last,
        base_vz_load=p.dampings_Ns_m[-1] * last,
        static_uplift_N=float(p.static_uplift_N),
        head_dof=0,
        nodes_m=np.array([[0.0, -half, 0.0], [0.0, half, 0.0]]),
        node_dofs=np.array([[-1, -1, 0], [-1, -1, 0]]),
        elements=np.array([[0, 1]]),
        element_part=np.array([0]),
        parts=(("strip", STRIP),),
        stopper_w=np.zeros((0, n)),
        stopper_limit_m=np.zeros(0),
        stopper_stiffness_N_m=np.zeros(0),
        working_half_width_m=half,
        base_height_m=float(p.base_height_m),
        provenance=p.provenance,
    )
