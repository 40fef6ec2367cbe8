"""Layout of a catenary along a track (simple, stitched or compound): nodes, beams, droppers, supports, terminations.

Axes: X along the track from the first support, Y lateral (left), Z vertical above rail level.

The mesh puts a station at every support, every dropper and at most ``element_length_m`` apart in
between. Each station has a contact wire node and a messenger node; a dropper station also has the
dropper-top node, separate from the messenger node and joined to it by the clamp's three springs (large
in X and Y, ``clamp_stiffness_N_m`` in Z, slack when the dropper stops pulling), as in Koyama et al.
(2021), section 2.1. Nodes are numbered station by station (contact wire, dropper top, messenger), so the
matrices are banded.

Two more catenary types (:class:`~catsim_core.scenario.LineParams`):

- **stitched**: at every interior support a stitch wire, clamped to the messenger ``length_m / 2`` either
  side of the support, has a node at each station between its clamps (straight in plan from clamp to clamp,
  numbered just below the messenger node); the droppers there hang from it. The clamps are the messenger
  nodes at the clamp stations (a rigid clamp), so between them the messenger carries its tension less the
  stitch wire's.
- **compound**: an auxiliary messenger between messenger and contact wire has a node at every station (in
  the contact wire's plan position). The droppers run from it up to the messenger; hangers, each with its
  top node and clamp springs like a dropper, run from the contact wire up to it. It rests on its own
  support at every support.

Within a station nodes are numbered contact wire, [hanger top], [auxiliary messenger], [dropper top],
[stitch wire], messenger; a simple line's numbering is the same as without the two types.

The design (reference) configuration comes from :mod:`catsim_core.ocl.formfinding`: contact wire at its
design heights, messenger hanging under its weight and the dropper forces. Every element's rest length
and every support's preload are set so that the design configuration is in equilibrium under gravity,
the wires' bending left out. A contact wire is straight when free of bending
(``line.contact_wire_rest_shape = "straight"``, the default): in the design polyline it is bent at every
node, most at the steady arms (on EN 50318 0.0099 rad vertically, 0.0166 rad with the stagger's turn in
plan), and that bending is applied afterwards as a load on the
installed line (:func:`contact_wire_straightening`), which the static solve answers by rounding the corners
over about ``sqrt(EI / T)``. With ``"installed"`` the design polyline itself is free of bending, corners
included. The other wires' bending-free shape is their design shape (the moments of the sag, below 1 N m,
are neglected; a messenger's corner over its support is the saddle's). Temperature change and cross wind
are applied afterwards too, as loads on this installed line, and the static solve finds the new
equilibrium.

Terminations at the first and last support: ``fixed`` constrains ux, uy, uz and the torsion rx of both
wires; ``compensated`` frees ux and applies the nominal tension there as a constant force (a balance
weight), so the tension stays nominal when the wire expands.

:func:`build_line` is a pipeline of steps, each a function of frozen parameters and arrays that returns
arrays or a frozen dataclass and modifies none of its inputs:

1. :func:`stations` along the line, :func:`registration_points` (stagger and height at the supports) and
   :func:`auxiliary_registration`;
2. :func:`node_numbers`, :func:`wire_elements` (connectivity and section properties), :func:`point_masses`;
   :func:`worn_elements` (a worn contact wire's section, used from step 4's rest lengths on: the droppers are
   those of the new wire);
3. :func:`chord_positions`, then :func:`design_form` (passes of :func:`hang_wires` under
   :func:`nodal_weights`, the messenger and its stitch wires by :func:`hang_messenger`, a stitched line's
   plan by :func:`stitched_plan` between passes): node heights, dropper (and hanger) forces and lengths;
4. :func:`design_axial_forces` (the messenger's by :func:`messenger_tension_N`), :func:`rest_lengths`,
   :func:`dropper_clamp_preloads`, :func:`line_springs` (in the order of :func:`spring_index`),
   :func:`gravity_load`, :func:`support_preloads`: the design state in equilibrium;
5. :func:`terminations`, :func:`balance_weights`, :func:`wind_load`, :func:`contact_wire_straightening`,
   :func:`rayleigh_coefficients`, and the :class:`OclModel`.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from catsim_core import wire_shape, wires
from catsim_core.alignment import Alignment, straight_track
from catsim_core.fem.model import (
    DOF_PER_NODE,
    BeamSet,
    SpringSet,
    Structure,
    beam_operators,
    element_forces,
    lumped_mass_diagonal,
)
from catsim_core.ocl import formfinding, measured
from catsim_core.params import ParameterError, parameter_error
from catsim_core.scenario import EnvironmentParams, LineParams
from catsim_core.wear import worn_section

GROUPS = ("contact_wire", "messenger", "dropper", "stitch_wire", "auxiliary_wire", "hanger")
CONTACT_WIRE, MESSENGER, DROPPER, STITCH_WIRE, AUXILIARY_WIRE, HANGER = 0, 1, 2, 3, 4, 5
"""Beam group indices, into :data:`GROUPS`."""


@dataclass(frozen=True)
class OclModel:
    """A laid-out overhead contact line: the structure plus the index arrays that name its parts.

    Attributes
    ----------
    structure : Structure
    station_x_m : ndarray (n_st,)
    contact_nodes, messenger_nodes : ndarray (n_st,) int
    contact_beams, messenger_beams : ndarray (n_st - 1,) int
        Beam indices of the contact wire and of the messenger, in order along the line.
    dropper_station : ndarray (n_d,) int
        Station of every tension-only link: the droppers, then (compound catenary) the hangers.
    dropper_top_nodes : ndarray (n_d,) int
    dropper_clamps : ndarray (n_d,) int
        Spring indices of the vertical (slack) clamp springs.
    dropper_length_m : ndarray (n_d,)
        Length in the design configuration (from the node it holds to the node it hangs from).
    dropper_force_N : ndarray (n_d,)
        Design tension at the clamp.
    support_station : ndarray (n_sup,) int
    design_contact_height_m : ndarray (n_st,)
    rayleigh_mass_1_s, rayleigh_stiffness_s : float
        Rayleigh damping coefficients a0, a1 in ``C = a0 M + a1 K``.
    dropper_lower_nodes : ndarray (n_d,) int
        The node each link holds: a contact wire node, or for a compound catenary's droppers an auxiliary
        messenger node.
    dropper_hangs_from : ndarray (n_d,) int
        Group (:data:`GROUPS`) of the wire each link hangs from: MESSENGER, STITCH_WIRE, or AUXILIARY_WIRE
        for a hanger.
    auxiliary_nodes : ndarray (n_st,) or (0,) int
    auxiliary_beams : ndarray (n_st - 1,) or (0,) int
        The auxiliary messenger's nodes and beams along the line (empty unless compound).
    stitch_nodes, stitch_beams : ndarray int
        Every stitch wire's own nodes (its clamps are messenger nodes) and beams (empty unless stitched).
    contact_wear_depth_m : ndarray (n_st,)
        Depth of the wear flat at each contact wire node (m; 0 for a new wire): the running surface the
        panhead touches is that much above the new wire's, whose bottom the model's wire line stands for.
    measured : MeasuredLine or None
        What form-finding made of the line's measured geometry (``[line.measured]``), None without one.
    """

    structure: Structure
    station_x_m: np.ndarray
    contact_nodes: np.ndarray
    messenger_nodes: np.ndarray
    contact_beams: np.ndarray
    messenger_beams: np.ndarray
    dropper_station: np.ndarray
    dropper_top_nodes: np.ndarray
    dropper_clamps: np.ndarray
    dropper_length_m: np.ndarray
    dropper_force_N: np.ndarray
    support_station: np.ndarray
    design_contact_height_m: np.ndarray
    rayleigh_mass_1_s: float
    rayleigh_stiffness_s: float
    dropper_lower_nodes: np.ndarray
    dropper_hangs_from: np.ndarray
    auxiliary_nodes: np.ndarray
    auxiliary_beams: np.ndarray
    stitch_nodes: np.ndarray
    stitch_beams: np.ndarray
    contact_wear_depth_m: np.ndarray
    measured: measured.MeasuredLine | None = None

    @property
    def support_contact_nodes(self) -> np.ndarray:
        return self.contact_nodes[self.support_station]


@dataclass(frozen=True)
class Stations:
    """Stations of the mesh along a line: where the contact wire and the messenger each have a node.

    Attributes
    ----------
    x_m : ndarray (n_st,)
        Position along the line from its first support (m), increasing.
    span : ndarray (n_st,) int
        Span of each station (the last support counts in the last span).
    fraction : ndarray (n_st,)
        Position inside its span, 0 at the span's first support, 1 at the last support (-).
    dropper : ndarray (n_d,) int
        Station index of each dropper, in order along the line.
    support : ndarray (n_sup,) int
        Station index of each support, ``n_sup = n_spans + 1``.
    hanger : ndarray (n_h,) int
        Station index of each hanger of a compound catenary (empty otherwise); a line with hangers has an
        auxiliary messenger node at every station.
    stitch_clamps : ndarray (n_sw, 2) int
        Stations of the two clamps of each stitch wire (before and after its support); the stitch wire has a
        node at every station strictly between them.
    """

    x_m: np.ndarray
    span: np.ndarray
    fraction: np.ndarray
    dropper: np.ndarray
    support: np.ndarray
    hanger: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    stitch_clamps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))


def stations(line: LineParams, element_length_m: float, extra_m=()) -> Stations:
    """The stations of a line: its supports, droppers, hangers, stitch wire clamps, the ``extra_m`` points,
    and in between.

    Every span gets stations at its supports, its droppers (and hangers), the clamps of the stitch wires
    of its supports and at the ``extra_m`` positions inside it (crossing clamps), and between two of these
    marks the fewest equal elements no longer than ``element_length_m``.

    Parameters
    ----------
    line : LineParams
    element_length_m : float
        Largest element length (m).
    extra_m : sequence of float
        Positions along the line from its first support that must be stations (m); those within 1 um of a
        support are left out.

    Returns
    -------
    Stations
    """
    span = line.span_length_m
    hangers = line.auxiliary_wire.hanger.positions_m if line.auxiliary_wire is not None else ()
    half = line.stitch_wire.length_m / 2 if line.stitch_wire is not None else None
    xs: list[float] = []
    spans: list[int] = []
    fracs: list[float] = []
    d_st: list[int] = []
    s_st: list[int] = []
    h_st: list[int] = []
    clamp_after: list[int] = []  # the stitch wire clamp after each interior support, in the span it starts
    clamp_before: list[int] = []  # and the one before it, in the span before
    for k in range(line.n_spans):
        # stitch wires at the interior supports only: after support k if k > 0, before k + 1 if not the last
        clamps = () if half is None else (*((half,) if k > 0 else ()), *((span - half,) if k < line.n_spans - 1 else ()))
        marks = sorted({0.0, *line.dropper.positions_m, span, *hangers, *clamps,
                        *(e - k * span for e in extra_m if k * span + 1e-6 < e < (k + 1) * span - 1e-6)})
        s_st.append(len(xs))
        for a, b in itertools.pairwise(marks):
            if a in line.dropper.positions_m:
                d_st.append(len(xs))
            if a in hangers:
                h_st.append(len(xs))
            if a in clamps:
                (clamp_after if a == half else clamp_before).append(len(xs))
            n = int(np.ceil((b - a) / element_length_m - 1e-9))
            for local in np.linspace(a, b, n + 1)[:-1]:
                xs.append(k * span + local)
                spans.append(k)
                fracs.append(local / span)
    s_st.append(len(xs))
    xs.append(line.length_m)
    spans.append(line.n_spans - 1)
    fracs.append(1.0)
    return Stations(np.array(xs), np.array(spans), np.array(fracs), np.array(d_st, int), np.array(s_st, int),
                    hanger=np.array(h_st, int), stitch_clamps=np.stack([np.array(clamp_before, int),
                                                                        np.array(clamp_after, int)], axis=1))


def support_positions_m(line: LineParams) -> np.ndarray:
    """Where the line's supports are along its track (m), (n_spans + 1,)."""
    return line.start_m + line.span_length_m * np.arange(line.n_spans + 1)


def registration_points(line: LineParams, alignment: Alignment) -> tuple[np.ndarray, np.ndarray]:
    """Contact wire and messenger positions at every support (m), each (n_sup, 3).

    The track's centre line at the support, moved sideways (horizontally, normal to the track) by the
    stagger and up by the height above rail.
    """
    s_sup = support_positions_m(line)
    n_sup = len(s_sup)
    sign = np.where(np.arange(n_sup) % 2 == 0, 1.0, -1.0)
    stagger = np.array(line.stagger_at_supports_m) if line.stagger_at_supports_m else line.stagger_m * sign
    m_stagger = stagger if line.messenger_stagger_m is None else line.messenger_stagger_m * sign
    height = (np.array(line.height_at_supports_m) if line.height_at_supports_m
              else np.full(n_sup, line.contact_wire_height_m))
    centre = np.atleast_2d(alignment.point(s_sup))
    lateral = alignment.frame(s_sup, cant=False)[:, :, 1]
    up = np.array([0.0, 0.0, 1.0])
    contact = centre + lateral * stagger[:, None] + up * height[:, None]
    messenger = centre + lateral * m_stagger[:, None] + up * (height + line.system_height_m)[:, None]
    return contact, messenger


def auxiliary_registration(line: LineParams, contact_reg_m: np.ndarray) -> np.ndarray:
    """Auxiliary messenger positions at every support (m), (n_sup, 3): ``auxiliary_wire.height_m`` above
    the contact wire's (its hangers vertical); empty (0, 3) on a line without one."""
    if line.auxiliary_wire is None:
        return np.zeros((0, 3))
    return contact_reg_m + np.array([0.0, 0.0, line.auxiliary_wire.height_m])


@dataclass(frozen=True)
class NodeNumbers:
    """Node numbers of a line, station by station: contact wire, [hanger top], [auxiliary messenger],
    [dropper top], [stitch wire], messenger.

    Attributes
    ----------
    contact, messenger : ndarray (n_st,) int
        Contact wire and messenger node of each station.
    dropper_top : ndarray (n_d,) int
        Dropper-top node of each dropper (between the two nodes of its station).
    n_nodes : int
    hanger_top : ndarray (n_h,) int
        Top node of each hanger (compound catenary; empty otherwise).
    auxiliary : ndarray (n_st,) or (0,) int
        Auxiliary messenger node of each station (compound catenary; empty otherwise).
    stitch : ndarray (n_st,) int
        Stitch wire node of each station, -1 where there is none.
    """

    contact: np.ndarray
    messenger: np.ndarray
    dropper_top: np.ndarray
    n_nodes: int
    hanger_top: np.ndarray
    auxiliary: np.ndarray
    stitch: np.ndarray

    def dropper_lower(self, st: Stations) -> np.ndarray:
        """The node each dropper holds (n_d,): the contact wire's, or the auxiliary messenger's if there is one."""
        return (self.auxiliary if len(self.auxiliary) else self.contact)[st.dropper]

    def dropper_upper(self, st: Stations) -> np.ndarray:
        """The node each dropper hangs from (n_d,): the stitch wire's where there is one, else the messenger's."""
        s = self.stitch[st.dropper]
        return np.where(s >= 0, s, self.messenger[st.dropper])


def node_numbers(st: Stations) -> NodeNumbers:
    """Number the nodes station by station (contact wire, hanger top at a hanger station, auxiliary
    messenger on a line with hangers, dropper top at a dropper station, stitch wire inside its clamps,
    messenger), so that every element joins nodes of one station or of two neighbouring ones and the
    matrices are banded.

    Parameters
    ----------
    st : Stations

    Returns
    -------
    NodeNumbers
    """
    n_st = len(st.x_m)
    is_drop, is_hanger, in_stitch = np.zeros(n_st, bool), np.zeros(n_st, bool), np.zeros(n_st, bool)
    is_drop[st.dropper] = True
    is_hanger[st.hanger] = True
    for before, after in st.stitch_clamps:
        in_stitch[before + 1:after] = True
    has_aux = np.full(n_st, len(st.hanger) > 0)
    per_station = 2 + is_drop.astype(int) + is_hanger + has_aux + in_stitch
    first = np.concatenate([[0], np.cumsum(per_station)[:-1]])
    return NodeNumbers(
        contact=first, messenger=first + per_station - 1,
        dropper_top=first[st.dropper] + 1 + is_hanger[st.dropper] + has_aux[st.dropper],
        n_nodes=int(first[-1] + per_station[-1]),
        hanger_top=first[st.hanger] + 1,
        auxiliary=(first + 1 + is_hanger)[has_aux],
        stitch=np.where(in_stitch, first + per_station - 2, -1))


def stitch_wire_nodes(st: Stations, nodes: NodeNumbers) -> list[np.ndarray]:
    """Every stitch wire's nodes in order along the line, its clamps (messenger nodes) at both ends."""
    return [np.concatenate([[nodes.messenger[a]], nodes.stitch[a + 1:b], [nodes.messenger[b]]])
            for a, b in st.stitch_clamps]


def chord_positions(st: Stations, nodes: NodeNumbers, contact_reg_m: np.ndarray,
                    messenger_reg_m: np.ndarray, auxiliary_reg_m: np.ndarray | None = None) -> np.ndarray:
    """Node positions before form-finding: the wires in straight chords between their registration points.

    In plan each wire runs straight between its registration points, a stitch wire between its clamps;
    the messenger, stitch wires and the dropper tops are at the chord between the messenger support
    heights, the auxiliary messenger and the hanger tops at the chord between its own; the contact wire is
    at rail level (z = 0). This is the first guess form-finding starts from: only the first pass's element
    weights depend on it (those of the droppers, as long as the messenger height there, above all).

    Parameters
    ----------
    st : Stations
    nodes : NodeNumbers
    contact_reg_m, messenger_reg_m : ndarray (n_sup, 3)
        Registration points of the contact wire and of the messenger (m), from :func:`registration_points`.
    auxiliary_reg_m : ndarray (n_sup, 3), optional
        Those of the auxiliary messenger (:func:`auxiliary_registration`), on a line with one.

    Returns
    -------
    ndarray (n_nodes, 3)
        Node positions (m).
    """
    span, frac = st.span, st.fraction
    f = frac[:, None]
    plan_c = (1.0 - f) * contact_reg_m[span, :2] + f * contact_reg_m[span + 1, :2]
    plan_m = (1.0 - f) * messenger_reg_m[span, :2] + f * messenger_reg_m[span + 1, :2]
    pos = np.zeros((nodes.n_nodes, 3))
    pos[nodes.contact, :2] = plan_c
    pos[nodes.messenger, :2] = plan_m
    h_m = messenger_reg_m[:, 2]
    pos[nodes.messenger, 2] = (1.0 - frac) * h_m[span] + frac * h_m[span + 1]
    for a, b in st.stitch_clamps:
        # free at the support, a stitch wire runs straight in plan between its clamps
        f_s = ((st.x_m[a + 1:b] - st.x_m[a]) / (st.x_m[b] - st.x_m[a]))[:, None]
        pos[nodes.stitch[a + 1:b], :2] = (1.0 - f_s) * plan_m[a] + f_s * plan_m[b]
        pos[nodes.stitch[a + 1:b], 2] = pos[nodes.messenger[a + 1:b], 2]
    pos[nodes.dropper_top] = pos[nodes.dropper_upper(st)]
    if len(nodes.auxiliary):
        assert auxiliary_reg_m is not None, "a line with an auxiliary messenger needs its registration points"
        h_a = auxiliary_reg_m[:, 2]
        pos[nodes.auxiliary, :2] = plan_c
        pos[nodes.auxiliary, 2] = (1.0 - frac) * h_a[span] + frac * h_a[span + 1]
        pos[nodes.hanger_top] = pos[nodes.auxiliary[st.hanger]]
    return pos


@dataclass(frozen=True)
class Elements:
    """The beam elements of a line and their wires' section properties (all arrays (n_e,), SI units).

    Elements are numbered contact wire (``n_st - 1``, along the line), messenger (``n_st - 1``), droppers
    (``n_d``, from the node they hold up to the dropper top), then the stitch wires (each from clamp to
    clamp), the auxiliary messenger (``n_st - 1``) and the hangers (``n_h``, from the contact wire node up to
    the hanger top), where the line has them.

    Attributes
    ----------
    nodes : ndarray (n_e, 2) int
        End nodes.
    group : ndarray (n_e,) int
        Index into :data:`GROUPS`.
    ea_N, ei_Nm2, gj_Nm2 : ndarray (n_e,)
        Axial, bending (both axes) and torsional stiffness.
    mass_per_length_kg_m, polar_radius_sq_m2, thermal_expansion_1_K, diameter_m : ndarray (n_e,)
    """

    nodes: np.ndarray
    group: np.ndarray
    ea_N: np.ndarray
    ei_Nm2: np.ndarray
    gj_Nm2: np.ndarray
    mass_per_length_kg_m: np.ndarray
    polar_radius_sq_m2: np.ndarray
    thermal_expansion_1_K: np.ndarray
    diameter_m: np.ndarray

    def beam_set(self, rest_length_m: np.ndarray) -> BeamSet:
        """The elements as beams of rest length ``rest_length_m`` (m), (n_e,); round sections."""
        return BeamSet(self.nodes, rest_length_m, self.ea_N, self.ei_Nm2, self.ei_Nm2, self.gj_Nm2,
                       self.mass_per_length_kg_m, self.polar_radius_sq_m2, self.group)


def wire_elements(line: LineParams, st: Stations, nodes: NodeNumbers) -> Elements:
    """Connectivity of the wires and droppers (and hangers), with their wires' properties.

    Parameters
    ----------
    line : LineParams
        Its contact wire, messenger (with their overrides), dropper wire type, stitch and auxiliary wires.
    st : Stations
    nodes : NodeNumbers

    Returns
    -------
    Elements
    """
    c, m = nodes.contact, nodes.messenger
    blocks = [(np.stack([c[:-1], c[1:]], 1), CONTACT_WIRE), (np.stack([m[:-1], m[1:]], 1), MESSENGER),
              (np.stack([nodes.dropper_lower(st), nodes.dropper_top], 1), DROPPER)]
    wire_of_group = {CONTACT_WIRE: line.contact_wire.resolved(), MESSENGER: line.messenger.resolved(),
                     DROPPER: wires.wire_type(line.dropper.type)}
    if line.stitch_wire is not None:
        chains = stitch_wire_nodes(st, nodes)
        blocks.append((np.concatenate([np.stack([w[:-1], w[1:]], 1) for w in chains]), STITCH_WIRE))
        wire_of_group[STITCH_WIRE] = line.stitch_wire.resolved()
    if line.auxiliary_wire is not None:
        a = nodes.auxiliary
        blocks.append((np.stack([a[:-1], a[1:]], 1), AUXILIARY_WIRE))
        blocks.append((np.stack([c[st.hanger], nodes.hanger_top], 1), HANGER))
        wire_of_group[AUXILIARY_WIRE] = line.auxiliary_wire.resolved()
        wire_of_group[HANGER] = wires.wire_type(line.auxiliary_wire.hanger.type)
    connectivity = np.concatenate([b for b, _ in blocks])
    group = np.concatenate([np.full(len(b), g) for b, g in blocks])

    def per_element(name: str) -> np.ndarray:
        return np.array([getattr(wire_of_group[gi], name) for gi in group])

    return Elements(connectivity, group, per_element("ea_N"), per_element("ei_Nm2"), per_element("gj_Nm2"),
                    per_element("mass_per_length_kg_m"), per_element("polar_radius_sq_m2"),
                    per_element("thermal_expansion_1_K"), per_element("diameter_m"))


def worn_elements(line: LineParams, st: Stations, elements: Elements) -> Elements:
    """The elements with the contact wire's section reduced where it is worn (``line.worn_wire``).

    Each contact-wire element takes the residual height at its midpoint; its mass per length and ``EA`` scale
    with the remaining area, its ``EI`` and ``GJ`` with the worn round section's second and polar moments
    (:func:`catsim_core.wear.worn_section`). Without a worn wire, ``elements`` itself.

    Parameters
    ----------
    line : LineParams
    st : Stations
    elements : Elements
        The new wires, from :func:`wire_elements` (the contact wire's elements first, in order along the line).

    Returns
    -------
    Elements
    """
    if line.worn_wire is None:
        return elements
    cw = line.contact_wire.resolved()
    x_mid = line.start_m + 0.5 * (st.x_m[:-1] + st.x_m[1:])
    section = worn_section(wear_depth_m(line, x_mid), cw.diameter_m, cw.nominal_area_m2)
    n = len(x_mid)

    def scaled(values: np.ndarray, factor: np.ndarray) -> np.ndarray:
        out = values.copy()
        out[:n] = values[:n] * factor
        return out

    return replace(elements, ea_N=scaled(elements.ea_N, section.area_factor),
                   mass_per_length_kg_m=scaled(elements.mass_per_length_kg_m, section.area_factor),
                   ei_Nm2=scaled(elements.ei_Nm2, section.bending_factor),
                   gj_Nm2=scaled(elements.gj_Nm2, section.torsion_factor))


def point_masses(line: LineParams, st: Stations, nodes: NodeNumbers) -> np.ndarray:
    """Lumped masses of the fittings: steady arms and supports, dropper (and hanger) clamps on both of their
    wires, stitch wire clamps on the messenger, the concentrated masses on the contact wire (at its station
    nearest to each; :func:`build_line` makes their positions stations).

    Parameters
    ----------
    line : LineParams
    st : Stations
    nodes : NodeNumbers

    Returns
    -------
    ndarray (n_nodes, 6)
        Extra nodal mass (kg) on the translations; zero on the rotations.
    """
    point_mass = np.zeros((nodes.n_nodes, 6))
    point_mass[nodes.contact[st.support], :3] += line.steady_arm.mass_kg
    point_mass[nodes.messenger[st.support], :3] += line.messenger_support.mass_kg
    point_mass[nodes.dropper_lower(st), :3] += line.dropper.contact_clamp_mass_kg
    point_mass[nodes.dropper_upper(st), :3] += line.dropper.messenger_clamp_mass_kg
    if line.stitch_wire is not None:
        point_mass[nodes.messenger[st.stitch_clamps.ravel()], :3] += line.stitch_wire.clamp_mass_kg
    for m in line.contact_wire_masses:
        point_mass[nodes.contact[int(np.argmin(np.abs(st.x_m - (m.x_m - line.start_m))))], :3] += m.mass_kg
    if line.auxiliary_wire is not None:
        aw = line.auxiliary_wire
        point_mass[nodes.auxiliary[st.support], :3] += aw.support.mass_kg
        point_mass[nodes.contact[st.hanger], :3] += aw.hanger.contact_clamp_mass_kg
        point_mass[nodes.auxiliary[st.hanger], :3] += aw.hanger.auxiliary_clamp_mass_kg
    return point_mass


def nodal_weights(positions_m: np.ndarray, elements: Elements, point_mass: np.ndarray,
                  gravity_m_s2: float) -> np.ndarray:
    """Weight of every node: the lumped mass of its elements (at these positions) and fittings, times g.

    Parameters
    ----------
    positions_m : ndarray (n_nodes, 3)
        Node positions (m); the elements' lengths, hence the droppers' weights, follow from them.
    elements : Elements
    point_mass : ndarray (n_nodes, 6)
        Fitting masses (kg), from :func:`point_masses`.
    gravity_m_s2 : float

    Returns
    -------
    ndarray (n_nodes,)
        Downward nodal weight (N).
    """
    n_nodes = len(positions_m)
    lumped = Structure(positions_m, elements.beam_set(np.ones(len(elements.nodes))), SpringSet.empty(), point_mass,
                       np.zeros(0, int), np.zeros(DOF_PER_NODE * n_nodes), GROUPS)
    return lumped_mass_diagonal(lumped, beam_operators(lumped))[2::DOF_PER_NODE] * gravity_m_s2


def contact_attachments(line: LineParams, st: Stations, contact_reg_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the contact wire is held (supports and droppers; supports and hangers on a compound catenary)
    and its design heights there.

    The design height is the chord between the two support heights of the span minus the pre-sag parabola
    ``4 p f (1 - f)`` (``f`` the fraction of the span, ``p`` = ``presag_m``).

    Parameters
    ----------
    line : LineParams
    st : Stations
    contact_reg_m : ndarray (n_sup, 3)
        Contact wire registration points (m).

    Returns
    -------
    stations : ndarray (n_sup + n_d,) int
        Station indices of the attachments, increasing.
    height_m : ndarray (n_sup + n_d,)
        Design contact wire heights there (m).
    """
    held = st.hanger if line.auxiliary_wire is not None else st.dropper
    attach = np.sort(np.concatenate([held, st.support]))
    return attach, _design_line(line, st, attach, contact_reg_m)


def auxiliary_attachments(line: LineParams, st: Stations, contact_reg_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where a compound catenary's auxiliary messenger is held (droppers and supports; of the supports only
    the line's ends where its fitting is free vertically) and its design heights there: the contact wire's
    design line (:func:`contact_attachments`) plus ``auxiliary_wire.height_m``."""
    assert line.auxiliary_wire is not None
    held = st.support if line.auxiliary_wire.support.vertical_stiffness_N_m > 0.0 else st.support[[0, -1]]
    attach = np.sort(np.concatenate([st.dropper, held]))
    return attach, _design_line(line, st, attach, contact_reg_m) + line.auxiliary_wire.height_m


def _design_line(line: LineParams, st: Stations, stations_: np.ndarray, contact_reg_m: np.ndarray) -> np.ndarray:
    """The contact wire's design line at the given stations (m): support chord minus the pre-sag parabola."""
    fa, ka = st.fraction[stations_], st.span[stations_]
    h_c = contact_reg_m[:, 2]
    return formfinding.design_contact_heights(fa, 1.0, (1.0 - fa) * h_c[ka] + fa * h_c[ka + 1], line.presag_m)


@dataclass(frozen=True)
class DesignForm:
    """The design (installed) configuration of a line, from form-finding.

    Attributes
    ----------
    positions_m : ndarray (n_nodes, 3)
        Node positions (m): plan positions as laid out, heights found.
    contact_height_m, messenger_height_m : ndarray (n_st,)
        Wire heights at every station (m).
    dropper_force_N : ndarray (n_d,)
        Upward force each dropper gives the wire it holds (N): the contact wire, or the auxiliary messenger.
    dropper_length_m : ndarray (n_d,)
        Height of the node each dropper hangs from (messenger or stitch wire) minus that of the node it
        holds (m).
    auxiliary_height_m : ndarray (n_st,) or (0,)
        Auxiliary messenger height at every station (m), compound catenary only.
    hanger_force_N, hanger_length_m : ndarray (n_h,)
        Upward force each hanger gives the contact wire (N) and auxiliary messenger minus contact wire
        height there (m), compound catenary only.
    """

    positions_m: np.ndarray
    contact_height_m: np.ndarray
    messenger_height_m: np.ndarray
    dropper_force_N: np.ndarray
    dropper_length_m: np.ndarray
    auxiliary_height_m: np.ndarray
    hanger_force_N: np.ndarray
    hanger_length_m: np.ndarray


def _plan_distance(positions_m: np.ndarray) -> np.ndarray:
    """Distance along a polyline in plan from its first node (m), (k,), of node positions (k, 3)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(positions_m[:, :2], axis=0).T))])


def _hang_between(s_m: np.ndarray, load_N: np.ndarray, attachments: tuple[np.ndarray, np.ndarray],
                  tension_N: float) -> np.ndarray:
    """Heights of a wire (m) hanging as a taut discrete string between consecutive attachments (stations and
    heights), under the nodal loads ``load_N`` (down), at the horizontal tension ``tension_N``."""
    attach, z_attach = attachments
    z = np.empty(len(s_m))
    for a, b, za, zb in zip(attach[:-1], attach[1:], z_attach[:-1], z_attach[1:]):
        seg = slice(a, b + 1)
        z[seg] = formfinding.string_heights(s_m[seg] - s_m[a], load_N[seg], za, zb, tension_N)
    return z


def messenger_tension_N(line: LineParams, st: Stations) -> float | np.ndarray:
    """Horizontal tension of the messenger in the design state (N): its nominal tension, or on a stitched
    line one value per element (n_st - 1,), less the stitch wire's tension between each stitch wire's clamps
    (which the stitch wire pulls towards each other)."""
    if line.stitch_wire is None:
        return line.messenger.tension_N
    tension = np.full(len(st.x_m) - 1, line.messenger.tension_N)
    for a, b in st.stitch_clamps:
        tension[a:b] -= line.stitch_wire.tension_N
    return tension


def hang_messenger(line: LineParams, st: Stations, nodes: NodeNumbers, positions_m: np.ndarray,
                   weight_N: np.ndarray, dropper_force_N: np.ndarray,
                   support_height_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heights of the messenger and its stitch wires (m) under their weights and the droppers' pull.

    Each dropper loads the node it hangs from with its force plus its top's weight. Without stitch wires the
    messenger hangs as a taut string from support to support; with them, messenger and stitch wires form
    one network of taut strings (:func:`catsim_core.ocl.formfinding.force_density_coordinates`), each element
    at its horizontal tension (:func:`messenger_tension_N`, the stitch wire's own).

    Returns
    -------
    messenger_m : ndarray (n_st,)
    stitch_m : ndarray (n_st,)
        Stitch wire height at every station, NaN where there is none.
    """
    m, d_st, t_m = nodes.messenger, st.dropper, line.messenger.tension_N
    pull = dropper_force_N + weight_N[nodes.dropper_top]
    stitch_m = np.full(len(m), np.nan)
    if line.stitch_wire is None:
        s_m = _plan_distance(positions_m[m])
        load_m = weight_N[m].copy()
        load_m[d_st] += pull
        z_m = np.empty(len(m))
        for k, (a, b) in enumerate(itertools.pairwise(st.support)):
            seg = slice(a, b + 1)
            z_m[seg] = formfinding.string_heights(s_m[seg] - s_m[a], load_m[seg], support_height_m[k],
                                                  support_height_m[k + 1], t_m)
        return z_m, stitch_m
    own = nodes.stitch >= 0
    order = np.concatenate([m, nodes.stitch[own]])  # network node k is structure node order[k]
    local = np.full(nodes.n_nodes, -1)
    local[order] = np.arange(len(order))
    chains = [np.stack([w[:-1], w[1:]], 1) for w in stitch_wire_nodes(st, nodes)]
    ends = np.concatenate([np.stack([m[:-1], m[1:]], 1), *chains])
    tension = np.concatenate([messenger_tension_N(line, st) * np.ones(len(m) - 1),
                              np.full(len(ends) - len(m) + 1, line.stitch_wire.tension_N)])
    plan = np.hypot(*(positions_m[ends[:, 1], :2] - positions_m[ends[:, 0], :2]).T)
    load = weight_N[order].copy()
    np.add.at(load, local[nodes.dropper_upper(st)], pull)
    z = formfinding.force_density_coordinates(local[ends], tension / plan, load, local[m[st.support]],
                                              support_height_m)
    stitch_m[own] = z[len(m):]
    return z[:len(m)], stitch_m


def hang_wires(line: LineParams, st: Stations, nodes: NodeNumbers, positions_m: np.ndarray, weight_N: np.ndarray,
               attachments: tuple[np.ndarray, np.ndarray], messenger_support_height_m: np.ndarray,
               auxiliary_attachments: tuple[np.ndarray, np.ndarray] | None = None) -> DesignForm:
    """One top-down pass of form-finding (see :mod:`catsim_core.ocl.formfinding`) under given nodal weights.

    The contact wire hangs as a taut discrete string at its nominal tension between consecutive
    attachments; the force each dropper (hanger) must give follows. On a compound catenary the auxiliary
    messenger, loaded by its weight and the hangers' (force plus hanger top's weight), hangs the same way
    between its own attachments, and the droppers' forces follow from it. The messenger (with its stitch
    wires), loaded by its own weight and the droppers', hangs between its supports (:func:`hang_messenger`).
    Distances along each wire are measured in plan.

    Parameters
    ----------
    line : LineParams
        The wires' tensions.
    st : Stations
    nodes : NodeNumbers
    positions_m : ndarray (n_nodes, 3)
        Node positions (m); only the plan coordinates are read.
    weight_N : ndarray (n_nodes,)
        Downward nodal weights (N).
    attachments : (ndarray (k,) int, ndarray (k,))
        The contact wire's attachment stations and design heights (m), from :func:`contact_attachments`.
    messenger_support_height_m : ndarray (n_sup,)
    auxiliary_attachments : (ndarray (k,) int, ndarray (k,)), optional
        The auxiliary messenger's (:func:`auxiliary_attachments`), on a compound catenary.

    Returns
    -------
    DesignForm
        With ``positions_m`` the input's plan positions and the new heights.
    """
    c, d_st, t_c = nodes.contact, st.dropper, line.contact_wire.tension_N
    s_c = _plan_distance(positions_m[c])
    z_c = _hang_between(s_c, weight_N[c], attachments, t_c)
    pos = positions_m.copy()
    pos[c, 2] = z_c
    if auxiliary_attachments is None or line.auxiliary_wire is None:
        f_drop = formfinding.attachment_forces(s_c, z_c, weight_N[c], t_c, d_st)
        z_lower, z_a, f_hang, hanger_length = z_c[d_st], np.zeros(0), np.zeros(0), np.zeros(0)
    else:
        a, t_a = nodes.auxiliary, line.auxiliary_wire.tension_N
        f_hang = formfinding.attachment_forces(s_c, z_c, weight_N[c], t_c, st.hanger)
        load_a = weight_N[a].copy()
        load_a[st.hanger] += f_hang + weight_N[nodes.hanger_top]
        s_a = _plan_distance(positions_m[a])
        z_a = _hang_between(s_a, load_a, auxiliary_attachments, t_a)
        f_drop = formfinding.attachment_forces(s_a, z_a, load_a, t_a, d_st)
        pos[a, 2] = z_a
        pos[nodes.hanger_top, 2] = z_a[st.hanger]
        z_lower, hanger_length = z_a[d_st], z_a[st.hanger] - z_c[st.hanger]
    z_m, z_s = hang_messenger(line, st, nodes, positions_m, weight_N, f_drop, messenger_support_height_m)
    pos[nodes.messenger, 2] = z_m
    own = nodes.stitch >= 0
    pos[nodes.stitch[own], 2] = z_s[own]
    z_upper = z_m[d_st] if line.stitch_wire is None else np.where(own[d_st], z_s[d_st], z_m[d_st])
    pos[nodes.dropper_top, 2] = z_upper
    return DesignForm(pos, z_c, z_m, f_drop, z_upper - z_lower, z_a, f_hang, hanger_length)


FORM_FINDING_PASSES = 3
"""Passes of :func:`hang_wires` in :func:`design_form`: the first with the droppers' weights of the chord
positions, each next one with those of the form before (1 m of dropper weighs about 1 N)."""


def design_form(line: LineParams, st: Stations, nodes: NodeNumbers, elements: Elements, point_mass: np.ndarray,
                positions_m: np.ndarray, contact_reg_m: np.ndarray, messenger_reg_m: np.ndarray,
                gravity_m_s2: float) -> DesignForm:
    """Form-find the line: :data:`FORM_FINDING_PASSES` passes of :func:`hang_wires`, each under the nodal
    weights of the positions the one before found.

    Parameters
    ----------
    line : LineParams
    st : Stations
    nodes : NodeNumbers
    elements : Elements
    point_mass : ndarray (n_nodes, 6)
        Fitting masses (kg).
    positions_m : ndarray (n_nodes, 3)
        Starting positions (m), from :func:`chord_positions`.
    contact_reg_m, messenger_reg_m : ndarray (n_sup, 3)
        Registration points (m).
    gravity_m_s2 : float

    Returns
    -------
    DesignForm
        Of the last pass.
    """
    attachments = contact_attachments(line, st, contact_reg_m)
    auxiliary = auxiliary_attachments(line, st, contact_reg_m) if line.auxiliary_wire is not None else None

    def hang(positions: np.ndarray) -> DesignForm:
        weight = nodal_weights(positions, elements, point_mass, gravity_m_s2)
        return hang_wires(line, st, nodes, positions, weight, attachments, messenger_reg_m[:, 2], auxiliary)

    form = hang(positions_m)
    for _ in range(FORM_FINDING_PASSES - 1):
        form = hang(form.positions_m if line.stitch_wire is None else stitched_plan(line, st, nodes, elements, form))
    return form


def stitched_plan(line: LineParams, st: Stations, nodes: NodeNumbers, elements: Elements,
                  form: DesignForm) -> np.ndarray:
    """Plan positions of a stitched line in horizontal balance under the wires' tensions and droppers' pulls.

    Free at the support, a stitch wire runs straight in plan between its clamps, off the messenger's
    zigzag: the droppers hanging from it lean and pull the wires sideways, and at the clamps the messenger
    bends in plan. Every node's plan position then follows from the force-density balance along X and Y
    (:func:`catsim_core.ocl.formfinding.force_density_coordinates`, no load), the registration points
    given: a wire element's force density is its horizontal tension over its plan length, a dropper's its
    pull over its height (the form's), and a dropper top moves with the node it hangs from. The shifts are
    millimetres; :func:`design_form` hangs the wires again on the plan found.

    Returns
    -------
    ndarray (n_nodes, 3)
        The form's positions with the new plan coordinates (m).
    """
    assert line.stitch_wire is not None
    pos, group = form.positions_m, elements.group
    upper = nodes.dropper_upper(st)
    merged = np.arange(nodes.n_nodes)
    merged[nodes.dropper_top] = upper
    ends = merged[elements.nodes]
    d = pos[elements.nodes[:, 1]] - pos[elements.nodes[:, 0]]
    plan = np.hypot(d[:, 0], d[:, 1])
    q = np.empty(len(ends))
    q[group == CONTACT_WIRE] = line.contact_wire.tension_N / plan[group == CONTACT_WIRE]
    q[group == MESSENGER] = messenger_tension_N(line, st) / plan[group == MESSENGER]
    q[group == STITCH_WIRE] = line.stitch_wire.tension_N / plan[group == STITCH_WIRE]
    q[group == DROPPER] = form.dropper_force_N / d[group == DROPPER, 2]
    fixed = np.concatenate([nodes.contact[st.support], nodes.messenger[st.support], nodes.dropper_top])
    out = pos.copy()
    for axis in (0, 1):
        out[:, axis] = formfinding.force_density_coordinates(ends, q, np.zeros(nodes.n_nodes), fixed,
                                                             pos[fixed, axis])
    out[nodes.dropper_top, :2] = out[upper, :2]
    return out


MEASURED_FORM_PASSES = 5
"""Passes of :func:`measured_form`: besides the weights, a dropper the data do not determine takes its height
from the messenger of the pass before (its design length below it)."""


def measured_registration(line: LineParams, st: Stations, alignment: Alignment, geometry: measured.MeasuredGeometry,
                          contact_reg_m: np.ndarray, messenger_reg_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The registration points with the staggers at the supports fitted to the measured staggers
    (:func:`catsim_core.ocl.measured.stagger_design_matrix`); a support without a sample within half a span
    keeps its design stagger. The messenger follows the contact wire's stagger unless ``messenger_stagger_m``
    gives its own. Heights are left as they are.

    Returns
    -------
    contact_reg_m, messenger_reg_m : ndarray (n_sup, 3)
    """
    def lateral(s: np.ndarray) -> np.ndarray:
        return alignment.frame(s, cant=False)[:, :, 1]

    def centre(s: np.ndarray) -> np.ndarray:
        return np.atleast_2d(alignment.point(s))

    x_sup = line.start_m + st.x_m[st.support]
    matrix, versine = measured.stagger_design_matrix(geometry.x_m, x_sup, centre, lateral)
    c, n = centre(x_sup), lateral(x_sup)
    design = np.einsum("ij,ij->i", contact_reg_m - c, n)
    free = measured.near(x_sup, geometry.x_m, line.span_length_m / 2)
    stagger = measured.fit_heights(matrix, geometry.stagger_m - versine, design, free)
    contact, messenger = contact_reg_m.copy(), messenger_reg_m.copy()
    contact[:, :2] = c[:, :2] + n[:, :2] * stagger[:, None]
    if line.messenger_stagger_m is None:
        messenger[:, :2] = contact[:, :2]
    return contact, messenger


def measured_form(line: LineParams, st: Stations, nodes: NodeNumbers, elements: Elements, point_mass: np.ndarray,
                  alignment: Alignment, design: DesignForm, gravity_m_s2: float
                  ) -> tuple[DesignForm, measured.MeasuredLine]:
    """Form-find a line through its measured geometry (:mod:`catsim_core.ocl.measured`).

    The staggers at the supports come from :func:`measured_registration`; then :data:`MEASURED_FORM_PASSES`
    passes of :func:`hang_wires`, each between attachment heights fitted (least squares) to the measured
    heights under the pass's nodal weights. An attachment without a sample within ``max_distance_m`` keeps
    its design height (a support) or its design length (a dropper: the wire it hangs from less that length).
    The messenger hangs ``system_height_m`` above the fitted contact wire at the supports, or, where the file
    gives ``messenger_height_m``, at support heights fitted to those.

    Parameters
    ----------
    line, st, nodes, elements, point_mass, alignment
        As for :func:`design_form`; the line has a ``measured`` table.
    design : DesignForm
        The line's design form (its dropper lengths are those an undetermined dropper keeps).
    gravity_m_s2 : float

    Returns
    -------
    DesignForm
        The form through the measured points.
    MeasuredLine
    """
    assert line.measured is not None
    geometry = measured.read_measured_geometry(line.measured.file)
    measured.check_on_line(geometry, line)
    contact_reg, messenger_reg = measured_registration(line, st, alignment, geometry,
                                                       *registration_points(line, alignment))
    positions = chord_positions(st, nodes, contact_reg, messenger_reg)
    attach, prior = contact_attachments(line, st, contact_reg)
    x_st = line.start_m + st.x_m
    rail = np.atleast_2d(alignment.point(geometry.x_m))[:, 2]
    interp = measured.interpolation_matrix(x_st, geometry.x_m)
    free = measured.near(x_st[attach], geometry.x_m, line.measured.max_distance_m)
    drop = np.searchsorted(attach, st.dropper)
    loose = ~free[drop]
    at_support = np.searchsorted(attach, st.support)
    c, t_c = nodes.contact, line.contact_wire.tension_N
    for _ in range(MEASURED_FORM_PASSES):
        weight = nodal_weights(positions, elements, point_mass, gravity_m_s2)
        s_c = _plan_distance(positions[c])
        sag = _hang_between(s_c, weight[c], (attach, np.zeros(len(attach))), t_c)
        operator = interp @ measured.hat_matrix(s_c, attach)
        target = geometry.contact_wire_height_m + rail - interp @ sag

        def hang(loose_m: np.ndarray, positions: np.ndarray = positions, weight: np.ndarray = weight,
                 operator: sp.csr_matrix = operator, target: np.ndarray = target) -> DesignForm:
            """The pass's form with the undetermined droppers' contact wire heights ``loose_m`` (m)."""
            given = prior.copy()
            given[drop[loose]] = loose_m
            heights = measured.fit_heights(operator, target, given, free)
            supports = heights[at_support] + line.system_height_m
            form = hang_wires(line, st, nodes, positions, weight, (attach, heights), supports)
            if geometry.messenger_height_m is None:
                return form
            supports = _fitted_messenger_supports(line, st, nodes, positions, weight, form, geometry, interp,
                                                  rail, supports, free[at_support])
            return hang_wires(line, st, nodes, positions, weight, (attach, heights), supports)

        def misfit(loose_m: np.ndarray) -> np.ndarray:
            """The undetermined droppers' lengths less their design lengths (m), affine in their heights."""
            return hang(loose_m).dropper_length_m[loose] - design.dropper_length_m[loose]

        if loose.any():
            zero, basis = measured.affine_basis(misfit, int(loose.sum()))
            prior[drop[loose]] = np.linalg.solve(basis, -zero)
        form = hang(prior[drop[loose]])
        positions = form.positions_m if line.stitch_wire is None else stitched_plan(line, st, nodes, elements, form)
    fit = measured.MeasuredLine(geometry, np.flatnonzero(loose), np.flatnonzero(~free[at_support]),
                                design.dropper_length_m, interp @ form.contact_height_m - rail)
    return form, fit


def _fitted_messenger_supports(line: LineParams, st: Stations, nodes: NodeNumbers, positions_m: np.ndarray,
                               weight_N: np.ndarray, form: DesignForm, geometry: measured.MeasuredGeometry,
                               interp: sp.csr_matrix, rail_m: np.ndarray, prior_m: np.ndarray,
                               free: np.ndarray) -> np.ndarray:
    """The messenger's support heights (m), (n_sup,), fitted to the measured messenger heights: the messenger
    (with its stitch wires) hangs under the droppers' forces of ``form``, its heights affine in its support
    heights (:func:`catsim_core.ocl.measured.affine_basis`); supports in ``free`` are fitted, the others keep
    ``prior_m``."""
    assert geometry.messenger_height_m is not None

    def heights(support_m: np.ndarray) -> np.ndarray:
        return hang_messenger(line, st, nodes, positions_m, weight_N, form.dropper_force_N, support_m)[0]

    zero, basis = measured.affine_basis(heights, len(st.support))
    return measured.fit_heights(interp @ basis, geometry.messenger_height_m + rail_m - interp @ zero, prior_m, free)


def _element_vectors(positions_m: np.ndarray, connectivity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End-to-end vectors (m), (n_e, 3), and lengths (m), (n_e,), of elements given by their end nodes."""
    d = positions_m[connectivity[:, 1]] - positions_m[connectivity[:, 0]]
    return d, np.linalg.norm(d, axis=1)


def design_axial_forces(line: LineParams, st: Stations, positions_m: np.ndarray, elements: Elements,
                        link_force_N: np.ndarray) -> np.ndarray:
    """Axial force of every element in the design configuration.

    Each wire carries its horizontal tension ``H`` (the nominal one; the messenger's between the clamps of a
    stitch wire, :func:`messenger_tension_N`) as a constant horizontal component, so an element of length
    ``L`` and plan length ``L_h`` carries ``N = H L / L_h``; a dropper or hanger carries the force ``F`` it
    gives the wire it holds as its vertical component, ``N = F / e_z`` (``e_z`` the vertical direction
    cosine).

    Parameters
    ----------
    line : LineParams
        The wires' tensions.
    st : Stations
    positions_m : ndarray (n_nodes, 3)
        Design node positions (m).
    elements : Elements
    link_force_N : ndarray (n_d + n_h,)
        Upward force of each dropper, then each hanger, on the wire it holds (N), from form-finding.

    Returns
    -------
    ndarray (n_e,)
        Axial force (N), tension positive.
    """
    d, length = _element_vectors(positions_m, elements.nodes)
    horiz = np.hypot(d[:, 0], d[:, 1])
    group = elements.group
    axial = np.empty(len(elements.nodes))
    tensions: list[tuple[int, float | np.ndarray]] = [(CONTACT_WIRE, line.contact_wire.tension_N),
                                                      (MESSENGER, messenger_tension_N(line, st))]
    if line.stitch_wire is not None:
        tensions.append((STITCH_WIRE, line.stitch_wire.tension_N))
    if line.auxiliary_wire is not None:
        tensions.append((AUXILIARY_WIRE, line.auxiliary_wire.tension_N))
    for wire, tension_N in tensions:
        axial[group == wire] = tension_N * length[group == wire] / horiz[group == wire]
    is_link = (group == DROPPER) | (group == HANGER)
    axial[is_link] = link_force_N / (d[is_link] / length[is_link, None])[:, 2]
    return axial


def rest_lengths(positions_m: np.ndarray, elements: Elements, axial_N: np.ndarray,
                 temperature_change_K: float = 0.0) -> np.ndarray:
    """Unstressed lengths that give every element its axial force in the design configuration.

    ``L0 = L / (1 + N / EA) (1 + alpha dT)``: the elastic stretch under ``N`` taken off the design length
    ``L``, then the free thermal expansion of a temperature change ``dT`` from the installation temperature.

    Parameters
    ----------
    positions_m : ndarray (n_nodes, 3)
        Design node positions (m).
    elements : Elements
    axial_N : ndarray (n_e,)
        Design axial forces (N), from :func:`design_axial_forces`.
    temperature_change_K : float
        ``dT`` (K); 0 gives the design rest lengths.

    Returns
    -------
    ndarray (n_e,)
        Rest lengths (m).
    """
    _, length = _element_vectors(positions_m, elements.nodes)
    rest = length / (1.0 + axial_N / elements.ea_N)
    return rest * (1.0 + elements.thermal_expansion_1_K * temperature_change_K)


def dropper_clamp_preloads(positions_m: np.ndarray, elements: Elements, axial_N: np.ndarray,
                           dropper_top_weight_N: np.ndarray) -> np.ndarray:
    """Design forces of the dropper (then hanger) clamps on their tops: the dropper's pull, plus the top's weight.

    Parameters
    ----------
    positions_m : ndarray (n_nodes, 3)
        Design node positions (m).
    elements : Elements
    axial_N : ndarray (n_e,)
        Design axial forces (N).
    dropper_top_weight_N : ndarray (n_d + n_h,)
        Weight of each dropper-top node, then of each hanger top (N).

    Returns
    -------
    ndarray (n_d + n_h, 3)
        Force of the clamp on its dropper (hanger) top (N), global axes; its Z part is the dropper's design
        tension at the clamp.
    """
    d, length = _element_vectors(positions_m, elements.nodes)
    is_drop = (elements.group == DROPPER) | (elements.group == HANGER)
    preload = axial_N[is_drop, None] * (d[is_drop] / length[is_drop, None])
    preload[:, 2] += dropper_top_weight_N
    return preload


@dataclass(frozen=True)
class SpringIndex:
    """Where each kind of spring of a line sits in its :class:`SpringSet` (index arrays, in this order).

    Attributes
    ----------
    dropper_clamps : ndarray (n_d,) int
    steady_arms, messenger_supports : ndarray (n_sup,) int
    hanger_clamps : ndarray (n_h,) int
    auxiliary_supports : ndarray (n_sup,) or (0,) int
    """

    dropper_clamps: np.ndarray
    steady_arms: np.ndarray
    messenger_supports: np.ndarray
    hanger_clamps: np.ndarray
    auxiliary_supports: np.ndarray


def spring_index(st: Stations) -> SpringIndex:
    """The springs' order of :func:`line_springs`: dropper clamps, steady arms, messenger supports, then
    (compound catenary) hanger clamps and auxiliary messenger supports."""
    n_d, n_sup, n_h = len(st.dropper), len(st.support), len(st.hanger)
    edges = np.cumsum([0, n_d, n_sup, n_sup, n_h, n_sup if n_h else 0])
    return SpringIndex(*(np.arange(a, b) for a, b in itertools.pairwise(edges)))


def line_springs(line: LineParams, st: Stations, nodes: NodeNumbers, clamp_preload_N: np.ndarray,
                 support_axes: np.ndarray | None = None) -> SpringSet:
    """The springs of a line, in the order of :func:`spring_index`.

    A clamp joins its dropper top to the node of its station the dropper hangs from, the messenger's or a
    stitch wire's (``clamp_lateral_stiffness_N_m`` in X and Y, ``clamp_stiffness_N_m`` in Z, slack when the
    dropper stops pulling), a hanger's its top to the auxiliary messenger the same way; steady arms and
    supports tie the wires' support nodes to the ground, with their running, lateral and vertical stiffness
    along the track's axes at the support (``support_axes``), and a mid-point anchor adds its running
    stiffness to the contact wire's and the messenger's at its support. The supports' preloads are left zero
    here (see :func:`support_preloads`).

    Parameters
    ----------
    line : LineParams
    st : Stations
    nodes : NodeNumbers
    clamp_preload_N : ndarray (n_d + n_h, 3)
        Design clamp forces (N), from :func:`dropper_clamp_preloads`.
    support_axes : ndarray (n_sup, 3, 3), optional
        The running, lateral and vertical axes of each support (rows, global components;
        :func:`support_axes`); default: the global X, Y, Z.

    Returns
    -------
    SpringSet
        ``n_d + 2 n_sup`` springs, and ``n_h + n_sup`` more on a compound catenary.
    """
    dr, sa, msup = line.dropper, line.steady_arm, line.messenger_support
    n_d, n_sup = len(st.dropper), len(st.support)
    k_lat = dr.clamp_lateral_stiffness_N_m
    node_a = [nodes.dropper_top, nodes.contact[st.support], nodes.messenger[st.support]]
    node_b = [nodes.dropper_upper(st), np.full(2 * n_sup, -1)]
    stiffness = [np.tile([k_lat, k_lat, dr.clamp_stiffness_N_m], (n_d, 1)),
                 np.tile([sa.running_stiffness_N_m, sa.lateral_stiffness_N_m, sa.vertical_stiffness_N_m], (n_sup, 1)),
                 np.tile([msup.running_stiffness_N_m, msup.lateral_stiffness_N_m, msup.vertical_stiffness_N_m],
                         (n_sup, 1))]
    if line.midpoint_anchor is not None:
        # the anchor ropes hold both wires along the track at that support
        k = line.midpoint_anchor.support
        for block in stiffness[1:]:
            block[k, 0] += line.midpoint_anchor.running_stiffness_N_m
    preload = [clamp_preload_N[:n_d], np.zeros((2 * n_sup, 3))]
    slack = [np.ones(n_d, bool), np.zeros(2 * n_sup, bool)]
    if line.auxiliary_wire is not None:
        hg, asup, n_h = line.auxiliary_wire.hanger, line.auxiliary_wire.support, len(st.hanger)
        h_lat = hg.clamp_lateral_stiffness_N_m
        node_a += [nodes.hanger_top, nodes.auxiliary[st.support]]
        node_b += [nodes.auxiliary[st.hanger], np.full(n_sup, -1)]
        stiffness += [np.tile([h_lat, h_lat, hg.clamp_stiffness_N_m], (n_h, 1)),
                      np.tile([asup.running_stiffness_N_m, asup.lateral_stiffness_N_m, asup.vertical_stiffness_N_m],
                              (n_sup, 1))]
        preload += [clamp_preload_N[n_d:], np.zeros((n_sup, 3))]
        slack += [np.ones(n_h, bool), np.zeros(n_sup, bool)]
    axes = None
    if support_axes is not None and not (support_axes == np.eye(3)).all():  # a line along X: the global axes
        # the clamps are the same in X and Y (and each wire's supports take the support's axes)
        clamp = np.broadcast_to(np.eye(3), (n_d, 3, 3))
        blocks = [clamp, support_axes, support_axes]
        if line.auxiliary_wire is not None:
            blocks += [np.broadcast_to(np.eye(3), (len(st.hanger), 3, 3)), support_axes]
        axes = np.concatenate(blocks)
    return SpringSet(node_a=np.concatenate(node_a), node_b=np.concatenate(node_b),
                     stiffness_N_m=np.concatenate(stiffness), preload_N=np.concatenate(preload),
                     slack_z=np.concatenate(slack), axes=axes)


def support_axes(line: LineParams, alignment: Alignment) -> np.ndarray:
    """The axes of every support's springs, (n_sup, 3, 3), rows in global components: running (the track's
    direction in plan at the support), lateral (to its left, horizontal) and vertical (+Z). The first and last
    support keep the global X, Y, Z: their wires' end nodes are held there in global DOFs (and a compensated
    end's tensioning device pulls along X; :func:`terminations`)."""
    s_sup = support_positions_m(line)
    n_sup = len(s_sup)
    tangent = np.atleast_3d(alignment.frame(s_sup, cant=False))[..., 0].reshape(n_sup, 3)
    run = tangent * np.array([1.0, 1.0, 0.0])
    run /= np.linalg.norm(run, axis=1, keepdims=True)
    axes = np.zeros((n_sup, 3, 3))
    axes[:, 0] = run
    axes[:, 1] = np.stack([-run[:, 1], run[:, 0], np.zeros(n_sup)], axis=1)
    axes[:, 2, 2] = 1.0
    axes[[0, -1]] = np.eye(3)
    return axes


def gravity_load(weight_N: np.ndarray) -> np.ndarray:
    """Nodal gravity loads (N), (6 n_nodes,), from the downward nodal weights (N), (n_nodes,): -W on each uz."""
    gravity = np.zeros(DOF_PER_NODE * len(weight_N))
    gravity[2::DOF_PER_NODE] = -weight_N
    return gravity


def support_preloads(design: Structure, st: Stations, nodes: NodeNumbers) -> SpringSet:
    """The design structure's springs with the support preloads (steady arms, messenger and auxiliary
    messenger supports) that balance it.

    Each support's preload is minus the residual (element forces plus external load) at its node in the
    design configuration, so the design state is in equilibrium exactly.

    Parameters
    ----------
    design : Structure
        Design positions and rest lengths, springs from :func:`line_springs`, external load the gravity.
    st : Stations
    nodes : NodeNumbers

    Returns
    -------
    SpringSet
        ``design.springs`` with the supports' preloads (N) set.
    """
    index = spring_index(st)
    residual = element_forces(design, beam_operators(design), np.zeros(design.n_dof)) + design.external_load_N
    r = residual.reshape(-1, DOF_PER_NODE)[:, :3]
    preload = design.springs.preload_N.copy()
    preload[index.steady_arms] = -r[nodes.contact[st.support]]
    preload[index.messenger_supports] = -r[nodes.messenger[st.support]]
    if len(index.auxiliary_supports):
        preload[index.auxiliary_supports] = -r[nodes.auxiliary[st.support]]
    return replace(design.springs, preload_N=preload)


@dataclass(frozen=True)
class Terminations:
    """The constraints of a line's two ends.

    Attributes
    ----------
    fixed_dofs : ndarray (k,) int
        Constrained global DOFs, ascending.
    tensioned_nodes : ndarray (m,) int
        End nodes of compensated terminations, free along X and pulled by a balance weight.
    tensioned_springs : ndarray (m,) int
        Their support springs, whose X preload the balance weight takes over.
    """

    fixed_dofs: np.ndarray
    tensioned_nodes: np.ndarray
    tensioned_springs: np.ndarray


def terminations(line: LineParams, positions_m: np.ndarray, st: Stations, nodes: NodeNumbers) -> Terminations:
    """Constraints at the first and last support (see module docstring).

    Every wire's end nodes (contact wire, messenger, auxiliary messenger) are held in uy, uz and in the
    rotation about the global axis nearest to the wire's direction there (rx, or ry for a wire that ends
    nearer to Y); ``fixed`` also holds ux, ``compensated`` leaves ux to the tensioning device.

    Parameters
    ----------
    line : LineParams
    positions_m : ndarray (n_nodes, 3)
        Design node positions (m).
    st : Stations
    nodes : NodeNumbers

    Returns
    -------
    Terminations

    Raises
    ------
    ParameterError
        A compensated wire that does not end along X (more than about 5 degrees off).
    """
    index, n_sup = spring_index(st), len(st.support)
    wires_ = [(nodes.contact, index.steady_arms), (nodes.messenger, index.messenger_supports)]
    if len(nodes.auxiliary):
        wires_.append((nodes.auxiliary, index.auxiliary_supports))
    fixed: list[int] = []
    tensioned: list[tuple[int, int]] = []
    for end, kind in ((0, line.termination_start), (n_sup - 1, line.termination_end)):
        station, neighbour = st.support[end], st.support[end] + (1 if end == 0 else -1)
        for wire, spring in ((w, int(sup[end])) for w, sup in wires_):
            node = wire[station]
            d_end = positions_m[wire[neighbour]] - positions_m[node]
            # the wire's torsion is held about the global axis nearest to its direction (a line along Y has
            # it about Y; before, rx held a line along Y in vertical bending at its ends and left it free to
            # twist); between the axes the held rotation is a mix of torsion and bending
            torsion = 3 if abs(d_end[0]) >= abs(d_end[1]) else 4
            fixed += [DOF_PER_NODE * node + k for k in (1, 2, torsion)]
            if kind == "fixed":
                fixed.append(DOF_PER_NODE * node)
                continue
            # the balance weight pulls along X: the wire must end along X for that to be its axis
            if abs(d_end[1]) > 0.09 * abs(d_end[0]):
                key = "termination_start" if end == 0 else "termination_end"
                off = np.degrees(np.arctan2(abs(d_end[1]), abs(d_end[0])))  # the end span's angle to the X axis
                raise ParameterError(
                    f"{key} = 'compensated' of OCL {line.name!r}: its tensioning device pulls along the X axis, so "
                    f"the wire must end within 5 degrees of it, but its end span runs {off:.1f} degrees off X; "
                    "use 'fixed' there (or lay the track so that the line ends along X)", key=key,
                    value="compensated")
            tensioned.append((node, spring))
    pairs = np.array(tensioned, int).reshape(-1, 2)
    return Terminations(np.array(sorted(fixed)), pairs[:, 0], pairs[:, 1])


def balance_weights(springs: SpringSet, ends: Terminations, load_N: np.ndarray) -> tuple[SpringSet, np.ndarray]:
    """Put the tensioning devices of compensated ends in: a constant force along X, no stiffness.

    The X preload of a compensated end's support spring (the wire's design pull there) moves to the
    external load of its node, and the spring gives no X force any more.

    Parameters
    ----------
    springs : SpringSet
        With the supports' design preloads, from :func:`support_preloads`.
    ends : Terminations
    load_N : ndarray (6 n_nodes,)
        External load without the balance weights (N).

    Returns
    -------
    springs : SpringSet
        The springs, the compensated supports' X preloads zero.
    load_N : ndarray (6 n_nodes,)
        The external load with the balance weights (N).
    """
    preload = springs.preload_N.copy()
    load = load_N.copy()
    load[DOF_PER_NODE * ends.tensioned_nodes] += preload[ends.tensioned_springs, 0]
    preload[ends.tensioned_springs, 0] = 0.0
    return replace(springs, preload_N=preload), load


def rayleigh_coefficients(damping_ratio: float, frequencies_Hz: tuple[float, ...]) -> tuple[float, float]:
    """Rayleigh coefficients ``a0, a1`` of ``C = a0 M + a1 K`` with the damping ratio ``zeta`` at both frequencies.

    The modal damping ratio is ``zeta(w) = a0 / (2 w) + a1 w / 2``; equal to ``zeta`` at ``w1`` and ``w2``:
    ``a0 = 2 zeta w1 w2 / (w1 + w2)``, ``a1 = 2 zeta / (w1 + w2)``.

    Parameters
    ----------
    damping_ratio : float
        ``zeta`` (-).
    frequencies_Hz : (float, float)
        ``f1 < f2`` (Hz), ``w = 2 pi f``.

    Returns
    -------
    (float, float)
        ``a0`` (1/s) and ``a1`` (s).
    """
    w1, w2 = (2 * np.pi * f for f in frequencies_Hz)
    return float(2 * damping_ratio * w1 * w2 / (w1 + w2)), float(2 * damping_ratio / (w1 + w2))


def build_line(
    line: LineParams,
    environment: EnvironmentParams,
    element_length_m: float,
    alignment: Alignment | None = None,
    extra_stations_m=(),
) -> OclModel:
    """Lay out the line along ``alignment``, find its design form and return the model (see module docstring).

    Parameters
    ----------
    line : LineParams
    environment : EnvironmentParams
        Gravity; the temperature change (rest lengths) and the cross wind (loads) from installation.
    element_length_m : float
        Largest element length (m).
    alignment : Alignment, optional
        The track the line follows; default: straight along X.
    extra_stations_m : sequence of float
        Positions along the line from its first support (m) that must be nodes, e.g. crossing clamps.

    Returns
    -------
    OclModel

    Raises
    ------
    ParameterError
        A dropper without positive length, or a compensated wire that does not end along X.

    Warns
    -----
    MeasuredGeometryWarning
        On a measured line, where the measurement contradicts the design (:func:`measured.contradictions`).
    """
    if alignment is None:
        alignment = Alignment.from_params(straight_track(line.start_m + line.length_m + 1.0))
    g = environment.gravity_m_s2
    masses_m = [m.x_m - line.start_m for m in line.contact_wire_masses]
    st = stations(line, element_length_m, (*extra_stations_m, *masses_m))
    contact_reg, messenger_reg = registration_points(line, alignment)
    nodes = node_numbers(st)
    elements = wire_elements(line, st, nodes)
    point_mass = point_masses(line, st, nodes)
    chords = chord_positions(st, nodes, contact_reg, messenger_reg, auxiliary_registration(line, contact_reg))
    form = design_form(line, st, nodes, elements, point_mass, chords, contact_reg, messenger_reg, g)
    fit = None
    if line.measured is not None:
        form, fit = measured_form(line, st, nodes, elements, point_mass, alignment, form, g)
        for message in measured.contradictions(line, fit, line.start_m + st.x_m[st.dropper]):
            warnings.warn(message, measured.MeasuredGeometryWarning, stacklevel=2)
    _check_link_lengths(line, st, nodes, form)
    pos = form.positions_m
    weight = nodal_weights(pos, elements, point_mass, g)
    axial = design_axial_forces(line, st, pos, elements, np.concatenate([form.dropper_force_N, form.hanger_force_N]))
    clamp_preload = dropper_clamp_preloads(pos, elements, axial,
                                           weight[np.concatenate([nodes.dropper_top, nodes.hanger_top])])
    gravity = gravity_load(weight)
    design = Structure(pos, elements.beam_set(rest_lengths(pos, elements, axial)),
                       line_springs(line, st, nodes, clamp_preload, support_axes(line, alignment)), point_mass,
                       np.zeros(0, int), gravity, GROUPS)
    ends = terminations(line, pos, st, nodes)
    springs, load = balance_weights(support_preloads(design, st, nodes), ends, gravity)
    load = load + wind_load(pos, elements.nodes, elements.diameter_m, environment)
    # a worn contact wire hangs on the droppers as installed on the new one: lighter, it settles where the
    # static solve puts it, and it carries the tension on its smaller section
    worn = worn_elements(line, st, elements)
    if worn is not elements:
        load = load + gravity_load(nodal_weights(pos, worn, point_mass, g)) - gravity
    beams = worn.beam_set(rest_lengths(pos, worn, axial, environment.temperature_change_K))
    if line.contact_wire_rest_shape == "straight":
        load = load + contact_wire_straightening(beams, pos, contact_beams(nodes))
    structure = Structure(pos, beams, springs, point_mass, ends.fixed_dofs, load, GROUPS)
    return _ocl_model(line, st, nodes, worn, structure, form, clamp_preload, fit)


def contact_beams(nodes: NodeNumbers) -> np.ndarray:
    """The contact wire's beams, from the first support to the last: the first of the line's beams
    (:func:`wire_elements` numbers them so), (n_seg,) int."""
    return np.arange(len(nodes.contact) - 1)


def contact_wire_straightening(beams: BeamSet, positions_m: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """The load that makes the contact wire straight when free of bending (:func:`wire_shape.straightening_load`)
    on its beams ``contact`` (:func:`contact_beams`), (n_dof,) (N, N m)."""
    nodes = beams.nodes[contact]
    return wire_shape.straightening_load(nodes, positions_m[nodes], beams.ei_2_Nm2[contact],
                                         beams.ei_3_Nm2[contact], beams.gj_Nm2[contact],
                                         DOF_PER_NODE * len(positions_m))


def _ocl_model(line: LineParams, st: Stations, nodes: NodeNumbers, elements: Elements, structure: Structure,
               form: DesignForm, clamp_preload_N: np.ndarray, fit: measured.MeasuredLine | None) -> OclModel:
    """The :class:`OclModel` of a built line: its structure and the index arrays that name its parts."""
    a0, a1 = rayleigh_coefficients(line.damping_ratio, line.damping_frequencies_Hz)
    contact = contact_beams(nodes)
    n_seg = len(contact)
    index = spring_index(st)
    hangs_from = np.where(nodes.stitch[st.dropper] >= 0, STITCH_WIRE, MESSENGER)
    return OclModel(
        structure=structure,
        station_x_m=line.start_m + st.x_m,
        contact_nodes=nodes.contact,
        messenger_nodes=nodes.messenger,
        contact_beams=contact,
        messenger_beams=n_seg + np.arange(n_seg),
        dropper_station=np.concatenate([st.dropper, st.hanger]),
        dropper_top_nodes=np.concatenate([nodes.dropper_top, nodes.hanger_top]),
        dropper_clamps=np.concatenate([index.dropper_clamps, index.hanger_clamps]),
        dropper_length_m=np.concatenate([form.dropper_length_m, form.hanger_length_m]),
        dropper_force_N=clamp_preload_N[:, 2],
        support_station=st.support,
        design_contact_height_m=form.contact_height_m,
        rayleigh_mass_1_s=a0,
        rayleigh_stiffness_s=a1,
        dropper_lower_nodes=np.concatenate([nodes.dropper_lower(st), nodes.contact[st.hanger]]),
        dropper_hangs_from=np.concatenate([hangs_from, np.full(len(st.hanger), AUXILIARY_WIRE)]),
        auxiliary_nodes=nodes.auxiliary,
        auxiliary_beams=np.flatnonzero(elements.group == AUXILIARY_WIRE),
        stitch_nodes=nodes.stitch[nodes.stitch >= 0],
        stitch_beams=np.flatnonzero(elements.group == STITCH_WIRE),
        contact_wear_depth_m=wear_depth_m(line, line.start_m + st.x_m),
        measured=fit,
    )


def wear_depth_m(line: LineParams, x_m: np.ndarray) -> np.ndarray:
    """Depth of the contact wire's wear flat (m) at the positions ``x_m`` along the track (m), (n,): the new
    wire's height (its diameter) less the residual height of ``line.worn_wire``; zeros for a new wire."""
    if line.worn_wire is None:
        return np.zeros(len(x_m))
    new = line.contact_wire.resolved().diameter_m
    return new - line.worn_wire.residual_height_m_at(np.asarray(x_m, dtype=float), new)


def _check_link_lengths(line: LineParams, st: Stations, nodes: NodeNumbers, form: DesignForm) -> None:
    """Fail if the design leaves a dropper or hanger without positive length (the wire it hangs from sagging
    to the wire it holds).

    The messenger hangs ``system_height_m`` above the contact wire at every support, whatever the support
    height, so a dropper's length moves one for one with the system height, but for the dropper weight (about
    1 N per metre) the messenger carries: the error names the system height that would about be enough. A
    hanger's length moves the same way with ``auxiliary_wire.height_m``.
    """
    compound = line.auxiliary_wire is not None
    held = "the auxiliary messenger" if compound else "the contact wire"
    names = np.where(nodes.stitch[st.dropper] >= 0, "the stitch wire", "the messenger")
    _check_lengths(line, "system_height_m", line.system_height_m, st.x_m[st.dropper], form.dropper_length_m,
                   "dropper", [f"{n} sags {{:.3f}} m more than {held}" for n in names])
    if line.auxiliary_wire is not None:
        _check_lengths(line, "auxiliary_wire.height_m", line.auxiliary_wire.height_m, st.x_m[st.hanger],
                       form.hanger_length_m, "hanger",
                       ["the auxiliary messenger sags {:.3f} m more than the contact wire"] * len(st.hanger))


def _check_lengths(line: LineParams, key: str, height_m: float, x_m: np.ndarray, length_m: np.ndarray, what: str,
                   sag_text: list[str]) -> None:
    """Raise the error of :func:`_check_link_lengths` for the shortest link if it has no positive length.

    Parameters
    ----------
    key, height_m : str, float
        The height that sets the links' lengths and its value (m).
    x_m, length_m : ndarray (n,)
        Link positions along the line from its first support and their design lengths (m).
    what : str
        "dropper" or "hanger".
    sag_text : list of str
        Per link, what sags onto what, with a ``{:.3f}`` for the sag (m).
    """
    k = int(np.argmin(length_m))
    if length_m[k] > 0.0:
        return
    needed = height_m - float(length_m[k])
    raise parameter_error(
        key, height_m, "m",
        f"> about {needed:.3f} m on line {line.name!r}, so that every {what} has a positive length: "
        f"{sag_text[k].format(needed)} at the {what} {line.start_m + x_m[k]:.2f} m along the "
        f"track, which would be {length_m[k]:.3f} m long")


def wind_load(positions_m: np.ndarray, nodes: np.ndarray, diameter_m: np.ndarray,
              environment: EnvironmentParams) -> np.ndarray:
    """Nodal loads of a cross wind along +Y on wires, lumped half on each end node of every element.

    The drag per unit length is ``q = rho v^2 C_d d / 2`` (air density, the environment's
    ``cross_wind_speed_m_s``, ``wire_drag_coefficient`` and the wire's diameter); it acts on the element's
    length projected on the plane normal to the wind, ``hypot(dx, dz)``, and across the wire: the part of
    ``q hypot(dx, dz) Y`` along the element is left out (the cross-flow principle: a yawed cylinder's drag
    is normal to it; with the whole force along Y, a wire at an angle to X took the along-wire part into its
    tension once its supports were free along the track). The load is that of the design geometry and keeps
    its direction (no follower load).

    Parameters
    ----------
    positions_m : ndarray (n_nodes, 3)
        Node positions (m).
    nodes : ndarray (n_e, 2) int
        End nodes of each element.
    diameter_m : ndarray (n_e,)
        Wire diameter of each element (m).
    environment : EnvironmentParams

    Returns
    -------
    ndarray (6 n_nodes,)
        Nodal forces (N) on the translations: along Y, and along X and Z the part that turns the force
        across an element at an angle to X; zeros without wind.
    """
    f = np.zeros(DOF_PER_NODE * len(positions_m))
    v = environment.cross_wind_speed_m_s
    if v == 0.0:
        return f
    d = positions_m[nodes[:, 1]] - positions_m[nodes[:, 0]]
    exposed = np.hypot(d[:, 0], d[:, 2])
    q = 0.5 * environment.air_density_kg_m3 * v**2 * environment.wire_drag_coefficient * diameter_m * exposed
    e = d / np.linalg.norm(d, axis=1, keepdims=True)
    force = q[:, None] * (np.array([0.0, 1.0, 0.0]) - e[:, 1:2] * e)  # q Y less its part along the element
    for end in (0, 1):
        for k in range(3):
            np.add.at(f, DOF_PER_NODE * nodes[:, end] + k, 0.5 * force[:, k])
    return f
