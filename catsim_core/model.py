"""The assembled, immutable model of a scenario: line in static equilibrium plus pantographs.

:func:`build_model` is the last place that sees a :class:`~catsim_core.scenario.Scenario`. It lays out the
lines, finds their static equilibrium and returns a :class:`Model`: the frozen
:class:`~catsim_core.solver.system.System` the time steppers run (line, pantographs, run plan, solver
options, all in SI units) and the built line the reports read (layout, network, static solution, DOF maps).
DOF vectors of the line are *reduced*: the free DOFs of the structure, in the equation order of
:meth:`~catsim_core.fem.model.Structure.band_equations` (node by node, dropper tops split around their
station, which keeps the band narrow; ``free`` and ``reduced`` map between the two), measured from the
static equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from catsim_core.accelerators import compiled_available
from catsim_core.alignment import Alignment
from catsim_core.contact import WireIndex
from catsim_core.fem.model import (
    DOF_PER_NODE,
    BeamOperators,
    Structure,
    beam_axial_forces,
    beam_operators,
    lumped_mass_diagonal,
    spring_clamp_forces,
    tangent_stiffness,
    tension_rotation_stiffness,
)
from catsim_core.ocl.layout import OclModel
from catsim_core.ocl.network import Network, build_network, track_alignments
from catsim_core.pantograph import PantographModel, build_pantograph
from catsim_core.scenario import Scenario
from catsim_core.solver.errors import StaticConvergenceError
from catsim_core.solver.newmark import NewmarkConstants
from catsim_core.solver.statics import StaticSolution, static_equilibrium
from catsim_core.solver.system import CableSystem, LineSystem, PantographSystem, RunPlan, SolverOptions, System, Ties
from catsim_core.wire_shape import WireShape, beam_bends, joint_neighbours, rest_rotations, static_bends


@dataclass(frozen=True)
class Model:
    """The built scenario: the system the steppers run, and the built line the reports read.

    Attributes
    ----------
    system : System
        Line, pantographs, run plan and solver options (:mod:`catsim_core.solver.system`).
    ocl : OclModel
        The main (first) OCL's layout.
    network : Network
        Every OCL's index sets in the merged structure, and the crossing clamps.
    ops : BeamOperators
    static : StaticSolution
        Static equilibrium of the line (gravity, tension, temperature, wind), without pantographs.
    free : ndarray (n,) int
        Global DOF index of each reduced DOF.
    reduced : ndarray (n_dof,) int
        Reduced index of each global DOF, -1 where constrained.
    contact_x_m : ndarray (n_st,)
        Station positions of the main contact wire (m).
    contact_dofs : ndarray (n_st, 6) int
        Reduced DOFs of each main contact wire node (-1 where constrained).
    contact_static_m : ndarray (n_st, 3)
        Static main contact wire node positions (m).
    contact_tension_N : ndarray (n_st - 1,)
        Static axial force of the main contact wire's elements.
    pantograph_names : tuple of str
    line_titles : tuple of str
        Every OCL's own name (``line_names`` are their result-name keys).
    run_track_lines : tuple of int
        The OCLs laid on the track the pantographs run on (``Scenario.run_track_lines``): the supports the
        statistics look at (another track's supports stand at positions along that track).
    """

    system: System
    ocl: OclModel
    network: Network
    ops: BeamOperators
    static: StaticSolution
    free: np.ndarray
    reduced: np.ndarray
    contact_x_m: np.ndarray
    contact_dofs: np.ndarray
    contact_static_m: np.ndarray
    contact_tension_N: np.ndarray
    pantograph_names: tuple[str, ...]
    line_titles: tuple[str, ...]
    run_track_lines: tuple[int, ...] = (0,)

    # the system's figures the reports read most, by their old names
    @property
    def n(self) -> int:
        return self.system.n

    @property
    def dt(self) -> float:
        return self.system.dt

    @property
    def line(self) -> LineSystem:
        return self.system.line

    @property
    def plan(self) -> RunPlan:
        return self.system.plan

    @property
    def mass(self) -> np.ndarray:
        return self.system.line.mass

    @property
    def k_struct(self) -> sp.csr_matrix:
        return self.system.line.k_struct

    @property
    def clamp_static_N(self) -> np.ndarray:
        return self.system.line.clamp_static_N

    @property
    def support_uz(self) -> np.ndarray:
        return self.system.line.support_uz

    @property
    def support_x_m(self) -> np.ndarray:
        """Position along its track of every OCL's supports (steady arms), the main line's first (m), in the
        order of :attr:`support_uz`, (n_sup,)."""
        return np.concatenate([ln.station_x_m[ln.support_station] for ln in self.network.lines])

    @property
    def support_line(self) -> np.ndarray:
        """The OCL (index in scenario order) of each support of :attr:`support_x_m`, (n_sup,) int."""
        return np.concatenate([np.full(len(ln.support_station), k, dtype=np.intp)
                               for k, ln in enumerate(self.network.lines)])

    @property
    def line_names(self) -> tuple[str, ...]:
        return self.system.line.line_names

    @property
    def pantographs(self) -> tuple[PantographModel, ...]:
        return tuple(p.model for p in self.system.pantographs)

    @property
    def track(self) -> Alignment:
        return self.system.plan.track

    @property
    def speed_m_s(self) -> float:
        return self.system.plan.speed_m_s

    def pantograph_x_m(self, step: int | np.ndarray) -> np.ndarray:
        """:meth:`RunPlan.pantograph_x_m`: every pantograph's nominal position at ``step`` (m)."""
        return self.system.plan.pantograph_x_m(step)

    def n_steps(self) -> int:
        """Steps for the leading pantograph to run from start_m to end_m."""
        return self.system.plan.n_steps


def _no_equilibrium_hint(scenario: Scenario) -> str:
    """What most likely took the equilibrium away: a wire between fixed ends that a temperature rise has left
    without most of its tension (its share ``EA alpha dT / T``); else where to look. The contact wire, the
    messenger and an auxiliary messenger are held by the terminations (fixed at both ends, or a balance
    weight keeps the tension); a stitch wire by its two clamps on the messenger, which move apart with the
    messenger's own expansion where a balance weight lets it grow (then ``EA (alpha_s - alpha_m) dT``)."""
    d_t = scenario.environment.temperature_change_K
    worst = (0.0, "", "")
    for k, ln in enumerate(scenario.ocls):
        fixed = (ln.termination_start, ln.termination_end) == ("fixed", "fixed")
        held = [(name, "between fixed terminations") for name in ("contact_wire", "messenger", "auxiliary_wire")
                if fixed and getattr(ln, name, None) is not None]
        if ln.stitch_wire is not None:
            held.append(("stitch_wire", "between its clamps on the messenger"))
        for name, ends in held if d_t > 0.0 else ():
            wire = getattr(ln, name)
            kind = wire.resolved()
            alpha = kind.thermal_expansion_1_K
            if name == "stitch_wire" and not fixed:  # the clamps ride on a messenger that expands freely
                alpha -= ln.messenger.resolved().thermal_expansion_1_K
            loss = kind.ea_N * alpha * d_t
            if loss / wire.tension_N > worst[0]:
                where = f"{scenario.line_key(k)}.{name}"
                worst = (loss / wire.tension_N, f"{loss:.0f} N of {where}'s {wire.tension_N:.0f} N tension", ends)
    share, text, ends = worst
    if share > 0.5:
        remedy = ("more tension on it (tension_N) keeps it taut" if "stitch" in text else
                  "compensated terminations (termination_start/end = \"compensated\") keep the tension")
        return (f". environment.temperature_change_K = {d_t:g} K takes {text} {ends} (EA alpha dT, "
                f"{100 * share:.0f} %): the wire sags without end. {remedy[0].upper() + remedy[1:]}, or give a "
                "smaller change")
    return (". Look at the wires' tensions, the terminations, environment.temperature_change_K and "
            "environment.cross_wind_speed_m_s")


def build_model(scenario: Scenario) -> Model:
    """Lay out the lines, find their static equilibrium and assemble the operators."""
    network = build_network(scenario)
    ocl = network.lines[0]
    st = network.structure
    ops = beam_operators(st)
    try:
        static = static_equilibrium(st, ops)
    except StaticConvergenceError as err:
        raise StaticConvergenceError(f"the lines have no static equilibrium: {err}{_no_equilibrium_hint(scenario)}") \
            from None
    clamps = np.concatenate([ln.dropper_clamps for ln in network.lines])
    ties = scenario.solver.crossing_clamps == "ties"
    # dropper tops split: a narrower band; the crossing clamps solved as ties need no place in it
    free = st.band_equations(split=st.springs.node_a[clamps], off_band=network.crossing_springs if ties else None)
    reduced = -np.ones(st.n_dof, np.int64)  # int64 everywhere (numpy 1.x on Windows makes int 32-bit): the kernels' type
    reduced[free] = np.arange(len(free))
    cn = ocl.contact_nodes
    contact_dofs = reduced[DOF_PER_NODE * cn[:, None] + np.arange(6)]
    line = _line_system(scenario, network, ops, static, free, reduced, clamps, contact_dofs)
    system = System(line=line, pantographs=_pantograph_systems(scenario), plan=_run_plan(scenario),
                    options=_solver_options(scenario))
    return Model(
        system=system,
        ocl=ocl,
        network=network,
        ops=ops,
        static=static,
        free=free,
        reduced=reduced,
        contact_x_m=ocl.station_x_m,
        contact_dofs=contact_dofs,
        contact_static_m=st.positions_m[cn] + static.u.reshape(-1, DOF_PER_NODE)[cn, :3],
        contact_tension_N=beam_axial_forces(st, static.u)[ocl.contact_beams],
        pantograph_names=tuple(p.name for p in scenario.pantographs),
        line_titles=tuple(ln.name for ln in scenario.ocls),
        run_track_lines=scenario.run_track_lines,
    )


def _line_system(scenario: Scenario, network: Network, ops: BeamOperators, static: StaticSolution,
                 free: np.ndarray, reduced: np.ndarray, clamps: np.ndarray, contact_dofs: np.ndarray) -> LineSystem:
    """The line's operators about the static state, its dropper clamps and its contact wires."""
    st = network.structure
    ocl = network.lines[0]
    slack = np.zeros(len(st.springs.node_a), bool)
    slack[clamps] = True
    k_struct = tangent_stiffness(st, ops, static.u, slack=slack)
    if scenario.solver.tension_stiffness == "consistent":
        # linear about the static state, like the bending: the nonlinear mode's cable correction stays the
        # chords' (its K_c0 and f_cable leave this out), so both modes carry it alike
        k_struct = k_struct + tension_rotation_stiffness(st, ops, static.u)
    k_struct = k_struct[free][:, free].tocsr()
    # the clamps' static forces as if none were slack: a slack one's negative value is its play times k
    would_be = spring_clamp_forces(st.springs, static.u)
    clamp_k = st.springs.stiffness_N_m[clamps, 2].copy()
    all_beams = np.concatenate([ln.contact_beams for ln in network.lines])
    wire_dofs = reduced[DOF_PER_NODE * st.beams.nodes[all_beams][:, :, None] + np.arange(3)]
    wire_nodes = st.beams.nodes[all_beams]
    wire_static = (st.positions_m + static.u.reshape(-1, DOF_PER_NODE)[:, :3])[wire_nodes]
    shape = None
    if scenario.solver.contact_interpolation == "hermite":
        node_dofs = reduced[DOF_PER_NODE * wire_nodes[:, :, None] + np.arange(DOF_PER_NODE)].reshape(-1, 12)
        shape = WireShape(node_dofs=node_dofs, axis=ops.frames[all_beams, 0], length_m=ops.length_m[all_beams],
                          bend_m=_contact_wire_bends(scenario, network, ops, static))
    return LineSystem(
        mass=lumped_mass_diagonal(st, ops)[free],
        k_struct=k_struct,
        rayleigh_mass_1_s=ocl.rayleigh_mass_1_s,
        rayleigh_stiffness_s=ocl.rayleigh_stiffness_s,
        clamp_top=reduced[DOF_PER_NODE * st.springs.node_a[clamps] + 2],
        clamp_messenger=reduced[DOF_PER_NODE * st.springs.node_b[clamps] + 2],
        clamp_stiffness_N_m=clamp_k,
        clamp_static_N=np.where(static.slack[clamps], 0.0, would_be[clamps]),
        clamp_play_m=np.where(static.slack[clamps], np.maximum(-would_be[clamps], 0.0) / clamp_k, 0.0),
        line_names=tuple(ln.key for ln in scenario.ocls),
        wire_dofs=wire_dofs,
        wire_static_m=wire_static,
        wire_line=np.concatenate([np.full(len(ln.contact_beams), k) for k, ln in enumerate(network.lines)]),
        wire_lengths_m=np.linalg.norm(wire_static[:, 1] - wire_static[:, 0], axis=1),
        wire_tension_N=beam_axial_forces(st, static.u)[all_beams],
        wire_index=WireIndex(wire_static, pad_m=0.3),
        wire_surface_lift_m=_surface_lift(network),
        wire_neighbours=joint_neighbours(wire_nodes),
        wire_shape=shape,
        contact_kink=scenario.solver.contact_kink == "element_mean",
        compiled_points=scenario.solver.kernels != "numpy" and compiled_available(),
        # every OCL's supports, the main line's first (Model.support_x_m, support_line)
        support_uz=np.concatenate([reduced[DOF_PER_NODE * ln.contact_nodes[ln.support_station] + 2]
                                   for ln in network.lines]),
        probe_dofs=contact_dofs[len(contact_dofs) // 2],
        cable=_cable_system(st, ops, static, free, reduced) if scenario.solver.mode == "nonlinear" else None,
        dof_node_m=st.positions_m[free // DOF_PER_NODE],
        dof_component=free % DOF_PER_NODE,
        ties=_ties(st, network.crossing_springs, reduced) if scenario.solver.crossing_clamps == "ties" else None,
    )


def _ties(st: Structure, springs: np.ndarray, reduced: np.ndarray) -> Ties | None:
    """The crossing clamps' components between two free DOFs, as :class:`Ties` (None if there are none); a
    component with a constrained end only touches its free end's diagonal and stays in the band."""
    a = reduced[DOF_PER_NODE * st.springs.node_a[springs][:, None] + np.arange(3)]
    b = reduced[DOF_PER_NODE * np.maximum(st.springs.node_b[springs], 0)[:, None] + np.arange(3)]
    k = st.springs.stiffness_N_m[springs]
    keep = (a >= 0) & (b >= 0) & (st.springs.node_b[springs] >= 0)[:, None] & (k > 0.0)
    if not keep.any():
        return None
    return Ties(dof_a=a[keep], dof_b=b[keep], stiffness_N_m=k[keep].astype(float))


def _contact_wire_bends(scenario: Scenario, network: Network, ops: BeamOperators,
                        static: StaticSolution) -> np.ndarray:
    """The static contact wires' end derivatives minus their static chords (m), (n_e, 2, 3), line by line: the
    beams' own cubic for a straight wire (:func:`beam_bends`), the joints' common tangent on the static
    polyline for one whose bending-free shape is the installed one (:func:`static_bends`)."""
    st = network.structure
    u = static.u.reshape(-1, DOF_PER_NODE)
    out = []
    for params, ln in zip(scenario.ocls, network.lines):
        nodes = st.beams.nodes[ln.contact_beams]
        if params.contact_wire_rest_shape == "straight":
            out.append(beam_bends(rest_rotations(nodes, st.positions_m[nodes]), ops.frames[ln.contact_beams, 0],
                                  ops.length_m[ln.contact_beams], u[nodes].reshape(-1, 12)))
        else:
            out.append(static_bends(nodes, st.positions_m[nodes] + u[nodes, :3]))
    return np.concatenate(out)


def _surface_lift(network: Network) -> np.ndarray | None:
    """The worn wires' running-surface lift at both ends of every contact-wire element (m), (n_e, 2); None
    when no wire is worn."""
    depth = [ln.contact_wear_depth_m for ln in network.lines]
    if not any(d.any() for d in depth):
        return None
    return np.concatenate([np.stack([d[:-1], d[1:]], axis=1) for d in depth])


def _cable_system(st: Structure, ops: BeamOperators, static: StaticSolution, free: np.ndarray,
                  reduced: np.ndarray) -> CableSystem:
    """The beams' cable action about the static state (for the nonlinear mode)."""
    beams = st.beams
    # translational DOFs of both ends of every beam, in reduced numbering (-1: constrained)
    ends = reduced[DOF_PER_NODE * beams.nodes[:, :, None] + np.arange(3)]
    # static chords from the reference chord and the static displacement difference (see beam.bar_forces)
    us = static.u.reshape(-1, DOF_PER_NODE)[beams.nodes, :3]
    chord = st.positions_m[beams.nodes[:, 1]] - st.positions_m[beams.nodes[:, 0]] + us[:, 1] - us[:, 0]
    zero_bending = BeamOperators(ops.dofs, np.zeros_like(ops.k_bend_global), ops.frames, ops.length_m)
    k_cable = tangent_stiffness(st, zero_bending, static.u, slack=np.ones(len(st.springs.node_a), bool),
                                include_springs=False)
    return CableSystem(ends=ends, chord_static_m=chord, rest_length_m=beams.rest_length_m, ea_N=beams.ea_N,
                       k_cable=k_cable[free][:, free].tocsr())


def _pantograph_systems(scenario: Scenario) -> tuple[PantographSystem, ...]:
    """Every pantograph's model, contact law and lift at the run speed (SI)."""
    speed_km_h = scenario.operation.speed_km_h
    out = []
    for params in scenario.pantographs:
        pan = build_pantograph(params)
        out.append(PantographSystem(model=pan, contact_stiffness_N_m=params.contact_stiffness_N_m,
                                    contact_damping_Ns_m=params.contact_damping_Ns_m,
                                    lift_N=pan.static_uplift_N + params.aero_lift_N(speed_km_h)))
    return tuple(out)


def _run_plan(scenario: Scenario) -> RunPlan:
    """Time grid and the pantographs' nominal path; ``n_steps`` 0 for a standing train."""
    op, sv = scenario.operation, scenario.solver
    track = track_alignments(scenario)[op.track or scenario.main_line.track]
    newmark = NewmarkConstants(sv.time_step_s, sv.newmark_beta, sv.newmark_gamma)
    v = op.speed_m_s
    n_steps = int(np.floor((op.end_m - op.start_m) / (v * newmark.dt) + 1e-9)) if v > 0.0 else 0
    return RunPlan(newmark=newmark, speed_m_s=v,
                   start_m=op.start_m - np.array([p.offset_m for p in scenario.pantographs]),
                   n_steps=n_steps, track=track, track_frame=_constant_frame(track))


def _solver_options(scenario: Scenario) -> SolverOptions:
    sv = scenario.solver
    return SolverOptions(mode=sv.mode, kernels=sv.kernels, influence_tolerance=sv.influence_tolerance,
                         newton_tolerance_m=sv.newton_tolerance_m, max_newton_iterations=sv.max_newton_iterations,
                         factor=sv.factor, threads=sv.threads, contact_rate=sv.contact_rate)


def _constant_frame(track: Alignment) -> np.ndarray | None:
    """The track's frame if it is the same everywhere (straight, level, no cant), else None."""
    p = track.params
    if (all(e.kind == "straight" for e in p.horizontal) and all(v.gradient_permille == 0.0 for v in p.vertical)
            and all(c.start_cant_m == 0.0 and c.end_cant_m == 0.0 for c in p.cant)):
        return np.asarray(track.frame(0.0), float)
    return None
