"""The assembled, immutable model of a scenario: line in static equilibrium plus pantographs.

Built once by :func:`build_model`; the time steppers (:mod:`catsim_core.solver`) read it and change only
their small mutable state. DOF vectors of the line are *reduced*: the free DOFs of the structure, in
the equation order of :meth:`~catsim_core.fem.model.Structure.band_equations` (node by node, dropper
tops split around their station, which keeps the band narrow; ``free`` and ``reduced`` map between the
two), measured from the static equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from catsim_core.alignment import Alignment
from catsim_core.contact import WireIndex
from catsim_core.fem.model import (
    DOF_PER_NODE,
    BeamOperators,
    beam_axial_forces,
    beam_operators,
    lumped_mass_diagonal,
    spring_clamp_forces,
    tangent_stiffness,
)
from catsim_core.ocl.layout import OclModel
from catsim_core.ocl.network import Network, build_network, track_alignments
from catsim_core.pantograph import PantographModel, build_pantograph
from catsim_core.scenario import Scenario
from catsim_core.solver.newmark import NewmarkConstants
from catsim_core.solver.statics import StaticSolution, static_equilibrium


@dataclass(frozen=True)
class Model:
    """Everything a time stepper needs, fixed for the run.

    Attributes
    ----------
    scenario : Scenario
    ocl : OclModel
    ops : BeamOperators
    static : StaticSolution
        Static equilibrium of the line (gravity, tension, temperature, wind), without pantographs.
    free : ndarray (n,) int
        Global DOF index of each reduced DOF.
    reduced : ndarray (n_dof,) int
        Reduced index of each global DOF, -1 where constrained.
    mass : ndarray (n,)
        Lumped mass diagonal (kg, kg m^2).
    k_struct : csr_matrix (n, n)
        Tangent stiffness at the static state without the vertical dropper clamp springs (N/m).
    clamp_top, clamp_messenger : ndarray (n_d,) int
        Reduced index of the vertical DOF of each dropper top and its messenger node.
    clamp_stiffness_N_m : ndarray (n_d,)
    clamp_static_N : ndarray (n_d,)
        Static dropper tension (N); 0 for a dropper the static solve found slack. The steppers take the
        static state as their equilibrium, so a dropper slack there carries nothing in it (its spring's
        would-be compression is not a force).
    clamp_play_m : ndarray (n_d,)
        Stretch a dropper slack in the static state needs before it pulls again: its would-be compression
        over the clamp stiffness (m; a few mm where a temperature drop lifts the wire near the supports),
        0 for taut droppers. Its tension is ``clamp_static_N + k (stretch - clamp_play_m)`` when positive.
    contact_x_m : ndarray (n_st,)
        Station positions of the contact wire (m).
    contact_dofs : ndarray (n_st, 6) int
        Reduced DOFs of each contact wire node (-1 where constrained).
    contact_static_m : ndarray (n_st, 3)
        Static contact wire node positions (m).
    contact_tension_N : ndarray (n_st - 1,)
        Static axial force of the contact wire elements.
    support_uz : ndarray (n_sup,) int
        Reduced vertical DOF of the contact wire at each support (steady arm).
    line_names : tuple of str
        Name of every OCL of the model.
    wire_dofs : ndarray (n_e, 2, 3) int
        Reduced translation DOFs of both end nodes of every contact-wire element of every OCL (-1 where
        constrained).
    wire_static_m : ndarray (n_e, 2, 3)
        Static end positions of those elements (m).
    wire_line : ndarray (n_e,) int
        Index into ``line_names`` of each element.
    wire_lengths_m, wire_tension_N : ndarray (n_e,)
        Static length and axial force of each element.
    wire_index : WireIndex
        Plan index of the elements for the contact search.
    network : Network
        Every OCL's index sets in the merged structure, and the crossing clamps.
    track : Alignment
        The track the pantographs run on.
    track_frame : ndarray (3, 3) or None
        Its constant frame when it is straight, level and without cant (the alignment is then not
        evaluated every step).
    pantographs : tuple[PantographModel, ...]
    pantograph_offset_m : ndarray (n_p,)
    newmark : NewmarkConstants
    rayleigh_mass_1_s, rayleigh_stiffness_s : float
    speed_m_s : float
    """

    scenario: Scenario
    ocl: OclModel
    ops: BeamOperators
    static: StaticSolution
    free: np.ndarray
    reduced: np.ndarray
    mass: np.ndarray
    k_struct: sp.csr_matrix
    clamp_top: np.ndarray
    clamp_messenger: np.ndarray
    clamp_stiffness_N_m: np.ndarray
    clamp_static_N: np.ndarray
    clamp_play_m: np.ndarray
    contact_x_m: np.ndarray
    contact_dofs: np.ndarray
    contact_static_m: np.ndarray
    contact_tension_N: np.ndarray
    support_uz: np.ndarray
    line_names: tuple[str, ...]
    wire_dofs: np.ndarray
    wire_static_m: np.ndarray
    wire_line: np.ndarray
    wire_lengths_m: np.ndarray
    wire_tension_N: np.ndarray
    wire_index: WireIndex
    network: Network
    track: Alignment
    track_frame: np.ndarray | None
    pantographs: tuple[PantographModel, ...]
    pantograph_offset_m: np.ndarray
    newmark: NewmarkConstants
    rayleigh_mass_1_s: float
    rayleigh_stiffness_s: float
    speed_m_s: float

    @property
    def n(self) -> int:
        return len(self.free)

    @property
    def dt(self) -> float:
        return self.newmark.dt

    def pantograph_x_m(self, step: int | np.ndarray) -> np.ndarray:
        """Nominal position of every pantograph along the line at step ``step`` (m), shape (n_p,).

        ``step`` may be an integer array of shape (k, 1): then shape (k, n_p), the same numbers.
        """
        op = self.scenario.operation
        return op.start_m - self.pantograph_offset_m + self.speed_m_s * (step * self.dt)

    def pantograph_position_m(self, i: int, step: int) -> float:
        """``pantograph_x_m(step)[i]``, the same number, in float arithmetic: an FMU reads it on every
        communication step, where numpy on a one-element array costs more than the sum itself."""
        return self._pantograph_start_m[i] + self.speed_m_s * (step * self.dt)

    @cached_property
    def _pantograph_start_m(self) -> list[float]:
        return (self.scenario.operation.start_m - self.pantograph_offset_m).tolist()

    def n_steps(self) -> int:
        """Steps for the leading pantograph to run from start_m to end_m."""
        op = self.scenario.operation
        return int(np.floor((op.end_m - op.start_m) / (self.speed_m_s * self.dt) + 1e-9))

    def clamp_stiffness(self, taut: np.ndarray | None = None) -> sp.csr_matrix:
        """Stiffness of the vertical dropper clamp springs in reduced DOFs (N/m), (n, n).

        ``taut`` (n_d,) bool selects the clamps that count; default: all.
        """
        t, mm, k = self.clamp_top, self.clamp_messenger, self.clamp_stiffness_N_m
        if taut is not None:
            k = np.where(taut, k, 0.0)
        rows = np.concatenate([t, mm, t, mm])
        cols = np.concatenate([t, mm, mm, t])
        vals = np.concatenate([k, k, -k, -k])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.n, self.n))

    def contact_element_vector(self, element: int, s: float, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reduced DOFs and weights of a unit force along ``normal`` at ``s`` on a contact wire element.

        The contact point moves with the element's chord (linear interpolation of the nodal translations),
        the shape function of the cable action that carries the contact force; the kink the force makes
        inside the element is added by :meth:`contact_local_compliance`.

        Returns
        -------
        dofs : ndarray (k,) int
        weights : ndarray (k,)
            Nodal forces per unit contact force (N/N); also the weights with which the nodal displacements
            make up the point's displacement along ``normal``.
        """
        w = np.concatenate([(1.0 - s) * normal, s * normal])
        dofs = self.wire_dofs[element].ravel()
        keep = dofs >= 0
        return dofs[keep], w[keep]

    def contact_local_compliance(self, element: int, s: float) -> float:
        """Deflection inside an element per unit point force at ``s`` relative to its chord (m/N).

        A taut string of length ``h`` and tension ``T`` under a point force at ``s h`` kinks by
        ``s (1 - s) h / T``: the part of the wire's response that nodal values cannot show. Adding it to the
        contact compliance removes the element-passing ripple (a force fluctuation at V / h) that the chord
        interpolation alone would give.
        """
        return s * (1.0 - s) * self.wire_lengths_m[element] / self.wire_tension_N[element]

    def wire_point_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """Position of the point at ``s`` on a contact-wire element's chord, displaced by ``u`` (m), (3,)."""
        d = self.wire_dofs[element]
        disp = np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
        x = self.wire_static_m[element] + disp
        return (1.0 - s) * x[0] + s * x[1]

    def pantograph_base(self, pan: int, x_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Base point of pantograph ``pan`` at ``x_m`` along its track and the track frame there.

        Returns
        -------
        point_m : ndarray (3,)
            The base point (roof) at ``base_height_m`` above rail (m).
        frame : ndarray (3, 3)
            Columns: running, lateral (left), vertical directions of the (canted) track.
        """
        points, frames = self.pantograph_bases(pan, np.array([x_m], float))
        return points[0], frames[0]

    def pantograph_bases(self, pan: int, x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`pantograph_base` at many positions at once: points (k, 3) (m) and frames (k, 3, 3).

        Within the track (positions up to its length); on a curve one call evaluates the alignment for all.
        """
        x_m = np.asarray(x_m, float)
        h = self.pantographs[pan].base_height_m
        frame = self.track_frame
        if frame is not None:
            origin = np.asarray(self.track.params.origin_m, float)
            points = origin[None, :] + x_m[:, None] * frame[:, 0][None, :] + (frame[:, 2] * h)[None, :]
            return points, np.broadcast_to(frame, (len(x_m), 3, 3))
        frames = self.track.frame(x_m).reshape(-1, 3, 3)
        return self.track.point(x_m).reshape(-1, 3) + frames[:, :, 2] * h, frames


def build_model(scenario: Scenario) -> Model:
    """Lay out the lines, find their static equilibrium and assemble the operators."""
    network = build_network(scenario)
    track = track_alignments(scenario)[scenario.operation.track or scenario.main_line.track]
    ocl = network.lines[0]
    st = network.structure
    ops = beam_operators(st)
    static = static_equilibrium(st, ops)
    clamps = np.concatenate([ln.dropper_clamps for ln in network.lines])
    free = st.band_equations(split=st.springs.node_a[clamps])  # dropper tops split: a narrower band
    reduced = -np.ones(st.n_dof, int)
    reduced[free] = np.arange(len(free))
    mass = lumped_mass_diagonal(st, ops)[free]

    slack = np.zeros(len(st.springs.node_a), bool)
    slack[clamps] = True
    k_struct = tangent_stiffness(st, ops, static.u, slack=slack)[free][:, free].tocsr()
    # the clamps' static forces as if none were slack: a slack one's negative value is its play times k
    would_be = spring_clamp_forces(st.springs, static.u)
    clamp_k = st.springs.stiffness_N_m[clamps, 2].copy()
    clamp_top = reduced[DOF_PER_NODE * st.springs.node_a[clamps] + 2]
    clamp_msg = reduced[DOF_PER_NODE * st.springs.node_b[clamps] + 2]

    cn = ocl.contact_nodes
    contact_dofs = reduced[DOF_PER_NODE * cn[:, None] + np.arange(6)]
    contact_static = st.positions_m[cn] + static.u.reshape(-1, DOF_PER_NODE)[cn, :3]
    all_beams = np.concatenate([ln.contact_beams for ln in network.lines])
    cb_nodes = st.beams.nodes[all_beams]
    wire_dofs = reduced[DOF_PER_NODE * cb_nodes[:, :, None] + np.arange(3)]
    node_static = st.positions_m + static.u.reshape(-1, DOF_PER_NODE)[:, :3]
    wire_static = node_static[cb_nodes]
    pans = tuple(build_pantograph(p) for p in scenario.pantographs)
    return Model(
        scenario=scenario,
        ocl=ocl,
        ops=ops,
        static=static,
        free=free,
        reduced=reduced,
        mass=mass,
        k_struct=k_struct,
        clamp_top=clamp_top,
        clamp_messenger=clamp_msg,
        clamp_stiffness_N_m=clamp_k,
        clamp_static_N=np.where(static.slack[clamps], 0.0, would_be[clamps]),
        clamp_play_m=np.where(static.slack[clamps], np.maximum(-would_be[clamps], 0.0) / clamp_k, 0.0),
        contact_x_m=ocl.station_x_m,
        contact_dofs=contact_dofs,
        contact_static_m=contact_static,
        contact_tension_N=beam_axial_forces(st, static.u)[ocl.contact_beams],
        support_uz=reduced[DOF_PER_NODE * cn[ocl.support_station] + 2],
        line_names=tuple(ln.key for ln in scenario.ocls),
        wire_dofs=wire_dofs,
        wire_static_m=wire_static,
        wire_line=np.concatenate([np.full(len(ln.contact_beams), k) for k, ln in enumerate(network.lines)]),
        wire_lengths_m=np.linalg.norm(wire_static[:, 1] - wire_static[:, 0], axis=1),
        wire_tension_N=beam_axial_forces(st, static.u)[all_beams],
        network=network,
        track=track,
        track_frame=_constant_frame(track),
        wire_index=WireIndex(wire_static, pad_m=0.3),
        pantographs=pans,
        pantograph_offset_m=np.array([p.offset_m for p in scenario.pantographs]),
        newmark=NewmarkConstants(scenario.solver.time_step_s, scenario.solver.newmark_beta,
                                 scenario.solver.newmark_gamma),
        rayleigh_mass_1_s=ocl.rayleigh_mass_1_s,
        rayleigh_stiffness_s=ocl.rayleigh_stiffness_s,
        speed_m_s=scenario.operation.speed_m_s,
    )


def _constant_frame(track: Alignment) -> np.ndarray | None:
    """The track's frame if it is the same everywhere (straight, level, no cant), else None."""
    p = track.params
    if (all(e.kind == "straight" for e in p.horizontal) and all(v.gradient_permille == 0.0 for v in p.vertical)
            and all(c.start_cant_m == 0.0 and c.end_cant_m == 0.0 for c in p.cant)):
        return np.asarray(track.frame(0.0), float)
    return None
