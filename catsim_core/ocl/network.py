"""Several OCLs in one 3D space: each laid out on its own track, merged into one structure, joined by crossing clamps.

Each line is built by :func:`catsim_core.ocl.layout.build_line` (its own tension length, terminations and
form-finding) and the structures are merged. Where two contact wires cross in plan (a crossing at a
turnout, Koyama et al. 2021, section 4.2) a *crossing clamp* joins them: both lines get a node at the
crossing point and a spring of the clamp's stiffness joins the two nodes, unloaded in the design state
(both wires are in equilibrium there on their own, at their own heights).

Each line keeps its own station-by-station numbering, one line after the other: with the crossing clamps
solved as ties (``solver.crossing_clamps = "ties"``, :class:`catsim_core.solver.system.Ties`) nothing else
joins two lines, so the effective matrix is as narrow as one line's band. With ``"band"`` (the scheme
before) the merged nodes are renumbered by reverse Cuthill-McKee so the clamps fall inside the band, which
then holds the lines side by side wherever they run together (half-bandwidth 53 on the crossing, 26 on the
3 km section's overlap, against 20).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from catsim_core.alignment import Alignment, straight_track
from catsim_core.fem.model import DOF_PER_NODE, BeamSet, SpringSet, Structure
from catsim_core.ocl.layout import OclModel, build_line, registration_points
from catsim_core.params import ParameterError, parameter_error
from catsim_core.scenario import Scenario

__all__ = ["Network", "build_network", "contact_wire_plan", "track_alignments"]


@dataclass(frozen=True)
class Network:
    """The merged structure of every OCL and the index sets of each line in it.

    Attributes
    ----------
    structure : Structure
    lines : tuple of OclModel
        One per OCL, main line first; each carries the merged ``structure`` and node and spring indices
        into it.
    crossing_springs : ndarray (k,) int
        Spring indices of the crossing clamps.
    crossing_points_m : ndarray (k, 3)
        Plan crossing points, at the lower wire's height (m).
    """

    structure: Structure
    lines: tuple[OclModel, ...]
    crossing_springs: np.ndarray
    crossing_points_m: np.ndarray


def track_alignments(scenario: Scenario) -> dict[str, Alignment]:
    """Every track of the scenario by name, "" for the default one (first track, or straight along X)."""
    if not scenario.tracks:
        length = max(ln.start_m + ln.length_m for ln in scenario.ocls) + 1.0
        a = Alignment.from_params(straight_track(max(length, scenario.operation.end_m + 1.0)))
        return {"": a}
    out = {t.name: Alignment.from_params(t) for t in scenario.tracks}
    out[""] = out[scenario.tracks[0].name]
    return out


def contact_wire_plan(line, alignment: Alignment) -> np.ndarray:
    """Plan polyline of a line's contact wire through its registration points (m), (n_sup, 2)."""
    return registration_points(line, alignment)[0][:, :2]


def _crossing(pa: np.ndarray, pb: np.ndarray, near_xy: np.ndarray | None,
              where: str = "crossings") -> tuple[int, float, int, float]:
    """Crossing of two plan polylines: (segment of a, fraction, segment of b, fraction); nearest to near_xy.
    ``where`` names the crossing in the message of two that do not cross."""
    found = []
    for i in range(len(pa) - 1):
        a0, da = pa[i], pa[i + 1] - pa[i]
        for j in range(len(pb) - 1):
            b0, db = pb[j], pb[j + 1] - pb[j]
            det = da[0] * (-db[1]) - da[1] * (-db[0])
            if abs(det) < 1e-12:
                continue
            rhs = b0 - a0
            s = (rhs[0] * (-db[1]) - rhs[1] * (-db[0])) / det
            t = (da[0] * rhs[1] - da[1] * rhs[0]) / det
            if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
                found.append((i, s, j, t, a0 + s * da))
    if not found:
        raise ParameterError(f"{where}: the two contact wires do not cross in plan between their first and last "
                             "supports (the chords through their registration points); a crossing needs the two "
                             "lines laid so that they do, e.g. their tracks or staggers changed", key=where)
    if near_xy is not None:
        found.sort(key=lambda f: float(np.hypot(*(f[4] - near_xy))))
    i, s, j, t, _ = found[0]
    return i, s, j, t


def build_network(scenario: Scenario) -> Network:
    """Lay out every OCL of the scenario on its track, merge them and add the crossing clamps."""
    env, h = scenario.environment, scenario.solver.element_length_m
    aligns = track_alignments(scenario)
    lines = scenario.ocls
    if len(lines) == 1 and not scenario.crossings:
        ocl = build_line(lines[0], env, h, aligns[lines[0].track])
        return Network(ocl.structure, (ocl,), np.zeros(0, int), np.zeros((0, 3)))
    index = {ln.name: k for k, ln in enumerate(lines)}
    extra: list[list[float]] = [[] for _ in lines]
    clamps = []
    for k, c in enumerate(scenario.crossings):
        ka, kb = index[c.line_a], index[c.line_b]
        la, lb = lines[ka], lines[kb]
        track = aligns[la.track]
        if c.near_m is not None and not 0.0 <= c.near_m <= track.length_m:
            raise parameter_error(f"crossings[{k}].near_m", c.near_m, "m",
                                  f"within [0, {track.length_m:g}] m, along the track of line_a ({la.name!r})")
        near = None if c.near_m is None else track.point(c.near_m)[:2]
        i, s, j, t = _crossing(contact_wire_plan(la, track), contact_wire_plan(lb, aligns[lb.track]), near,
                               f"crossings[{k}] ({c.line_a!r} and {c.line_b!r})")
        xa, xb = (i + s) * la.span_length_m, (j + t) * lb.span_length_m
        extra[ka].append(xa)
        extra[kb].append(xb)
        clamps.append((ka, xa, kb, xb, c))
    built = [build_line(ln, env, h, aligns[ln.track], extra[k]) for k, ln in enumerate(lines)]

    # merge, node offsets per line
    offsets = np.concatenate([[0], np.cumsum([b.structure.n_nodes for b in built])])
    spring_offsets = np.concatenate([[0], np.cumsum([len(b.structure.springs.node_a) for b in built])])
    st_list = [b.structure for b in built]

    def shift(nodes: np.ndarray, k: int) -> np.ndarray:
        return np.where(nodes >= 0, nodes + offsets[k], -1)

    beams = BeamSet(*(np.concatenate([getattr(st.beams, f) if f != "nodes" else st.beams.nodes + offsets[k]
                                      for k, st in enumerate(st_list)])
                      for f in ("nodes", "rest_length_m", "ea_N", "ei_2_Nm2", "ei_3_Nm2", "gj_Nm2",
                                "mass_per_length_kg_m", "polar_radius_sq_m2", "group")))
    node_a = [shift(st.springs.node_a, k) for k, st in enumerate(st_list)]
    node_b = [shift(st.springs.node_b, k) for k, st in enumerate(st_list)]
    stiff = [st.springs.stiffness_N_m for st in st_list]
    pre = [st.springs.preload_N for st in st_list]
    slack = [st.springs.slack_z for st in st_list]
    axes = [st.springs.axes_or_global() for st in st_list]
    positions = np.concatenate([st.positions_m for st in st_list])
    points = []
    for ka, xa, kb, xb, c in clamps:
        na = built[ka].contact_nodes[int(np.argmin(np.abs(built[ka].station_x_m - lines[ka].start_m - xa)))]
        nb = built[kb].contact_nodes[int(np.argmin(np.abs(built[kb].station_x_m - lines[kb].start_m - xb)))]
        node_a.append(np.array([na + offsets[ka]]))
        node_b.append(np.array([nb + offsets[kb]]))
        stiff.append(np.array([c.stiffness_N_m], float))
        pre.append(np.zeros((1, 3)))
        slack.append(np.zeros(1, bool))
        axes.append(np.eye(3)[None])  # a crossing clamp along the global axes (system.Ties takes it so)
        pa, pb = positions[na + offsets[ka]], positions[nb + offsets[kb]]
        points.append(pa if pa[2] <= pb[2] else pb)
    springs = SpringSet(np.concatenate(node_a), np.concatenate(node_b), np.concatenate(stiff),
                        np.concatenate(pre), np.concatenate(slack),
                        None if all(st.springs.axes is None for st in st_list) else np.concatenate(axes))
    structure = Structure(
        positions_m=positions,
        beams=beams,
        springs=springs,
        point_mass=np.concatenate([st.point_mass for st in st_list]),
        fixed_dofs=np.concatenate([st.fixed_dofs + DOF_PER_NODE * offsets[k] for k, st in enumerate(st_list)]),
        external_load_N=np.concatenate([st.external_load_N for st in st_list]),
        group_names=st_list[0].group_names,
    )
    n_springs_lines = int(spring_offsets[-1])
    beam_offsets = np.concatenate([[0], np.cumsum([len(st.beams.nodes) for st in st_list])])
    if scenario.solver.crossing_clamps == "band":
        structure, perm_inv = _renumber(structure)
    else:
        perm_inv = np.arange(structure.n_nodes)
    out_lines = []
    for k, b in enumerate(built):
        def m(nodes: np.ndarray, k: int = k) -> np.ndarray:
            return perm_inv[nodes + offsets[k]]
        out_lines.append(replace(
            b, structure=structure, contact_nodes=m(b.contact_nodes), messenger_nodes=m(b.messenger_nodes),
            dropper_top_nodes=m(b.dropper_top_nodes), dropper_clamps=b.dropper_clamps + spring_offsets[k],
            contact_beams=b.contact_beams + beam_offsets[k], messenger_beams=b.messenger_beams + beam_offsets[k],
            dropper_lower_nodes=m(b.dropper_lower_nodes), auxiliary_nodes=m(b.auxiliary_nodes),
            stitch_nodes=m(b.stitch_nodes), auxiliary_beams=b.auxiliary_beams + beam_offsets[k],
            stitch_beams=b.stitch_beams + beam_offsets[k]))
    return Network(structure, tuple(out_lines), n_springs_lines + np.arange(len(clamps)),
                   np.array(points).reshape(-1, 3))


def _renumber(structure: Structure) -> tuple[Structure, np.ndarray]:
    """Reverse Cuthill-McKee order of the nodes; returns the renumbered structure and old -> new node map."""
    n = structure.n_nodes
    e = structure.coupled_nodes()
    graph = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    graph = graph + graph.T
    order = reverse_cuthill_mckee(graph.tocsr(), symmetric_mode=True)
    inv = np.empty(n, int)
    inv[order] = np.arange(n)
    b, sp_ = structure.beams, structure.springs
    fixed = structure.fixed_dofs
    new = Structure(
        positions_m=structure.positions_m[order],
        beams=replace(b, nodes=inv[b.nodes]),
        springs=SpringSet(inv[sp_.node_a], np.where(sp_.node_b >= 0, inv[np.maximum(sp_.node_b, 0)], -1),
                          sp_.stiffness_N_m, sp_.preload_N, sp_.slack_z, sp_.axes),
        point_mass=structure.point_mass[order],
        fixed_dofs=np.sort(DOF_PER_NODE * inv[fixed // DOF_PER_NODE] + fixed % DOF_PER_NODE),
        external_load_N=structure.external_load_N.reshape(-1, DOF_PER_NODE)[order].ravel(),
        group_names=structure.group_names,
    )
    return new, inv
