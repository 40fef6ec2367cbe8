"""The contact search of a step: which contact-wire elements cross each panhead, and why none does.

Every contact-wire element near a panhead (plan index) is tried against every panhead contact element
(collector strips and horns); of the crossings of one OCL's wire with one part the nearest is kept
(Koyama et al. 2021, section 3.1). Crossings are found on the elements' chords; with the wire's cubic
(``solver.contact_interpolation = "hermite"``, :mod:`catsim_core.wire_shape`) a pair's gap is then taken to
the cubic, which lies off its chord by a fraction of a millimetre. When no wire crosses a panhead,
:func:`no_crossing_error` tells a dewirement (a wire beside the panhead) from a pantograph that has left the
modelled lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from catsim_core.solver.errors import ContactSearchError, DewirementError, StepError
from catsim_core.solver.kernels import LineKernels
from catsim_core.solver.panhead import PanheadKinematics
from catsim_core.solver.state import NO_POSE, Pose
from catsim_core.solver.system import System

VERTICAL_LOSS_M = 0.05
"""How far above or below the panhead's contact line (m) a wire within its lateral reach that crosses none of its
contact elements makes the message say the panhead left the wire vertically (a pair's gap stays below a few
centimetres while in contact)."""

WIRE_SEARCH_RADIUS_M = 5.0
"""How far from a panhead, in plan, a wire is looked for when none crosses it (dewirement or line end)."""


@dataclass(slots=True)
class Pair:
    """A contact-wire element crossing a panhead contact element in projection (paper, section 3.1).

    Attributes
    ----------
    line, part : int
        OCL and panhead part.
    element : int
        Contact-wire element; ``s`` (0..1) the position on it.
    pan_element : int
        Panhead contact element; ``r`` (0..1) the position on it.
    normal : ndarray (3,)
        Unit normal, strip to wire (global axes).
    gap_m : float
        Wire minus strip along the normal (m; negative: penetration).
    """

    line: int
    part: int
    element: int
    s: float
    pan_element: int
    r: float
    normal: np.ndarray
    gap_m: float


class ContactSearch:
    """The search of every pantograph's contact pairs on a system's contact wires.

    Parameters
    ----------
    system : System
    kinematics : PanheadKinematics
    kernels : LineKernels
        Its ``nearest`` runs the crossings.
    """

    def __init__(self, system: System, kinematics: PanheadKinematics, kernels: LineKernels):
        self.system = system
        self.kinematics = kinematics
        self.kernels = kernels
        self._elements = [np.asarray(p.model.elements, int).reshape(-1, 2) for p in system.pantographs]
        self._element_part = [[int(k) for k in p.model.element_part] for p in system.pantographs]
        self._several_lines = len(system.line.line_names) > 1
        self._compiled = None
        if kernels.kind == "compiled":
            from catsim_core.solver import _compiled

            line = system.line
            lift = line.wire_surface_lift_m
            # the compiled search's arrays: its arithmetic is the Python search's (see _compiled.panhead_pairs)
            # the panheads' nodes typed as the warm-up compiled them (an int array is int32 on Windows, numpy 1)
            self._heads = [(np.ascontiguousarray(p.model.nodes_m, float),
                            np.ascontiguousarray(p.model.node_dofs, np.int64)) for p in system.pantographs]
            self._compiled = (_compiled.head_nodes, _compiled.panhead_pairs,
                              [np.asarray(k, np.int64) for k in self._element_part],
                              np.ascontiguousarray(line.wire_static_m, float),
                              np.ascontiguousarray(line.wire_dofs, np.int64),
                              np.ascontiguousarray(line.wire_line, np.int64),
                              np.zeros((0, 2)) if lift is None else np.ascontiguousarray(lift, float))

    def pairs(self, pan: int, x_p: float, u: np.ndarray, q: np.ndarray, lever: float,
              pose: Pose = NO_POSE) -> list[Pair]:
        """Contact pairs of pantograph ``pan`` at ``x_p``: one per OCL and panhead part that cross in plan.

        Parameters
        ----------
        pan : int
        x_p : float
            Nominal position along the track (m).
        u : ndarray (n,)
            Line displacement.
        q : ndarray
            Pantograph displacement.
        lever : float
            Base point to head reference in the static position (m).
        pose : Pose
        """
        line = self.system.line
        kin = self.kinematics
        origin, rot = kin.head_frame(pan, x_p, lever, pose)
        if self._compiled is not None:
            return self._pairs_compiled(pan, x_p, origin, rot, q, u)
        nodes = kin.head_nodes(pan, origin, rot, q)
        if not np.isfinite(nodes).all():
            raise _not_finite(pan, x_p)
        cand = line.wire_index.candidates(nodes[:, :2].min(axis=0), nodes[:, :2].max(axis=0))
        if len(cand) == 0:
            return []
        d = line.wire_dofs[cand]
        ends = line.wire_static_m[cand] + np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
        lines = line.wire_line[cand]
        best: dict[tuple[int, int], Pair] = {}
        elements, element_part = self._elements[pan], self._element_part[pan]
        head_a, head_b = nodes[elements[:, 0]], nodes[elements[:, 1]]
        for w in np.unique(lines) if self._several_lines else (0,):
            sel = np.flatnonzero(lines == w) if self._several_lines else slice(None)
            elems = cand[sel]
            res = self.kernels.nearest(ends[sel], head_a, head_b)
            hit = np.flatnonzero(res.found)
            if len(hit) == 0:
                continue
            # one pair per part: the panhead element whose crossing has the smallest gap (the first of
            # equal ones); parts in the order of their first element (a dict keeps insertion order)
            gaps = res.gap_m.tolist()
            if line.wire_surface_lift_m is not None:  # a worn wire: its running surface is higher
                gaps = (res.gap_m + line.surface_lift_m(elems[res.element], res.s)).tolist()
            chosen: dict[int, int] = {}
            for e in hit.tolist():
                kind = element_part[e]
                held = chosen.get(kind)
                if held is None or gaps[e] < gaps[held]:
                    chosen[kind] = e
            for kind, e in chosen.items():
                best[(int(w), kind)] = Pair(int(w), kind, int(elems[res.element[e]]), float(res.s[e]), e,
                                            float(res.r[e]), res.normal[e], gaps[e])
        return self._on_cubic(list(best.values()), u)

    def _on_cubic(self, pairs: list[Pair], u: np.ndarray) -> list[Pair]:
        """The pairs with their gaps taken to the wire's cubic when the line has one (the crossings are found
        on the chords; the cubic lies off its chord by a fraction of a millimetre, zero at the nodes)."""
        line = self.system.line
        if line.wire_shape is None:
            return pairs
        for p in pairs:
            p.gap_m += float(p.normal @ line.wire_offset_m(p.element, p.s, u))
        return pairs

    def _pairs_compiled(self, pan: int, x_p: float, origin: np.ndarray, rot: np.ndarray, q: np.ndarray,
                        u: np.ndarray) -> list[Pair]:
        """:meth:`pairs` from the head frame on in two compiled calls (the same numbers, a few times faster): the
        head's nodes with their plan box, then the pairs among the elements the wire index holds near it."""
        head, kernel, parts, static, dofs, lines, lift = self._compiled  # type: ignore[misc]
        nodes, box = head(origin, rot, *self._heads[pan], q)
        if not math.isfinite(box[0]):
            raise _not_finite(pan, x_p)
        near, near_lo, near_hi = self.system.line.wire_index.near(box[:2], box[2:])
        if len(near) == 0:
            return []
        count, w, part, element, s, pan_element, r, normal, gap = kernel(
            nodes, box, self._elements[pan], parts[pan], near, near_lo, near_hi, static, dofs, lines, u, lift,
            self._several_lines)
        return self._on_cubic([Pair(int(w[k]), int(part[k]), int(element[k]), float(s[k]), int(pan_element[k]),
                                    float(r[k]), normal[k], float(gap[k])) for k in range(count)], u)

    def no_crossing_error(self, pan: int, x_p: float, u: np.ndarray, q: np.ndarray, lever: float, pose: Pose,
                          t_s: float) -> ContactSearchError:
        """Why no contact wire crosses pantograph ``pan``'s panhead: the line has ended, or a wire runs beside it.

        A wire within :data:`WIRE_SEARCH_RADIUS_M` whose element spans the panhead's running position is a
        :class:`DewirementError` naming the wire's lateral offset from the panhead's centre (head frame) and
        the collector's half width (its contact elements' largest lateral reach); otherwise the pantograph has
        left the modelled lines. ``x_p`` is the nominal position: the message gives the real one (plus the
        base's running displacement ``pose[0]``).
        """
        line = self.system.line
        where = f"pantograph {pan + 1} at {x_p + pose[0]:.2f} m, t = {t_s:.4f} s"
        origin, rot = self.kinematics.head_frame(pan, x_p, lever, pose)
        local_head = (self.kinematics.head_nodes(pan, origin, rot, q) - origin) @ rot
        # the collector's lateral reach on each side of its centre (a rolled base or a 3D frame's horns need
        # not be symmetric): a wire is beyond the end on its own side
        reach_left, reach_right = float(local_head[:, 1].max()), float(-local_head[:, 1].min())
        reach = np.array([WIRE_SEARCH_RADIUS_M, WIRE_SEARCH_RADIUS_M])
        cand = line.wire_index.candidates(origin[:2] - reach, origin[:2] + reach)
        if cand.size:
            d = line.wire_dofs[cand]
            ends = line.wire_static_m[cand] + np.where(d >= 0, u[np.maximum(d, 0)], 0.0)
            local = (ends - origin) @ rot  # (k, 2, 3): element ends in the head frame (x running, y lateral)
            xa, xb = local[:, 0, 0], local[:, 1, 0]
            spans = np.flatnonzero((np.minimum(xa, xb) <= 0.0) & (np.maximum(xa, xb) >= 0.0) & (xa != xb))
            if spans.size:
                w = -xa[spans] / (xb[spans] - xa[spans])
                y = (1 - w) * local[spans, 0, 1] + w * local[spans, 1, 1]
                # above the panhead's contact nodes as they are (displaced by q), not its static reference
                z = (1 - w) * local[spans, 0, 2] + w * local[spans, 1, 2] - float(local_head[:, 2].mean())
                k = int(np.argmin(np.abs(y)))
                name = line.line_names[int(line.wire_line[cand[spans[k]]])]
                side = reach_left if y[k] > 0.0 else reach_right
                if abs(y[k]) > side:
                    # four digits: a wire just beyond the end reads 0.6004 against 0.6000, not 0.600 against 0.600
                    where_wire = f"beyond the end of its collector (half width {side:.4f} m on that side)"
                    return DewirementError(
                        f"{where}: the contact wire of OCL {name!r} is {y[k]:+.4f} m from the panhead's centre, "
                        f"{where_wire}: the panhead has lost the wire (dewirement; stagger, wind or lateral motion "
                        "beyond the working width)")
                # within the lateral reach, but crossing no contact element: the panhead has left the wire
                # vertically (pulled down by a lift or a base motion, or thrown up through it), or the wire runs
                # between two parts of the panhead
                if abs(z[k]) > VERTICAL_LOSS_M:
                    above = "above" if z[k] > 0.0 else "below"
                    return DewirementError(
                        f"{where}: the contact wire of OCL {name!r} is {abs(z[k]):.3f} m {above} the panhead's "
                        f"contact line, {y[k]:+.3f} m from its centre: the panhead has left the wire vertically "
                        "(an aerodynamic lift, a base motion or an uplift beyond what the wire and the "
                        "pantograph's stroke hold)")
                return DewirementError(
                    f"{where}: the contact wire of OCL {name!r} is {y[k]:+.3f} m from the panhead's centre, within "
                    f"its collector's lateral reach ({-reach_right:+.3f} to {reach_left:+.3f} m) but crossing none "
                    "of its contact elements: the panhead has lost the wire (dewirement; stagger, wind or lateral "
                    "motion beyond the working width)")
        return ContactSearchError(f"{where} has no contact wire over its panhead: it has left the modelled lines")


def _not_finite(pan: int, x_p: float) -> StepError:
    """The error of a panhead whose nodes are not finite: its pantograph has diverged (the line's own check,
    ``stepping.check_not_diverged``, runs every few steps and on the line's DOFs alone)."""
    return StepError(f"pantograph {pan + 1} at {x_p:.2f} m: its panhead's position is not finite (NaN or infinite): "
                     "the run has diverged")
