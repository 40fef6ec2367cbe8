"""The frozen system a run steps: the line, one system per pantograph, the run plan and the solver options.

:func:`catsim_core.model.build_model` is the last place that sees a scenario: it lays out the lines, finds
their static equilibrium and hands the time steppers these pieces, every quantity in SI units and fixed
for the run. The steppers read nothing else (no scenario, no parameter tables), and these classes import
nothing of the solver, so no import runs upwards.

DOF vectors of the line are *reduced*: the free DOFs of the structure in the equation order that keeps the
band narrow (:meth:`catsim_core.fem.model.Structure.band_equations`), measured from the static equilibrium.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
import scipy.sparse as sp

from catsim_core.alignment import Alignment
from catsim_core.contact import WireIndex
from catsim_core.pantograph import STRIP, PantographModel
from catsim_core.solver.newmark import NewmarkConstants
from catsim_core.wire_shape import WireShape, smooth_offset


@dataclass(frozen=True)
class CableSystem:
    """The beams' cable action about the static state, for the geometrically nonlinear mode.

    Attributes
    ----------
    ends : ndarray (n_b, 2, 3) int
        Reduced translation DOFs of both end nodes of every beam (-1 where constrained).
    chord_static_m : ndarray (n_b, 3)
        Static chord of every beam (m): reference chord plus the static displacement difference.
    rest_length_m, ea_N : ndarray (n_b,)
        Unstressed length (m) and axial stiffness (N) of every beam.
    k_cable : csr_matrix (n, n)
        Tangent stiffness of the cable action alone at the static state (N/m).
    """

    ends: np.ndarray
    chord_static_m: np.ndarray
    rest_length_m: np.ndarray
    ea_N: np.ndarray
    k_cable: sp.csr_matrix


@dataclass(frozen=True)
class Ties:
    """Springs between two lines, kept out of the banded effective matrix: the crossing clamps.

    A clamp joins two lines that are numbered one after the other, so in the effective matrix it would
    couple DOFs thousands of rows apart. Numbered side by side instead, the two lines' wires make a band as
    wide as both (53 on the crossing against 20 for one line). The linearized stepper factorises the lines
    without these springs and solves each one's force as an unknown of the step, like a slack dropper's
    correction (:class:`catsim_core.solver.condensation.LineCondensation`): the same solution, with the
    narrow band (``solver.crossing_clamps = "ties"``).

    Attributes
    ----------
    dof_a, dof_b : ndarray (n_t,) int
        Reduced DOFs of the two ends of each spring component (one per direction of a clamp, both free).
    stiffness_N_m : ndarray (n_t,)
        Its stiffness (N/m).
    """

    dof_a: np.ndarray
    dof_b: np.ndarray
    stiffness_N_m: np.ndarray

    def matrix(self, n: int) -> sp.csr_matrix:
        """The springs' stiffness matrix over the line's ``n`` reduced DOFs (N/m)."""
        a, b, k = self.dof_a, self.dof_b, self.stiffness_N_m
        rows, cols = np.concatenate([a, b, a, b]), np.concatenate([a, b, b, a])
        return sp.csr_matrix((np.concatenate([k, k, -k, -k]), (rows, cols)), shape=(n, n))


@dataclass(frozen=True)
class LineSystem:
    """The lines' linear operators about their static state, the dropper clamps and the contact wires.

    Attributes
    ----------
    mass : ndarray (n,)
        Lumped mass diagonal (kg, kg m^2).
    k_struct : csr_matrix (n, n)
        Tangent stiffness at the static state without the vertical dropper clamp springs (N/m), with the
        static tension's stiffness on the beams' rotations (``solver.tension_stiffness = "consistent"``).
    rayleigh_mass_1_s, rayleigh_stiffness_s : float
        Rayleigh damping ``C = a0 M + a1 K_struct`` (1/s, s).
    clamp_top, clamp_messenger : ndarray (n_d,) int
        Reduced index of the vertical DOF of each dropper top and its messenger node.
    clamp_stiffness_N_m : ndarray (n_d,)
    clamp_static_N : ndarray (n_d,)
        Static dropper tension (N); 0 for a dropper the static solve found slack.
    clamp_play_m : ndarray (n_d,)
        Stretch a dropper slack in the static state needs before it pulls again (m; 0 for taut droppers).
        Its tension is ``clamp_static_N + k (stretch - clamp_play_m)`` when positive.
    line_names : tuple of str
        Result-name key of every OCL.
    wire_dofs : ndarray (n_e, 2, 3) int
        Reduced translation DOFs of both end nodes of every contact-wire element of every OCL (-1 where
        constrained).
    wire_static_m : ndarray (n_e, 2, 3)
        Static end positions of those elements (m).
    wire_line : ndarray (n_e,) int
        Index into ``line_names`` of each element.
    wire_lengths_m, wire_tension_N : ndarray (n_e,)
        Static length (m) and axial force (N) of each element.
    wire_index : WireIndex
        Plan index of the elements for the contact search.
    support_uz : ndarray (n_sup,) int
        Vertical DOF of each OCL's contact wire at its supports, main OCL first (``Model.support_x_m``); -1: fixed.
    probe_dofs : ndarray (k,) int
        Reduced DOFs of a contact-wire node in the middle of the main line: where the length of the
        condensation windows is measured.
    dof_node_m : ndarray (n, 3)
        Design position of each reduced DOF's node (m), for messages that name a DOF (a diverged run).
    dof_component : ndarray (n,) int
        Which of ``ux uy uz rx ry rz`` each reduced DOF is (0-5).
    cable : CableSystem or None
        The cable action, for the nonlinear mode (None for a linearized run).
    wire_surface_lift_m : ndarray (n_e, 2) or None
        Height of the running surface above the wire line at both ends of every contact-wire element (m): the
        depth of a worn wire's flat, added to the contact gap; None for new wires.
    wire_neighbours : ndarray (n_e, 2) int or None
        Per element, the element before its node a and the one after its node b on the same wire (-1: none;
        :func:`catsim_core.wire_shape.joint_neighbours`): the smooth wire of the damper's rate.
    wire_shape : WireShape or None
        The contact wires' cubic (``solver.contact_interpolation = "hermite"``,
        :mod:`catsim_core.wire_shape`); None: the contact point moves with the elements' chords.
    contact_kink : bool
        Whether the contact's series compliance has the in-element kink's mean
        (:meth:`contact_local_compliance`; ``solver.contact_kink``).
    compiled_points : bool
        Whether the wire's points, offsets and load vectors at a contact point (:meth:`wire_offset_m`,
        :meth:`sliding_offset_m`, :meth:`wire_point_m`, :meth:`contact_element_vector` on the cubic) and the
        outputs' line-wide part (:meth:`support_uplift_and_dropper_force`) are computed by numba kernels
        (``solver.kernels`` resolved to ``"compiled"``): the same numbers, several times faster per call.
    ties : Ties or None
        Springs kept out of ``k_struct``'s band (the crossing clamps; in ``k_struct``, not in the factor).
    """

    mass: np.ndarray
    k_struct: sp.csr_matrix
    rayleigh_mass_1_s: float
    rayleigh_stiffness_s: float
    clamp_top: np.ndarray
    clamp_messenger: np.ndarray
    clamp_stiffness_N_m: np.ndarray
    clamp_static_N: np.ndarray
    clamp_play_m: np.ndarray
    line_names: tuple[str, ...]
    wire_dofs: np.ndarray
    wire_static_m: np.ndarray
    wire_line: np.ndarray
    wire_lengths_m: np.ndarray
    wire_tension_N: np.ndarray
    wire_index: WireIndex
    support_uz: np.ndarray
    probe_dofs: np.ndarray
    dof_node_m: np.ndarray
    dof_component: np.ndarray
    cable: CableSystem | None = None
    wire_surface_lift_m: np.ndarray | None = None
    wire_neighbours: np.ndarray | None = None
    wire_shape: WireShape | None = None
    contact_kink: bool = True
    compiled_points: bool = False
    ties: Ties | None = None

    @property
    def n(self) -> int:
        """Number of reduced DOFs."""
        return len(self.mass)

    def __getstate__(self) -> dict:
        # the compiled point kernels' cache holds a module, which does not pickle (a model sent to another
        # process, a cached one): it is derived data, made again on first use
        return {k: v for k, v in vars(self).items() if k != "_point_kernels"}

    def __setstate__(self, state: dict) -> None:
        vars(self).update(state)

    def describe_dof(self, k: int) -> str:
        """Reduced DOF ``k`` in words: its component and its node's design position."""
        x, y, z = self.dof_node_m[k]
        name = ("ux", "uy", "uz", "rx", "ry", "rz")[int(self.dof_component[k])]
        return f"line DOF {k} ({name} of the node at x = {x:.2f} m, y = {y:+.3f} m, z = {z:.3f} m)"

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

    @cached_property
    def clamp_play_force_N(self) -> np.ndarray:
        """``k * play`` of each dropper clamp (N), (n_d,): the force a dropper slack in the static state needs
        before it pulls (0 for taut droppers)."""
        return self.clamp_stiffness_N_m * self.clamp_play_m

    @cached_property
    def clamp_law(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The clamps' tension law as arrays ``(messenger, top, offset_N, k_N_m)``: a clamp's would-be tension
        is ``offset + k (u[messenger] - u[top])`` (N), negative where it would push (slack)."""
        return (self.clamp_messenger, self.clamp_top, self.clamp_static_N - self.clamp_play_force_N,
                self.clamp_stiffness_N_m)

    def clamp_would_be_tension_N(self, u: np.ndarray, which: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Tension of the clamps ``which`` at the displacement ``u`` as if taut (N): static force plus
        ``k (stretch - play)``; negative means slack."""
        messenger, top, offset, k = self.clamp_law
        return offset[which] + k[which] * (u[messenger[which]] - u[top[which]])

    def clamp_tension_N(self, u: np.ndarray) -> np.ndarray:
        """Force in each dropper clamp at the displacement ``u`` (N), (n_d,); zero where slack."""
        return np.maximum(self.clamp_would_be_tension_N(u), 0.0)

    def support_uplift_and_dropper_force(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every OCL's contact wire uplift at each of its supports (m), (n_sup,), and :meth:`clamp_tension_N` (N),
        (n_d,), at the displacement ``u``: what a step's outputs read of the whole line."""
        sup = self.support_uz
        if self.compiled_points:
            kernels, _ = self._point_kernels
            messenger, top, offset, k = self.clamp_law
            return kernels.support_uplift_and_dropper_force(u, sup, messenger, top, offset, k)
        return np.where(sup >= 0, u[np.maximum(sup, 0)], 0.0), self.clamp_tension_N(u)

    def contact_element_vector(self, element: int, s: float, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reduced DOFs and weights of a unit force along ``normal`` at ``s`` on a contact wire element.

        With ``wire_shape`` (``solver.contact_interpolation = "hermite"``, the default) the contact point
        moves with the beam's cubic: forces and moments on both nodes (:mod:`catsim_core.wire_shape`).
        Without it, with the element's chord (linear interpolation of the nodal translations), the shape
        function of the cable action that carries the contact force. Either way the kink the force makes
        inside the element is added by :meth:`contact_local_compliance`.

        Returns
        -------
        dofs : ndarray (k,) int
        weights : ndarray (k,)
            Nodal forces per unit contact force (N/N); also the weights with which the nodal displacements
            make up the point's displacement along ``normal``.
        """
        if self.wire_shape is not None:
            if self.compiled_points:
                return self._point_kernels[0].cubic_unit_load(*self.cubic_load_arrays, element, s, normal)
            return self.wire_shape.unit_load(element, s, normal)
        w = np.concatenate([(1.0 - s) * normal, s * normal])
        dofs = self.wire_dofs[element].ravel()
        keep = dofs >= 0
        return dofs[keep], w[keep]

    def contact_local_compliance(self, element: int, s: float) -> float:
        """Deflection inside an element per unit point force relative to its chord (m/N): ``h / (6 T)``, the
        same at every ``s``.

        A taut string of length ``h`` and tension ``T`` under a point force at ``s h`` kinks by
        ``s (1 - s) h / T``: the part of the wire's response that nodal values cannot show. Added to the
        contact compliance, it removes the element-passing ripple (a force fluctuation at V / h) that the
        chord interpolation alone would give. It is added as its mean over the element, ``h / (6 T)``, not
        pointwise: pointwise it vanishes at the nodes, where the contact then meets a node's mass through
        nothing but the penalty law, whose damper holds strip and wire together in a step (``beta / dt`` =
        1e7 N/m against ``alpha`` = 5e4 N/m): there the step's force is the step's approach divided by a
        compliance about fourteen times smaller than mid-element (2.4e-7 against 3.3e-6 m/N at dt = 0.5 ms), and near the supports the force spiked at every node
        (EN 50318 at 250 km/h, h = 0.25 m, dt = 0.5 ms: 683-720 N at the element ends against 250-256 N
        between), lost contact, and did not converge as the step was halved. With the mean the contact's
        series compliance, and with it the pair's local frequency (about ``sqrt(6) c dt / h`` radians a step
        for the wave speed ``c``), is the same all along the element. The static point compliance is then off
        by at most ``h / (6 T)`` (at a node; ``h / (12 T)`` the other way at mid-element), 2e-6 m/N for a
        0.25 m element at 20 kN against elasticities of about 5e-4 m/N, and the difference goes as ``h``.
        ``s`` is accepted for the place of the point and does not enter. With ``solver.contact_kink = "none"``
        (``contact_kink`` False) it is 0, an analysis option: the raw force is then rougher, and with the
        tension on the beams' rotations (``solver.tension_stiffness = "consistent"``, nodes about as stiff as
        the tensioned wire) a coarse mesh is too stiff under the strip, so the filtered force converges more slowly
        in ``h`` too (the README's convergence section has both).
        """
        if not self.contact_kink:
            return 0.0
        return self.wire_lengths_m[element] / (6.0 * self.wire_tension_N[element])

    def surface_lift_m(self, element: int | np.ndarray, s: float | np.ndarray) -> float | np.ndarray:
        """Height of the running surface above the wire line at ``s`` on ``element`` (m): a worn wire's flat,
        interpolated along the element; 0 for new wires. ``element`` and ``s`` may be arrays of one shape."""
        if self.wire_surface_lift_m is None:
            return 0.0 * np.asarray(s, float)
        lift = self.wire_surface_lift_m[element]
        return (1.0 - s) * lift[..., 0] + s * lift[..., 1]

    def sliding_offset_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """The smooth wire through the displaced nodes (:func:`catsim_core.wire_shape.smooth_offset`) minus the
        wire the contact law uses (its chord, or its cubic with ``wire_shape``) at ``s`` (m), (3,).

        The contact damper's rate along the contact's path takes the strip's sliding along the wire from the
        smooth wire: the chords' corners at every node, and the bend a contact force makes inside its element
        on the beam's cubic (which sits still on the element while the force moves), would otherwise make the
        rate jump at every node or ripple along every element.
        """
        if self.wire_neighbours is None:
            return np.zeros(3)
        dofs, static, lengths = self._sliding_tables
        if self.compiled_points:
            kernels, arrays = self._point_kernels
            return kernels.sliding_offset(dofs, static, lengths, *arrays[2:], element, s, u,
                                          self.wire_shape is not None)
        d = dofs[element]
        disp = u[np.maximum(d, 0)] * (d >= 0)
        if self.wire_shape is None:
            return smooth_offset(s, static[element] + disp, lengths[element])
        # the smooth wire's static shape is taken as the cubic's (the offset is linear in the positions), so only
        # the displacements enter: the smooth wire through them, less the cubic's (NaN rows: no neighbour there).
        # For a straight wire the parabola rule on the static nodes would differ from the beams' static cubic
        # by up to 4e-5 m on EN 50318 (2.5e-4 m at the crossing's side line), which the rate would read as a
        # slope the strip slides over
        ends = np.where(np.isnan(static[element]), np.nan, disp)
        return smooth_offset(s, ends, lengths[element]) - self.wire_shape.displacement_offset_m(element, s, u)

    @property
    def cubic_load_arrays(self) -> tuple:
        """The compiled ``cubic_unit_load``'s arrays before the element: 12 reduced DOFs, axis, length (m)."""
        return self._point_kernels[1][2:5]

    @cached_property
    def _point_kernels(self) -> tuple:
        """The compiled point kernels (:mod:`catsim_core.solver._compiled`) and their arrays
        (:func:`_point_kernel_arrays`)."""
        from catsim_core.solver import _compiled

        return _compiled, _point_kernel_arrays(self.wire_dofs, self.wire_static_m, self.wire_shape)

    def wire_offset_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """The contact wire's cubic at ``s`` on ``element`` minus its displaced chord (m), (3,)
        (:meth:`WireShape.offset_m`); zeros for a line without a wire shape (its contact moves on the chords)."""
        if self.wire_shape is None:
            return np.zeros(3)
        if self.compiled_points:
            kernels, arrays = self._point_kernels
            return kernels.cubic_offset(*arrays[2:], element, s, u, True)
        return self.wire_shape.offset_m(element, s, u)

    @cached_property
    def _sliding_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per element, for :meth:`sliding_offset_m`: the translation DOFs (n_e, 3, 2, 3) and static end
        positions (n_e, 3, 2, 3; NaN where there is no neighbour) of the element before, the element and the
        element after, and their lengths (n_e, 3)."""
        assert self.wire_neighbours is not None
        n_e = len(self.wire_lengths_m)
        idx = np.stack([self.wire_neighbours[:, 0], np.arange(n_e), self.wire_neighbours[:, 1]], axis=1)
        missing = idx < 0
        idx = np.where(missing, np.arange(n_e)[:, None], idx)
        static = self.wire_static_m[idx].copy()
        static[missing] = np.nan
        return self.wire_dofs[idx], static, self.wire_lengths_m[idx]

    def wire_point_m(self, element: int, s: float, u: np.ndarray) -> np.ndarray:
        """Position of the point at ``s`` on a contact-wire element's running surface (its chord, or its cubic
        with ``wire_shape``, raised by a worn wire's flat, :meth:`surface_lift_m`), displaced by ``u`` (m),
        (3,)."""
        if self.compiled_points:
            kernels, arrays = self._point_kernels
            point = kernels.wire_point(*arrays, element, s, u, self.wire_shape is not None)
        else:
            d = self.wire_dofs[element]
            x = self.wire_static_m[element] + np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
            point = (1.0 - s) * x[0] + s * x[1]
            if self.wire_shape is not None:
                point += self.wire_shape.offset_m(element, s, u)
        if self.wire_surface_lift_m is not None:
            point[2] += self.surface_lift_m(element, s)
        return point


def _point_kernel_arrays(wire_dofs: np.ndarray, wire_static_m: np.ndarray, shape: WireShape | None) -> tuple:
    """The arrays of the compiled point kernels, contiguous and typed: the wires' DOFs and static ends, and the
    cubic's node DOFs, axes, lengths and bends (empty without a wire shape)."""
    if shape is None:
        cubic = (np.zeros((0, 12), np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2, 3)))
    else:
        cubic = (np.ascontiguousarray(shape.node_dofs, np.int64), np.ascontiguousarray(shape.axis, float),
                 np.ascontiguousarray(shape.length_m, float), np.ascontiguousarray(shape.bend_m, float))
    return (np.ascontiguousarray(wire_dofs, np.int64), np.ascontiguousarray(wire_static_m, float), *cubic)


@dataclass(frozen=True)
class PantographSystem:
    """One pantograph as a run steps it: its matrices and panhead, its contact law and its lift.

    Attributes
    ----------
    model : PantographModel
        Matrices, load vectors, contact elements and stoppers (:mod:`catsim_core.pantograph.model`).
    contact_stiffness_N_m, contact_damping_Ns_m : float
        Penalty law ``F = alpha x_r + beta x_r'`` of its contact pairs.
    lift_N : float
        Uplift at the run speed: the static uplift plus the aerodynamic lift law's value (N), before the
        per-step extra lift of the inputs.
    """

    model: PantographModel
    contact_stiffness_N_m: float
    contact_damping_Ns_m: float
    lift_N: float

    @cached_property
    def part_kind(self) -> tuple[int, ...]:
        """Kind of each panhead part: 0 for a collector strip, 1 for a horn."""
        return tuple(0 if kind == STRIP else 1 for _name, kind in self.model.parts)


@dataclass(frozen=True)
class RunPlan:
    """Time grid and the pantographs' nominal path: ``t = n dt``, pantograph ``i`` at ``start_m[i] + V t``.

    Attributes
    ----------
    newmark : NewmarkConstants
        Time step and Newmark parameters.
    speed_m_s : float
        Train speed (m/s); 0 for a standing train (no passage: ``n_steps`` is 0).
    start_m : ndarray (n_p,)
        Position of every pantograph along its track at t = 0 (m).
    n_steps : int
        Steps for the leading pantograph to run the passage (0 for a standing train).
    track : Alignment
        The track the pantographs run on.
    track_frame : ndarray (3, 3) or None
        Its constant frame when it is straight, level and without cant (the alignment is then not
        evaluated every step).
    """

    newmark: NewmarkConstants
    speed_m_s: float
    start_m: np.ndarray
    n_steps: int
    track: Alignment
    track_frame: np.ndarray | None

    @property
    def dt(self) -> float:
        """Time step (s)."""
        return self.newmark.dt

    def pantograph_x_m(self, step: int | np.ndarray) -> np.ndarray:
        """Nominal position of every pantograph along the line at step ``step`` (m), shape (n_p,).

        ``step`` may be an integer array of shape (k, 1): then shape (k, n_p), the same numbers.
        """
        return self.start_m + self.speed_m_s * (step * self.dt)

    def pantograph_position_m(self, i: int, step: int) -> float:
        """``pantograph_x_m(step)[i]``, the same number, in float arithmetic: an FMU reads it on every
        communication step, where numpy on a one-element array costs more than the sum itself."""
        return self._start_list[i] + self.speed_m_s * (step * self.dt)

    @cached_property
    def _start_list(self) -> list[float]:
        return self.start_m.tolist()

    def base_points(self, x_m: np.ndarray, height_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Base points ``height_m`` above rail at positions ``x_m`` along the track and the track frames there.

        Returns
        -------
        points_m : ndarray (k, 3)
        frames : ndarray (k, 3, 3)
            Columns: running, lateral (left), vertical directions of the (canted) track.
        """
        x_m = np.asarray(x_m, float)
        frame = self.track_frame
        if frame is not None:
            origin = np.asarray(self.track.params.origin_m, float)
            points = origin[None, :] + x_m[:, None] * frame[:, 0][None, :] + (frame[:, 2] * height_m)[None, :]
            return points, np.broadcast_to(frame, (len(x_m), 3, 3))
        frames = self.track.frame(x_m).reshape(-1, 3, 3)
        return self.track.point(x_m).reshape(-1, 3) + frames[:, :, 2] * height_m, frames


@dataclass(frozen=True)
class SolverOptions:
    """How the steps are solved.

    Attributes
    ----------
    mode : {"linearized", "nonlinear"}
    kernels : {"auto", "compiled", "numpy"}
        Implementation of the line-wide passes, resolved where the stepper is built
        (:func:`catsim_core.solver.kernels.resolve_kernels`).
    influence_tolerance : float
        Relative size below which a condensation window's tail is dropped.
    factor : {"one_sided", "two_sided"}
        Banded factor of the effective matrix (:class:`catsim_core.solver.twisted.TwistedCholesky`).
    threads : int
        Threads of the line-wide sweeps (2: the two-sided factor's chains on two cores).
    newton_tolerance_m : float
        The nonlinear mode's iterations stop when the out-of-balance force divided by the iteration matrix's
        diagonal is at most this at every DOF (m).
    max_newton_iterations : int
    contact_rate : {"path", "wire_point"}
        The contact damper's penetration rate: along the contact's path, or at a fixed point of the wire.
    """

    mode: Literal["linearized", "nonlinear"]
    kernels: Literal["auto", "compiled", "numpy"]
    influence_tolerance: float
    newton_tolerance_m: float
    max_newton_iterations: int
    factor: Literal["one_sided", "two_sided"] = "one_sided"
    threads: int = 1
    contact_rate: Literal["path", "wire_point"] = "path"


@dataclass(frozen=True)
class System:
    """Everything a time stepper reads, fixed for the run."""

    line: LineSystem
    pantographs: tuple[PantographSystem, ...]
    plan: RunPlan
    options: SolverOptions

    @property
    def n(self) -> int:
        return self.line.n

    @property
    def dt(self) -> float:
        return self.plan.dt
