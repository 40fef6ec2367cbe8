"""What a user reads of a state: contact forces, contact points, heights, gaps, uplifts, dropper forces.

Computed from a :class:`~catsim_core.solver.state.State` and the frozen system, never stored in the state:
the recorder of :func:`catsim_core.simulation.simulate` and the FMU's output variables both call
:func:`outputs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from catsim_core.solver.state import State
from catsim_core.solver.system import System


@dataclass(frozen=True)
class Outputs:
    """The observable quantities of a state at its step (SI units).

    Attributes
    ----------
    position_m : ndarray (n_p,)
        Nominal position of each pantograph along its track.
    contact_force_N : ndarray (n_p,)
        Total contact force on each pantograph.
    in_contact, penetrating : ndarray (n_p,) bool
        Whether any pair of each pantograph is in contact / penetrating.
    gap_m : ndarray (n_p,)
        Smallest gap of each pantograph's pairs (NaN without a pair).
    contact_point_m : ndarray (n_p, 3)
        Position of the contact point carrying the largest force (the nearest pair's without force; NaN
        when no wire crosses the panhead).
    line_force_N, line_height_m, line_gap_m : ndarray (n_p, n_lines)
        Contact force, contact point height and gap per pantograph and OCL (NaN height and gap when the
        OCL's contact wire does not cross the panhead).
    part_force_N : ndarray (n_p, n_lines, 2)
        Contact force per pantograph, OCL and kind of panhead part (0: strips, 1: horns).
    head_height_m : ndarray (n_p,)
        Height of each panhead reference point (top of the strips) above rail.
    support_uplift_m : ndarray (n_sup,)
        Uplift of the main contact wire at each support (steady arm) from the static state.
    dropper_force_N : ndarray (n_d,)
        Force in each dropper (0 where slack).
    n_slack : int
        Number of slack droppers.
    """

    position_m: np.ndarray
    contact_force_N: np.ndarray
    in_contact: np.ndarray
    penetrating: np.ndarray
    gap_m: np.ndarray
    contact_point_m: np.ndarray
    line_force_N: np.ndarray
    line_height_m: np.ndarray
    line_gap_m: np.ndarray
    part_force_N: np.ndarray
    head_height_m: np.ndarray
    support_uplift_m: np.ndarray
    dropper_force_N: np.ndarray
    n_slack: int


def outputs(system: System, state: State) -> Outputs:
    """The :class:`Outputs` of ``state``.

    Per pantograph, the pairs are taken in the order the step solved them: forces and flags add up, the
    gap is the smallest, and the reported contact point is the one with the largest force (else the
    nearest); per OCL the height is that of the nearest pair. A contact point lies on the wire (its cubic, or
    its chord with ``solver.contact_interpolation = "chord"``) plus the kink the pair's force makes inside the
    element.
    """
    line = system.line
    n_p, n_l = len(system.pantographs), len(line.line_names)
    force = np.zeros(n_p)
    gap_m = _nan(n_p)
    point_m = _nan((n_p, 3))
    in_contact = np.zeros(n_p, bool)
    penetrating = np.zeros(n_p, bool)
    line_force = np.zeros((n_p, n_l))
    part_force = np.zeros((n_p, n_l, 2))
    line_height = _nan((n_p, n_l))
    line_gap = _nan((n_p, n_l))
    best = [-math.inf] * n_p
    u = state.u
    for (i, w, part), p in state.pairs.items():
        f, gap = p.force_N, p.gap_m
        force[i] += f
        in_contact[i] |= p.in_contact
        penetrating[i] |= p.penetrating
        point = line.wire_point_m(p.element, p.s, u) + f * p.local_m_N * p.normal
        line_force[i, w] += f
        part_force[i, w, system.pantographs[i].part_kind[part]] += f
        if not gap >= gap_m[i]:
            gap_m[i] = gap
        if not gap >= line_gap[i, w]:
            line_gap[i, w] = gap
            line_height[i, w] = point[2]
        rank = f if f > 0.0 else -1e6 - gap
        if rank > best[i]:
            best[i] = rank
            point_m[i] = point
    head = panhead_heights_m(system, state)
    uplift, dropper_force = line.support_uplift_and_dropper_force(u)
    return Outputs(
        position_m=system.plan.pantograph_x_m(state.step),
        contact_force_N=force, in_contact=in_contact, penetrating=penetrating, gap_m=gap_m,
        contact_point_m=point_m, line_force_N=line_force, line_height_m=line_height, line_gap_m=line_gap,
        part_force_N=part_force, head_height_m=head,
        support_uplift_m=uplift,
        dropper_force_N=dropper_force,
        n_slack=int(np.count_nonzero(state.slack)),
    )


def panhead_heights_m(system: System, state: State) -> np.ndarray:
    """Height of each panhead reference point (top of the strips) above rail (m), (n_p,): its static place plus
    the head's displacement."""
    return np.array([state.head_reference_m[i] + state.q[i][pan.model.head_dof]
                     for i, pan in enumerate(system.pantographs)])


def _nan(shape: int | tuple[int, ...]) -> np.ndarray:
    """``np.full(shape, np.nan)``, a few times faster on the small arrays of every step (numpy's ``full`` is
    Python)."""
    out = np.empty(shape)
    out.fill(np.nan)
    return out
