"""3D beam-element single-arm pantograph (Koyama, Nagao, Ikeda, QR of RTRI 62(2), 2021, section 2.2, Fig. 2).

The frame is built from the 6-DOF beams of :mod:`catsim_core.fem.beam` and linearised about its working
position into a :class:`~catsim_core.pantograph.model.PantographModel`.

Geometry (pantograph frame: x running, y lateral to the left, z up; origin at the *base point* on the
roof, vertically below the head reference point in the working position)::

                 H ---------------- P  apex: head support (cross bar along y) with the panhead above
         head rod /               / upper arm
                 G -------------- K  knuckle
                                 / \\
                      lower arm /   E  elbow lever, the upper arm prolonged beyond K
                               /   /
                              A   /  coupling rod
                                 C

- lower arm ``A -> K`` (length, angle above horizontal), hinged to the base at ``A`` about y;
- upper arm ``K -> P`` hinged to the lower arm at ``K``; ``P`` lies above the base point (x = 0), which
  fixes the upper arm's angle; prolonged beyond ``K`` to ``E`` by the elbow lever;
- coupling rod ``C -> E`` from a base anchor ``C``: the four-bar A-K-E-C that makes the upper arm turn
  with the lower arm (one mechanism DOF, raising/lowering);
- head rod ``G -> H``, parallel to the upper arm and offset from it by the same vector at both ends (a
  lever ``K -> G`` on the lower arm and ``P -> H`` on the head support): the parallelogram K-P-H-G that
  keeps the head support's pitch tied to the lower arm;
- head support: a cross bar along y through ``P`` carrying the two suspension points at ``y = +-b/2``;
- panhead, on two suspensions (left, right): vertical spring and damper, guides stiff along x and y and
  about z, a pitch spring about y, free in roll about x, so the panhead heaves, rolls and pitches on them;
  side members along x at ``y = +-b/2`` carry the front and rear collector strips (along y, at
  ``x = +-s/2``), a centre bar along x joins the strips' middles and holds the *head reference point*
  (the middle of the panhead at the top of the strips); horns prolong both ends of each strip as
  polylines of straight elements that bend downwards.

Joints (hinges, the suspensions, the base attachment) are coincident node pairs joined by a 6x6 spring in
global axes, ``[[k, -k], [-k, k]]`` with ``k = diag(k_x, k_y, k_z, k_rx, k_ry, k_rz)``: stiff in the
three translations and the two non-hinge rotations, free about the hinge axis y. The base joints at ``A``
and ``C`` tie the frame to the ground (the roof): a unit base heave moves their vertical springs' ground
ends by one unit, so ``base_z_load`` is those springs' stiffness and ``base_vz_load`` their damping, as
:meth:`PantographModel.base_force_N` assumes.

The drive: the static uplift acts as a torque ``lambda F_up`` on the lower arm about its base hinge,
with the equivalent lever ``lambda = dz_head / dtheta_A`` (head rise per radian of lower-arm rotation,
computed from the mechanism) so that a unit uplift and a unit force at the head do the same virtual work
on the mechanism. The uplift spring / air bellows characteristic is a torsion spring
``k_theta = k_drive lambda^2`` about the hinge, ``k_drive`` the equivalent vertical stiffness at the head
(small: it keeps the static problem solvable and places the mechanism mode below 1 Hz); the base damper
is a rotational damper ``c_theta = c_base lambda^2`` on the same hinge.

Linearisation: ``q`` is measured from the working position, in which the wire presses on the panhead with
the static uplift and gravity and the static uplift are balanced by the drive (and the preloaded
suspension), so neither appears in ``M q'' + C q' + K q = f``. The matrices are those of the unstressed
frame: the geometric stiffness of the members and of the mechanism under the static loads (a few hundred
newtons on members of stiffness 1e5-1e7 N/m) is neglected.

Damping: the suspension dampers and the base damper as given, plus stiffness-proportional structural
damping ``C_s = (2 zeta / omega_s) K_s`` on the beams and joints (``K_s``: all stiffness except the drive
and the suspension springs, which have their own dampers). The mass-proportional Rayleigh term is left out
on purpose: it would damp the frame's rigid motion with the roof (a base heave would be resisted).

Mass: HRZ-lumped beams (diagonal), :func:`catsim_core.fem.model.lumped_mass_diagonal`; the horns carry
their mass as a mass per length.

Contact elements (``nodes_m``...): the strips' and the horns' beam nodes, positions relative to the head
reference point; the strips' beam axes are put at the top of the strips (the centroid offset is
neglected). Stoppers: per suspension, an upper stopper on ``w = u_z(panhead) - u_z(cross bar)`` and a
lower one on ``-w``, with the travel from the working position and the paper's 1e5 N/m.

Bundled parameter sets are in ``catsim_core/pantograph/data/``; :func:`bundled_frame3d` finds them.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from catsim_core.fem.model import (
    DOF_PER_NODE,
    BeamSet,
    SpringSet,
    Structure,
    beam_operators,
    lumped_mass_diagonal,
    tangent_stiffness,
)
from catsim_core.pantograph.model import HORN, STRIP, PantographModel
from catsim_core.params import ParameterError, load_dataclass, load_toml, param, parameter_error

HORN_RADIUS_OF_GYRATION_SQ_M2 = 1.0e-4
"""Radius of gyration squared of the horn tube's section (m^2): a tube of about 28 mm diameter."""

__all__ = ["Frame3DParams", "HornParams", "SectionParams", "SuspensionParams", "build_frame3d",
           "bundled_frame3d", "drive_lever_m", "load_frame3d"]


@dataclass(frozen=True, kw_only=True)
class SectionParams:
    """Cross-section of a member (same bending stiffness in both planes)."""

    axial_stiffness_N: float = param(unit="N", min=0.0, min_exclusive=True, doc="EA")
    bending_stiffness_Nm2: float = param(unit="N m^2", min=0.0, min_exclusive=True, doc="EI, both planes")
    torsional_stiffness_Nm2: float = param(unit="N m^2", min=0.0, min_exclusive=True, doc="GJ")
    mass_per_length_kg_m: float = param(unit="kg/m", min=0.0, min_exclusive=True,
                                        doc="mass per length, fittings included")
    polar_radius_sq_m2: float = param(unit="m^2", min=0.0, min_exclusive=True,
                                      doc="I_p / A, for the torsional inertia")


@dataclass(frozen=True, kw_only=True)
class GeometryParams:
    """Side-view geometry of the frame in its working position (all in the x-z plane, y = 0)."""

    lower_hinge_x_m: float = param(unit="m", min=-3.0, max=3.0,
                                   doc="lower-arm base hinge A, running position from the base point")
    lower_hinge_z_m: float = param(unit="m", min=0.0, max=1.5, doc="lower-arm base hinge A, height above the roof")
    lower_arm_length_m: float = param(unit="m", min=0.3, max=4.0, doc="lower arm A -> knuckle K")
    lower_arm_angle_deg: float = param(unit="deg", min=0.0, max=80.0, min_exclusive=True,
                                       doc="lower arm above horizontal, rising towards +x")
    upper_arm_length_m: float = param(unit="m", min=0.3, max=4.0,
                                      doc="upper arm K -> apex P; P lies above the base point")
    elbow_lever_m: float = param(unit="m", min=0.02, max=0.5,
                                 doc="upper arm prolonged beyond K to the coupling rod's pin E")
    coupling_rod_base_x_m: float = param(unit="m", min=-3.0, max=3.0, doc="coupling rod base anchor C, running")
    coupling_rod_base_z_m: float = param(unit="m", min=0.0, max=1.5, doc="coupling rod base anchor C, height")
    head_rod_offset_m: float = param(unit="m", min=0.02, max=0.5,
                                     doc="head rod below the upper arm (parallelogram levers at K and P)")
    head_support_height_m: float = param(unit="m", min=0.0, max=0.5,
                                         doc="suspension height: cross bar (at P) to the top of the strips")


@dataclass(frozen=True, kw_only=True)
class HornParams:
    """A horn: a polyline of straight elements from the strip's end, outwards and bending downwards.

    The horn is taken as a thin round tube: EA = EI / r_g^2 with ``r_g^2`` =
    :data:`HORN_RADIUS_OF_GYRATION_SQ_M2`, GJ = EI / (1 + nu) with nu = 0.3, I_p / A = 2 r_g^2.
    """

    segment_lengths_m: tuple[float, ...] = param(unit="m", min=0.01, max=0.5, doc="element lengths, root first")
    segment_drop_angles_deg: tuple[float, ...] = param(unit="deg", min=0.0, max=85.0,
                                                       doc="each element's downward slope, non-decreasing")
    mass_kg: float = param(unit="kg", min=0.0, min_exclusive=True, doc="mass of one horn")
    bending_stiffness_Nm2: float = param(unit="N m^2", min=0.0, min_exclusive=True, doc="EI (and EA, GJ scaled)")

    def check(self) -> None:
        n = len(self.segment_lengths_m)
        if n == 0:
            raise parameter_error("segment_lengths_m", [], "m", "at least one element")
        if len(self.segment_drop_angles_deg) != n:
            raise parameter_error("segment_drop_angles_deg", list(self.segment_drop_angles_deg), "deg",
                                  f"{n} angles, one per element (segment_lengths_m has {n})")
        if any(b < a for a, b in zip(self.segment_drop_angles_deg, self.segment_drop_angles_deg[1:])):
            raise parameter_error("segment_drop_angles_deg", list(self.segment_drop_angles_deg), "deg",
                                  "non-decreasing: the horn bends downwards")


@dataclass(frozen=True, kw_only=True)
class SuspensionParams:
    """Panhead suspension: one spring box at the left and one at the right end of the cross bar."""

    spacing_m: float = param(unit="m", min=0.1, max=2.0, doc="lateral distance b between the two suspensions")
    stiffness_N_m: float = param(unit="N/m", min=0.0, min_exclusive=True, doc="vertical stiffness of one suspension")
    damping_Ns_m: float = param(unit="N s/m", min=0.0, doc="vertical damping of one suspension")
    guide_stiffness_N_m: float = param(1.0e7, unit="N/m", min=0.0, min_exclusive=True,
                                       doc="guides along x and y of one suspension")
    guide_yaw_stiffness_Nm_rad: float = param(1.0e5, unit="N m/rad", min=0.0, min_exclusive=True,
                                              doc="guide about z of one suspension")
    pitch_stiffness_Nm_rad: float = param(unit="N m/rad", min=0.0, min_exclusive=True,
                                          doc="panhead pitch (about y) stiffness of one suspension")
    stopper_travel_up_m: float = param(unit="m", min=0.0, min_exclusive=True,
                                       doc="rise of the panhead over the cross bar to the upper stopper, from the working position")
    stopper_travel_down_m: float = param(unit="m", min=0.0, min_exclusive=True,
                                         doc="fall of the panhead to the lower stopper, from the working position")
    stopper_stiffness_N_m: float = param(1.0e5, unit="N/m", min=0.0, min_exclusive=True,
                                         doc="stopper spring once reached (paper: 1e5 N/m)")


@dataclass(frozen=True, kw_only=True)
class Frame3DParams:
    """A single-arm pantograph for :func:`build_frame3d` (see the module docstring for the geometry)."""

    name: str = param("frame3d", doc="name")
    provenance: str = param("", doc="where the values come from")
    base_height_m: float = param(unit="m", min=0.5, max=6.0, doc="height of the base point (roof) above rail")
    geometry: GeometryParams = param(doc="side view of the linkage in the working position")
    lower_arm: SectionParams = param(doc="lower arm section")
    upper_arm: SectionParams = param(doc="upper arm section (also the elbow lever)")
    coupling_rod: SectionParams = param(doc="coupling rod section")
    head_rod: SectionParams = param(doc="head rod section (also its levers at K and P)")
    head_support: SectionParams = param(doc="cross bar at the apex")
    panhead_frame: SectionParams = param(doc="side members and centre bar of the panhead")
    strip: SectionParams = param(doc="collector strip with its carrier")
    strip_length_m: float = param(unit="m", min=0.3, max=2.0, doc="length of each collector strip along y")
    strip_spacing_m: float = param(unit="m", min=0.05, max=1.0, doc="distance s between front and rear strip along x")
    horn: HornParams = param(doc="horn at each end of each strip")
    suspension: SuspensionParams = param(doc="panhead suspension, guides and stoppers")
    drive_stiffness_N_m: float = param(unit="N/m", min=0.0, min_exclusive=True,
                                       doc="uplift characteristic as an equivalent vertical stiffness at the head")
    base_damping_Ns_m: float = param(unit="N s/m", min=0.0,
                                     doc="base hinge damper as an equivalent vertical damping at the head")
    joint_stiffness_N_m: float = param(1.0e8, unit="N/m", min=0.0, min_exclusive=True,
                                       doc="translational stiffness of the hinges and base ties")
    joint_rotational_stiffness_Nm_rad: float = param(1.0e6, unit="N m/rad", min=0.0, min_exclusive=True,
                                                     doc="hinge stiffness about the two non-hinge axes")
    structural_damping_ratio: float = param(unit="-", min=0.0, max=0.2, doc="damping ratio zeta of the members")
    structural_damping_frequency_Hz: float = param(unit="Hz", min=0.0, min_exclusive=True,
                                                   doc="frequency at which the stiffness-proportional damping has zeta")

    def check(self) -> None:
        g = self.geometry
        knuckle_x = g.lower_hinge_x_m + g.lower_arm_length_m * math.cos(math.radians(g.lower_arm_angle_deg))
        if g.upper_arm_length_m <= abs(knuckle_x) + 0.05:
            raise parameter_error("geometry.upper_arm_length_m", g.upper_arm_length_m, "m",
                                  f"> |x of the knuckle| + 0.05 m = {abs(knuckle_x) + 0.05:.3f} m, so that the apex "
                                  "lies above the base point")
        if self.suspension.spacing_m >= self.strip_length_m:
            raise parameter_error("suspension.spacing_m", self.suspension.spacing_m, "m",
                                  f"< strip_length_m = {self.strip_length_m:g} m: the suspensions carry the strips")
        c = np.array([g.coupling_rod_base_x_m, g.coupling_rod_base_z_m])
        a = np.array([g.lower_hinge_x_m, g.lower_hinge_z_m])
        if np.linalg.norm(c - a) < 0.02:
            raise parameter_error("geometry.coupling_rod_base_x_m", g.coupling_rod_base_x_m, "m",
                                  "the coupling rod's anchor C at least 0.02 m from the lower-arm hinge A")


def load_frame3d(path: str | Path) -> Frame3DParams:
    """Read a :class:`Frame3DParams` TOML file (raises :class:`ParameterError` naming the key)."""
    return load_dataclass(Frame3DParams, load_toml(path), source=str(path))


def bundled_frame3d(name: str) -> Path:
    """Path of a parameter set shipped with catsim (``single_arm_conventional``, ``shinkansen``)."""
    base = resources.files("catsim_core") / "pantograph" / "data"
    candidate = Path(str(base / f"{name}.toml"))
    if not candidate.is_file():
        known = sorted(p.name[:-5] for p in base.iterdir() if p.name.endswith(".toml"))
        raise ParameterError(f"no bundled 3D pantograph {name!r}; known: {', '.join(known)}")
    return candidate


# ------------------------------------------------------------------------------------------------------
# Topology
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Frame:
    """Nodes, members and joints of the frame before assembly (built once, plain arrays and lists)."""

    positions_m: np.ndarray              # (n_nodes, 3), base point at the origin
    beams: BeamSet
    joints: list[tuple[int, int, np.ndarray]]   # (node a, node b or -1 for ground, diag of the 6x6 spring)
    base_ties: list[int]                 # nodes tied to the ground (their vertical ties carry the base heave)
    hinge_node: int                      # lower arm at A: the drive and the base damper act on its ry
    suspensions: list[tuple[int, int]]   # (cross-bar node, panhead node), left then right
    head_node: int                       # head reference point
    strip_middles: list[int]
    contact_chains: list[tuple[str, str, list[int]]]  # (name, kind, nodes along the part)


class _Builder:
    def __init__(self) -> None:
        self.x: list[np.ndarray] = []
        self.members: list[tuple[int, int, SectionParams]] = []

    def node(self, p: np.ndarray | list[float]) -> int:
        self.x.append(np.asarray(p, float))
        return len(self.x) - 1

    def chain(self, a: int, b: int, n: int, section: SectionParams) -> list[int]:
        """Nodes a .. b joined by n equal members; returns all n + 1 nodes."""
        xa, xb = self.x[a], self.x[b]
        nodes = [a] + [self.node(xa + (xb - xa) * k / n) for k in range(1, n)] + [b]
        for i, j in itertools.pairwise(nodes):
            self.members.append((i, j, section))
        return nodes


def _side_view(g: GeometryParams) -> dict[str, np.ndarray]:
    """Linkage points A, K, P, E, C, G, H in the x-z plane (y = 0), shape (3,) each."""
    th = math.radians(g.lower_arm_angle_deg)
    a = np.array([g.lower_hinge_x_m, 0.0, g.lower_hinge_z_m])
    k = a + g.lower_arm_length_m * np.array([math.cos(th), 0.0, math.sin(th)])
    p = np.array([0.0, 0.0, k[2] + math.sqrt(g.upper_arm_length_m**2 - k[0] ** 2)])
    e = k + g.elbow_lever_m * (k - p) / np.linalg.norm(k - p)
    c = np.array([g.coupling_rod_base_x_m, 0.0, g.coupling_rod_base_z_m])
    offset = np.array([0.0, 0.0, -g.head_rod_offset_m])
    return {"A": a, "K": k, "P": p, "E": e, "C": c, "G": k + offset, "H": p + offset}


def _frame(p: Frame3DParams) -> _Frame:
    g, s = p.geometry, p.suspension
    pts = _side_view(g)
    b = _Builder()
    kt, kr = p.joint_stiffness_N_m, p.joint_rotational_stiffness_Nm_rad
    hinge_y = np.array([kt, kt, kt, kr, 0.0, kr])  # free about the hinge axis y
    joints: list[tuple[int, int, np.ndarray]] = []

    def pin(a: int) -> int:
        """A node coincident with `a`, hinged to it about y."""
        n = b.node(b.x[a])
        joints.append((a, n, hinge_y))
        return n

    # lower arm A -> K with the head rod's lever K -> G
    a = b.node(pts["A"])
    k_low = b.node(pts["K"])
    b.chain(a, k_low, 4, p.lower_arm)
    g_lever = b.node(pts["G"])
    b.chain(k_low, g_lever, 1, p.head_rod)
    # upper arm E -> K -> P, hinged to the lower arm at K
    k_up = pin(k_low)
    e = b.node(pts["E"])
    b.chain(e, k_up, 1, p.upper_arm)
    apex = b.node(pts["P"])
    b.chain(k_up, apex, 4, p.upper_arm)
    # coupling rod C -> E, hinged at both ends; C tied to the roof, free about y
    c = b.node(pts["C"])
    e_rod = pin(e)
    b.chain(c, e_rod, 2, p.coupling_rod)
    # head support: hinged to the apex, lever P -> H, cross bar along y
    support = pin(apex)
    h_lever = b.node(pts["H"])
    b.chain(support, h_lever, 1, p.head_rod)
    half_b = 0.5 * s.spacing_m
    bar = [b.node(pts["P"] + [0.0, y, 0.0]) for y in (half_b, -half_b)]
    for end in bar:
        b.chain(support, end, 1, p.head_support)
    # head rod G -> H, hinged at both ends
    b.chain(pin(g_lever), pin(h_lever), 2, p.head_rod)
    # panhead: strips at z_ref, suspension nodes in the side members
    z_ref = pts["P"][2] + g.head_support_height_m
    half_s, half_l = 0.5 * p.strip_spacing_m, 0.5 * p.strip_length_m
    ys = np.array([-half_l, -0.5 * (half_l + half_b), -half_b, -0.5 * half_b, 0.0,
                   0.5 * half_b, half_b, 0.5 * (half_l + half_b), half_l])
    strips = {}
    for label, x_strip in (("front", half_s), ("rear", -half_s)):
        strip_nodes = [b.node([x_strip, y, z_ref]) for y in ys]
        for i, j in itertools.pairwise(strip_nodes):
            b.members.append((i, j, p.strip))
        strips[label] = strip_nodes
    mid = len(ys) // 2
    i_left, i_right = int(np.flatnonzero(ys == half_b)[0]), int(np.flatnonzero(ys == -half_b)[0])
    suspended = []
    for i_side, cross in ((i_left, bar[0]), (i_right, bar[1])):
        node = b.node([0.0, ys[i_side], z_ref])
        b.chain(strips["rear"][i_side], node, 1, p.panhead_frame)
        b.chain(node, strips["front"][i_side], 1, p.panhead_frame)
        suspended.append((cross, node))
        # guides along x, y and about z, pitch spring, free in roll; the vertical spring and damper are
        # assembled apart (they are not damped structurally)
        joints.append((cross, node, np.array([s.guide_stiffness_N_m, s.guide_stiffness_N_m, 0.0,
                                              0.0, s.pitch_stiffness_Nm_rad, s.guide_yaw_stiffness_Nm_rad])))
    head = b.node([0.0, 0.0, z_ref])
    b.chain(strips["rear"][mid], head, 1, p.panhead_frame)
    b.chain(head, strips["front"][mid], 1, p.panhead_frame)
    # horns: outward from each strip end, bending down; their mass as a mass per length
    h = p.horn
    horn_section = SectionParams(
        axial_stiffness_N=h.bending_stiffness_Nm2 / HORN_RADIUS_OF_GYRATION_SQ_M2,
        bending_stiffness_Nm2=h.bending_stiffness_Nm2, torsional_stiffness_Nm2=h.bending_stiffness_Nm2 / 1.3,
        mass_per_length_kg_m=h.mass_kg / sum(h.segment_lengths_m),
        polar_radius_sq_m2=2.0 * HORN_RADIUS_OF_GYRATION_SQ_M2)
    chains: list[tuple[str, str, list[int]]] = [("front strip", STRIP, strips["front"]),
                                                ("rear strip", STRIP, strips["rear"])]
    for label in ("front", "rear"):
        for side, sign, end in (("left", 1.0, strips[label][-1]), ("right", -1.0, strips[label][0])):
            horn_nodes = [end]
            for length, angle in zip(h.segment_lengths_m, h.segment_drop_angles_deg):
                t = math.radians(angle)
                tip = b.x[horn_nodes[-1]] + length * np.array([0.0, sign * math.cos(t), -math.sin(t)])
                horn_nodes.append(b.node(tip))
                b.members.append((horn_nodes[-2], horn_nodes[-1], horn_section))
            chains.append((f"{label} {side} horn", HORN, horn_nodes))
    # base: A and C tied to the roof; A's rotation about y is the drive's (added in assembly)
    joints.append((a, -1, np.array([kt, kt, kt, kr, 0.0, kr])))
    joints.append((c, -1, hinge_y))

    x = np.array(b.x)
    nodes = np.array([(i, j) for i, j, _ in b.members])
    sec = [m[2] for m in b.members]
    length = np.linalg.norm(x[nodes[:, 1]] - x[nodes[:, 0]], axis=1)
    ei = np.array([q.bending_stiffness_Nm2 for q in sec])
    beams = BeamSet(nodes=nodes, rest_length_m=length, ea_N=np.array([q.axial_stiffness_N for q in sec]),
                    ei_2_Nm2=ei, ei_3_Nm2=ei.copy(), gj_Nm2=np.array([q.torsional_stiffness_Nm2 for q in sec]),
                    mass_per_length_kg_m=np.array([q.mass_per_length_kg_m for q in sec]),
                    polar_radius_sq_m2=np.array([q.polar_radius_sq_m2 for q in sec]), group=np.zeros(len(sec), int))
    return _Frame(positions_m=x, beams=beams, joints=joints, base_ties=[a, c], hinge_node=a,
                  suspensions=suspended, head_node=head, strip_middles=[strips["front"][mid], strips["rear"][mid]],
                  contact_chains=chains)


# ------------------------------------------------------------------------------------------------------
# Assembly
# ------------------------------------------------------------------------------------------------------
def _joint_stiffness(joints: list[tuple[int, int, np.ndarray]], n_dof: int) -> np.ndarray:
    """Dense stiffness of the joint springs (see module docstring), (n_dof, n_dof)."""
    k = np.zeros((n_dof, n_dof))
    for a, b, diag in joints:
        ia = DOF_PER_NODE * a + np.arange(6)
        k[ia, ia] += diag
        if b >= 0:
            ib = DOF_PER_NODE * b + np.arange(6)
            k[ib, ib] += diag
            k[ia, ib] -= diag
            k[ib, ia] -= diag
    return k


def _beam_matrices(frame: _Frame) -> tuple[np.ndarray, np.ndarray]:
    """Dense stiffness and lumped mass diagonal of the beams, at the reference (unstressed) configuration."""
    n_nodes = len(frame.positions_m)
    structure = Structure(positions_m=frame.positions_m, beams=frame.beams, springs=SpringSet.empty(),
                          point_mass=np.zeros((n_nodes, DOF_PER_NODE)), fixed_dofs=np.zeros(0, int),
                          external_load_N=np.zeros(DOF_PER_NODE * n_nodes), group_names=("pantograph",))
    ops = beam_operators(structure)
    k = tangent_stiffness(structure, ops, np.zeros(structure.n_dof)).toarray()
    return 0.5 * (k + k.T), lumped_mass_diagonal(structure, ops)


def _head_vector(frame: _Frame, n_dof: int) -> np.ndarray:
    """Unit upward force at the head reference point, shared by the strips' middle nodes."""
    h = np.zeros(n_dof)
    for node in frame.strip_middles:
        h[DOF_PER_NODE * node + 2] = 1.0 / len(frame.strip_middles)
    return h


def _suspension_matrices(frame: _Frame, s: SuspensionParams, n_dof: int) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and damping of the suspensions' vertical springs and dampers, (n_dof, n_dof) each."""
    k = np.zeros((n_dof, n_dof))
    c = np.zeros((n_dof, n_dof))
    for cross, head in frame.suspensions:
        i, j = DOF_PER_NODE * cross + 2, DOF_PER_NODE * head + 2
        for mat, value in ((k, s.stiffness_N_m), (c, s.damping_Ns_m)):
            mat[[i, j], [i, j]] += value
            mat[i, j] -= value
            mat[j, i] -= value
    return k, c


def _lever(k_frame: np.ndarray, frame: _Frame) -> float:
    """Equivalent lever ``dz_head / dtheta_A`` of the mechanism (m/rad).

    `k_frame` is the stiffness without the drive: a mechanism. A unit torque against a torsion spring far
    softer than the members turns it (almost) rigidly, so the ratio of head rise to hinge rotation is the
    mechanism's (to about probe / member stiffness, 1e-6).
    """
    n = len(k_frame)
    ry = DOF_PER_NODE * frame.hinge_node + 4
    probe = 1e-2  # N m/rad, against members of 1e4 N m/rad and more
    k = k_frame.copy()
    k[ry, ry] += probe
    torque = np.zeros(n)
    torque[ry] = 1.0
    x = np.linalg.solve(k, torque)
    return float(_head_vector(frame, n) @ x / x[ry])


def drive_lever_m(params: Frame3DParams) -> float:
    """The drive's equivalent lever ``lambda`` (m/rad): head rise per radian of lower-arm rotation about y.

    Negative when a positive rotation about y (which turns +x towards -z) lowers the head, as for a
    lower arm that rises towards +x.
    """
    frame = _frame(params)
    k_beam, _ = _beam_matrices(frame)
    n = len(k_beam)
    k_susp, _ = _suspension_matrices(frame, params.suspension, n)
    return _lever(k_beam + _joint_stiffness(frame.joints, n) + k_susp, frame)


def build_frame3d(params: Frame3DParams, *, static_uplift_N: float, name: str | None = None) -> PantographModel:
    """The frame of `params` linearised about its working position, as a :class:`PantographModel`.

    Parameters
    ----------
    params : Frame3DParams
    static_uplift_N : float
        Static uplift force F_0 (N) the wire carries in the working position.
    name : str, optional
        Model name; default ``params.name``.

    Returns
    -------
    PantographModel
        DOFs: six per node (``ux uy uz rx ry rz``), nodes in build order; ``head_dof`` is the vertical DOF
        of the head reference point (the centre bar's middle node).
    """
    frame = _frame(params)
    k_beam, m_diag = _beam_matrices(frame)
    n = len(k_beam)
    k_struct = k_beam + _joint_stiffness(frame.joints, n)
    k_susp, c_susp = _suspension_matrices(frame, params.suspension, n)  # damped by their own dampers only
    lever = _lever(k_struct + k_susp, frame)
    ry = DOF_PER_NODE * frame.hinge_node + 4
    stiffness = k_struct + k_susp
    stiffness[ry, ry] += params.drive_stiffness_N_m * lever**2
    a1 = 2.0 * params.structural_damping_ratio / (2.0 * math.pi * params.structural_damping_frequency_Hz)
    damping = a1 * k_struct + c_susp
    damping[ry, ry] += params.base_damping_Ns_m * lever**2

    tied_z = np.array([DOF_PER_NODE * node + 2 for node in frame.base_ties])
    base_z, base_vz = np.zeros(n), np.zeros(n)
    base_z[tied_z] = params.joint_stiffness_N_m
    base_vz[tied_z] = a1 * params.joint_stiffness_N_m
    uplift = np.zeros(n)
    uplift[ry] = lever  # torque per newton of uplift, same virtual work as a newton at the head

    head_dof = DOF_PER_NODE * frame.head_node + 2
    ref = frame.positions_m[frame.head_node]
    contact_nodes = sorted({node for _, _, chain in frame.contact_chains for node in chain})
    local = {node: i for i, node in enumerate(contact_nodes)}
    elements, element_part = [], []
    for part, (_, _, chain) in enumerate(frame.contact_chains):
        for i, j in itertools.pairwise(chain):
            elements.append((local[i], local[j]))
            element_part.append(part)
    stopper_w = np.zeros((2 * len(frame.suspensions), n))
    for s, (cross, head) in enumerate(frame.suspensions):
        w = np.zeros(n)
        w[DOF_PER_NODE * head + 2] = 1.0
        w[DOF_PER_NODE * cross + 2] = -1.0
        stopper_w[2 * s], stopper_w[2 * s + 1] = w, -w
    sp = params.suspension
    limits = np.tile([sp.stopper_travel_up_m, sp.stopper_travel_down_m], len(frame.suspensions))
    return PantographModel(
        name=name or params.name,
        mass_kg=np.diag(m_diag),
        stiffness=0.5 * (stiffness + stiffness.T),
        damping=0.5 * (damping + damping.T),
        uplift_load=uplift,
        head_load=_head_vector(frame, n),
        base_z_load=base_z,
        base_vz_load=base_vz,
        static_uplift_N=float(static_uplift_N),
        head_dof=head_dof,
        nodes_m=frame.positions_m[contact_nodes] - ref,
        node_dofs=np.array([DOF_PER_NODE * node + np.arange(3) for node in contact_nodes]),
        elements=np.array(elements),
        element_part=np.array(element_part),
        parts=tuple((label, kind) for label, kind, _ in frame.contact_chains),
        stopper_w=stopper_w,
        stopper_limit_m=limits,
        stopper_stiffness_N_m=np.full(len(limits), sp.stopper_stiffness_N_m),
        working_half_width_m=0.5 * params.strip_length_m,
        base_height_m=float(params.base_height_m),
        provenance=f"{params.provenance}; drive lever {lever:.4f} m/rad".lstrip("; "),
    )
