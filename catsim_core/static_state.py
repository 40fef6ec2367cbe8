"""The static state of the lines against their design: tensions, heights, blow-off and working width.

The design (installation) state is the line as laid out and form-found (:mod:`catsim_core.ocl.layout`):
every wire at its design position and at its nominal tension. The scenario's temperature change and cross
wind act on this installed line, and so does a straight contact wire's straightening load
(:func:`catsim_core.ocl.layout.contact_wire_straightening`; with neither, the static wire is then up to
0.27 mm vertically and 0.54 mm laterally off its design on EN 50318, and 1.2 N below its tension), and the
static solve finds where it settles before any pantograph
touches it (:attr:`catsim_core.model.Model.static`). This module compares the two states, per OCL and wire
(contact wire, messenger, and the auxiliary messenger of a compound catenary; stitch wires are left out):

- **tension**: the horizontal component of each element's axial force, ``H = N |c_xy| / |c|`` with ``c``
  the element's chord in the static state (N), against the installation tension, which the design state
  has exactly (but for a stitched line's messenger, which between the clamps of each stitch wire carries
  its tension less the stitch wire's). Between fixed terminations a temperature change ``dT`` changes it by about
  ``-EA alpha dT`` (a little less: the sag takes up part of the length change); with a balance weight it
  stays.
- **height change**: static minus design height of every node (m, + up), over the line, at the supports
  and at mid-span.
- **lateral displacement** (blow-off): the static displacement of every node along the horizontal left
  normal of its track at its station (m, + left). A taut string of span ``L`` and tension ``T`` under a
  load ``q`` per unit length moves by ``q L^2 / (8 T)`` at mid-span; the wind's ``q`` is
  :func:`catsim_core.ocl.layout.wind_load`'s.
- **working width**: along each pantograph's run, the lateral offset of the contact wire from the
  pantograph's centreline, ``(x - p(s)) . l'(s)``: ``x`` a static wire point, ``s`` its nearest point
  on the pantograph's track, ``p`` the centreline at rail level and ``l'`` the lateral axis of the
  *canted* track frame, the axis the pantograph base turns with (on a canted track a wire at height ``h``
  above the centreline sits ``h sin(phi)`` outside the pantograph's centreline). At every position the
  nearest contact wire of all OCLs counts (in an overlap or at a crossing the panhead collects from the
  one above it; a wire leaving sideways to its anchor is no fault). Where even that one is further off
  than the panhead's ``working_half_width_m`` the panhead may lose the wire (dewire); such stretches are
  :class:`WorkingWidthExcursion` and :func:`warn_static_state` issues a :class:`WorkingWidthWarning`.
  Car-body roll and sway on the suspension are not modelled.
- **measured fit**: on a line form-found to measured geometry (``[line.measured]``), the static contact wire's
  height at every sample against the measured one (:class:`MeasuredFit`): rms and largest difference over the
  line and per span, and the droppers the data did not determine. The form goes through the samples as well
  as a taut wire can; a temperature change or wind then moves the static wire off them.
- **wave speed**: ``sqrt(H / rho_A)`` of each wire at its static tension. The scenario's checks of the
  train speed (refused at or above the contact wire's wave speed, warned above 70 % of it) use the nominal
  tension; when a temperature rise between fixed terminations lowers the tension, :func:`warn_static_state`
  issues the :class:`~catsim_core.scenario.SpeedWarning` with the static figure whenever that is above 70 %
  and above the nominal one, and :meth:`StaticState.check_speed` refuses a speed at or above the static wave
  speed, as the loader refuses one above the nominal (such a run came out with two thirds of it in contact
  loss and 0.43 m of uplift).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from catsim_core.fem.model import DOF_PER_NODE, beam_axial_forces
from catsim_core.model import Model
from catsim_core.ocl.measured import per_span_errors
from catsim_core.ocl.network import track_alignments
from catsim_core.params import InputWarning, parameter_error
from catsim_core.scenario import SPEED_RATIO_WARNING, Scenario, SpeedWarning

__all__ = [
    "MeasuredFit",
    "StaticState",
    "WireState",
    "WorkingWidthCheck",
    "WorkingWidthExcursion",
    "WorkingWidthWarning",
    "evaluate_static_state",
    "warn_static_state",
]

_WIRES = ("contact_wire", "messenger", "auxiliary_wire")


class WorkingWidthWarning(InputWarning):
    """In the static state the contact wire leaves the panhead's working width somewhere along the run."""


@dataclass(frozen=True)
class WireState:
    """One wire of one OCL in the static state, against its design.

    Attributes
    ----------
    line : str
        The OCL's name as in result names (:attr:`catsim_core.scenario.LineParams.key`).
    wire : str
        ``"contact_wire"``, ``"messenger"`` or ``"auxiliary_wire"``.
    track : str
        Name of the track the OCL follows ("" for the default one).
    installation_tension_N : float
        Nominal tension, the horizontal tension of the design state (N).
    mass_per_length_kg_m : float
    station_x_m : ndarray (n_st,)
        Position of every node along the track (m).
    tension_N : ndarray (n_st - 1,)
        Horizontal tension of every element in the static state (N).
    height_change_m : ndarray (n_st,)
        Static minus design height of every node (m).
    lateral_displacement_m : ndarray (n_st,)
        Static displacement of every node along the track's horizontal left normal (m, + left).
    support_station : ndarray (n_sup,) int
        Node index at each support.
    midspan_station : ndarray (n_spans,) int
        Node index nearest to the middle of each span.
    """

    line: str
    wire: str
    track: str
    installation_tension_N: float
    mass_per_length_kg_m: float
    station_x_m: np.ndarray
    tension_N: np.ndarray
    height_change_m: np.ndarray
    lateral_displacement_m: np.ndarray
    support_station: np.ndarray
    midspan_station: np.ndarray

    @property
    def wave_speed_km_h(self) -> float:
        """Transverse wave speed ``sqrt(H / rho_A)`` at the mean static tension (km/h)."""
        return 3.6 * float(np.sqrt(self.tension_N.mean() / self.mass_per_length_kg_m))

    @property
    def installation_wave_speed_km_h(self) -> float:
        """The same at the installation tension (km/h)."""
        return 3.6 * float(np.sqrt(self.installation_tension_N / self.mass_per_length_kg_m))

    def summary(self) -> dict[str, Any]:
        """Figures for ``summary.json``: tension (N), height change and blow-off (m), positions along
        the track (m); lists run over the supports or spans in order."""
        t, dz, dy = self.tension_N, self.height_change_m, self.lateral_displacement_m
        worst = int(np.argmax(np.abs(dy)))
        mean = float(t.mean())
        return {
            "line": self.line,
            "wire": self.wire,
            "track": self.track,
            "installation_tension_N": self.installation_tension_N,
            "static_tension_mean_N": mean,
            "static_tension_min_N": float(t.min()),
            "static_tension_max_N": float(t.max()),
            "tension_change_N": mean - self.installation_tension_N,
            "wave_speed_km_h": self.wave_speed_km_h,
            "height_change_mean_m": float(dz.mean()),
            "height_change_min_m": float(dz.min()),
            "height_change_max_m": float(dz.max()),
            "support_x_m": self.station_x_m[self.support_station].tolist(),
            "height_change_at_supports_m": dz[self.support_station].tolist(),
            "midspan_x_m": self.station_x_m[self.midspan_station].tolist(),
            "height_change_at_midspans_m": dz[self.midspan_station].tolist(),
            "lateral_displacement_max_m": float(dy[worst]),
            "lateral_displacement_max_at_m": float(self.station_x_m[worst]),
            "lateral_displacement_at_midspans_m": dy[self.midspan_station].tolist(),
        }


@dataclass(frozen=True)
class WorkingWidthExcursion:
    """A stretch of a pantograph's run where no contact wire is within the panhead's working width.

    Attributes
    ----------
    pantograph : str
    line : str
        The OCL whose contact wire is nearest at the worst point.
    track : str
        The track the pantograph runs on.
    start_m, end_m : float
        Extent of the stretch along the track (m).
    position_m : float
        The worst point along the track (m).
    lateral_offset_m : float
        The wire's offset from the pantograph's centreline there (m, + left).
    allowed_half_width_m : float
        The panhead's working half width (m).
    """

    pantograph: str
    line: str
    track: str
    start_m: float
    end_m: float
    position_m: float
    lateral_offset_m: float
    allowed_half_width_m: float

    def message(self) -> str:
        track = f" of track {self.track!r}" if self.track else ""
        return (f"{self.pantograph}: in the static state the contact wire of line {self.line!r} is "
                f"{self.lateral_offset_m:+.3f} m from the pantograph's centreline at {self.position_m:.2f} m "
                f"along the track{track}, outside the panhead's working half width "
                f"{self.allowed_half_width_m:.3f} m (outside from {self.start_m:.2f} to {self.end_m:.2f} m)")

    def summary(self) -> dict[str, Any]:
        return {"pantograph": self.pantograph, "line": self.line, "track": self.track, "start_m": self.start_m,
                "end_m": self.end_m, "position_m": self.position_m, "lateral_offset_m": self.lateral_offset_m,
                "allowed_half_width_m": self.allowed_half_width_m}


@dataclass(frozen=True)
class WorkingWidthCheck:
    """The nearest contact wire's offset from one pantograph's centreline along its run.

    Attributes
    ----------
    pantograph : str
    track : str
    allowed_half_width_m : float
        The panhead's working half width (m).
    position_m : ndarray (k,)
        Positions along the track (m): a regular grid of ``solver.element_length_m`` over the run and
        every contact wire node inside it.
    lateral_offset_m : ndarray (k,)
        Offset of the nearest contact wire from the centreline (m, + left); NaN where no wire passes.
    line : ndarray (k,) int
        Index into ``line_names`` of that wire (-1 where none passes).
    line_names : tuple of str
    excursions : tuple of WorkingWidthExcursion
        The stretches where ``|lateral_offset_m| > allowed_half_width_m``, in running order.
    """

    pantograph: str
    track: str
    allowed_half_width_m: float
    position_m: np.ndarray
    lateral_offset_m: np.ndarray
    line: np.ndarray
    line_names: tuple[str, ...]
    excursions: tuple[WorkingWidthExcursion, ...]

    def summary(self) -> dict[str, Any]:
        """The largest offset along the run (m) and where, the allowed half width, the excursions."""
        off = np.where(np.isfinite(self.lateral_offset_m), np.abs(self.lateral_offset_m), -np.inf)
        k = int(np.argmax(off))
        found = bool(np.isfinite(off[k]))
        return {
            "pantograph": self.pantograph,
            "track": self.track,
            "allowed_half_width_m": self.allowed_half_width_m,
            "largest_lateral_offset_m": float(self.lateral_offset_m[k]) if found else None,
            "largest_lateral_offset_at_m": float(self.position_m[k]) if found else None,
            "largest_lateral_offset_line": self.line_names[self.line[k]] if found else None,
            "excursions": [e.summary() for e in self.excursions],
        }


@dataclass(frozen=True)
class MeasuredFit:
    """A measured line's static contact wire against its measurement.

    Attributes
    ----------
    line : str
        The OCL's result name.
    file : str
        The measurement file.
    x_m : ndarray (n,)
        Sample positions along the track (m).
    measured_height_m, static_height_m : ndarray (n,)
        Measured and static contact wire height above rail at the samples (m).
    support_x_m : ndarray (n_sup,)
        The supports' positions along the track (m): span k runs from support k to k + 1.
    undetermined_droppers : tuple of dict
        ``{"dropper", "span", "x_m", "length_m"}`` of every dropper no sample determined (index along the line,
        its span, position along the track, the design length it kept).
    dropper_x_m, dropper_length_change_m : ndarray (n_d,)
        Every dropper's position along the track and its fitted less its design length (m).
    """

    line: str
    file: str
    x_m: np.ndarray
    measured_height_m: np.ndarray
    static_height_m: np.ndarray
    support_x_m: np.ndarray
    undetermined_droppers: tuple[dict[str, Any], ...]
    dropper_x_m: np.ndarray
    dropper_length_change_m: np.ndarray

    def summary(self) -> dict[str, Any]:
        """``static.measured_fit`` of ``summary.json``: static less measured height, rms and largest absolute (mm),
        over the line and per span with samples; the undetermined droppers; the largest dropper length change."""
        error = self.static_height_m - self.measured_height_m
        k = int(np.argmax(np.abs(self.dropper_length_change_m)))
        return {"line": self.line, "file": self.file, "samples": len(self.x_m),
                "rms_mm": float(1e3 * np.sqrt(np.mean(error**2))), "max_mm": float(1e3 * np.max(np.abs(error))),
                "per_span": per_span_errors(self.x_m, error, self.support_x_m),
                "undetermined_droppers": list(self.undetermined_droppers),
                "largest_dropper_length_change_mm": float(1e3 * self.dropper_length_change_m[k]),
                "largest_dropper_length_change_at_m": float(self.dropper_x_m[k])}


@dataclass(frozen=True)
class StaticState:
    """Every wire's static state, the working-width check of every pantograph and the train speed (km/h);
    the measured lines' fits."""

    wires: tuple[WireState, ...]
    working_width: tuple[WorkingWidthCheck, ...]
    speed_km_h: float
    measured: tuple[MeasuredFit, ...] = ()

    def warnings(self) -> list[tuple[type[Warning], str]]:
        """Category and message of each warning (see module docstring): a :class:`WorkingWidthWarning`
        per pantograph whose run has excursions, naming the worst one; a
        :class:`~catsim_core.scenario.SpeedWarning` per contact wire whose static tension, unlike its
        nominal one, puts the train above 70 % of its wave speed."""
        out: list[tuple[type[Warning], str]] = []
        for check in self.working_width:
            if check.excursions:
                worst = max(check.excursions, key=lambda e: abs(e.lateral_offset_m))
                more = len(check.excursions) - 1
                out.append((WorkingWidthWarning, worst.message() + (
                    f"; {more} more stretch{'es' if more > 1 else ''} outside" if more else "")))
        for w in self.wires:
            nominal, static = w.installation_wave_speed_km_h, w.wave_speed_km_h
            # above 70 %: the loader warned of the nominal ratio already, this one when the static ratio is a
            # percentage point or more above it (a sag's few newtons less do not repeat the loader's warning)
            ratio, before = self.speed_km_h / static, self.speed_km_h / nominal
            if w.wire == "contact_wire" and SPEED_RATIO_WARNING < ratio < 1.0 \
                    and (before <= SPEED_RATIO_WARNING or ratio >= before + 0.01):
                out.append((SpeedWarning, (
                    f"operation.speed_km_h = {self.speed_km_h:g} km/h is {100 * ratio:.0f} % of "
                    f"the wave speed of the contact wire of line {w.line!r} at its static tension "
                    f"({w.tension_N.mean():.0f} N against {w.installation_tension_N:.0f} N installed; "
                    f"{static:.0f} km/h); contact quality degrades sharply above "
                    f"{100 * SPEED_RATIO_WARNING:.0f} %")))
        return out

    def check_speed(self) -> None:
        """Refuse a train at or above a contact wire's wave speed at its static tension (see module docstring).

        Raises
        ------
        ParameterError
            Naming ``operation.speed_km_h``, the static and installed tensions and the static wave speed.
        """
        for w in self.wires:
            if w.wire == "contact_wire" and self.speed_km_h > 0.0 and self.speed_km_h >= w.wave_speed_km_h:
                # the loader refuses a speed above the nominal wave speed: here the static tension is lower
                dropped = w.tension_N.mean() < 0.99 * w.installation_tension_N
                why = (": a temperature rise between fixed terminations, environment.temperature_change_K, takes "
                       "tension away" if dropped else "")
                raise parameter_error(
                    "operation.speed_km_h", self.speed_km_h, "km/h",
                    f"below the wave speed of the contact wire of line {w.line!r} at its static tension, "
                    f"{w.wave_speed_km_h:.0f} km/h ({w.tension_N.mean():.0f} N against "
                    f"{w.installation_tension_N:.0f} N installed{why}); the line cannot carry a pantograph "
                    "faster than its waves")

    def summary(self) -> dict[str, Any]:
        """The static state's figures; ``measured_fit`` is the first measured line's fit (the main line's, if
        it is measured), ``measured_fits`` every measured line's when there are several."""
        out: dict[str, Any] = {"wires": [w.summary() for w in self.wires],
                               "working_width": [c.summary() for c in self.working_width]}
        if self.measured:
            out["measured_fit"] = self.measured[0].summary()
        if len(self.measured) > 1:
            out["measured_fits"] = [m.summary() for m in self.measured]
        return out


def evaluate_static_state(scenario: Scenario, model: Model) -> StaticState:
    """Compare the model's static state with its design (see module docstring).

    Parameters
    ----------
    scenario : Scenario
        The scenario the model was built from (the design).
    model : Model
        A built model; its static solution includes temperature change, wind and a straight contact wire's
        straightening load.

    Returns
    -------
    StaticState
    """
    sc = scenario
    st = model.network.structure
    aligns = track_alignments(sc)
    u = model.static.u.reshape(-1, DOF_PER_NODE)[:, :3]
    xyz = st.positions_m + u
    chords = xyz[st.beams.nodes[:, 1]] - xyz[st.beams.nodes[:, 0]]
    horizontal = beam_axial_forces(st, model.static.u) * np.hypot(chords[:, 0], chords[:, 1]) / np.linalg.norm(
        chords, axis=1)
    wires = []
    for params, name, ocl in zip(sc.ocls, model.line_names, model.network.lines):
        x = ocl.station_x_m
        lateral = aligns[params.track].frame(x, cant=False)[:, :, 1]
        s_sup = x[ocl.support_station]
        mid = np.abs(x[None, :] - (0.5 * (s_sup[:-1] + s_sup[1:]))[:, None]).argmin(axis=1)
        for wire, nodes, beams in zip(_WIRES, (ocl.contact_nodes, ocl.messenger_nodes, ocl.auxiliary_nodes),
                                      (ocl.contact_beams, ocl.messenger_beams, ocl.auxiliary_beams)):
            if len(nodes) == 0:
                continue
            wp = getattr(params, wire)
            wires.append(WireState(
                line=name, wire=wire, track=params.track, installation_tension_N=wp.tension_N,
                mass_per_length_kg_m=wp.resolved().mass_per_length_kg_m, station_x_m=x,
                tension_N=horizontal[beams], height_change_m=u[nodes, 2],
                lateral_displacement_m=np.einsum("ij,ij->i", u[nodes], lateral),
                support_station=ocl.support_station, midspan_station=mid))
    return StaticState(tuple(wires), _working_width(sc, model, xyz), sc.operation.speed_km_h,
                       _measured_fits(model, aligns, xyz, [p.track for p in sc.ocls]))


def _measured_fits(model: Model, aligns: dict[str, Any], xyz: np.ndarray, tracks: list[str]) -> tuple[MeasuredFit, ...]:
    """The fit of every measured OCL's static contact wire (``xyz`` the static node positions, m)."""
    out = []
    for name, track, ocl in zip(model.line_names, tracks, model.network.lines):
        fit = ocl.measured
        if fit is None:
            continue
        g = fit.geometry
        rail = np.atleast_2d(aligns[track].point(g.x_m))[:, 2]
        static = np.interp(g.x_m, ocl.station_x_m, xyz[ocl.contact_nodes, 2]) - rail
        x_d = ocl.station_x_m[ocl.dropper_station]
        span = np.searchsorted(ocl.station_x_m[ocl.support_station], x_d, side="right") - 1
        loose = tuple({"dropper": int(k), "span": int(span[k]), "x_m": float(x_d[k]),
                       "length_m": float(ocl.dropper_length_m[k])} for k in fit.undetermined_droppers)
        out.append(MeasuredFit(name, g.file, g.x_m, g.contact_wire_height_m, static,
                               ocl.station_x_m[ocl.support_station], loose, x_d,
                               ocl.dropper_length_m[:len(fit.design_dropper_length_m)] - fit.design_dropper_length_m))
    return tuple(out)


def _working_width(sc: Scenario, model: Model, xyz: np.ndarray) -> tuple[WorkingWidthCheck, ...]:
    """The working-width check of every pantograph (see module docstring); ``xyz`` the static node
    positions (m), (n_nodes, 3)."""
    track, op = model.track, sc.operation
    track_name = op.track or sc.main_line.track
    # every contact wire node on the pantograph's track: plan position s and offset in the canted frame
    wire_s, wire_off = [], []
    for ocl in model.network.lines:
        q = xyz[ocl.contact_nodes]
        s, _ = track.project(q[:, :2])
        frames, r = track.frame(s), q - track.point(s)
        offset = np.einsum("ij,ij->i", r, frames[:, :, 1])
        # a node beyond an end of the track projects onto that end, off the normal plane: it does not pass
        tangent = frames[:, :2, 0] / np.linalg.norm(frames[:, :2, 0], axis=1, keepdims=True)
        inside = np.abs(np.einsum("ij,ij->i", r[:, :2], tangent)) < 1e-6
        order = np.argsort(s[inside])
        wire_s.append(s[inside][order])
        wire_off.append(offset[inside][order])
    all_s = np.concatenate(wire_s)
    h = sc.solver.element_length_m
    checks = []
    for p, pan in zip(sc.pantographs, model.pantographs):
        a, b = op.start_m - p.offset_m, op.end_m - p.offset_m
        grid = np.unique(np.concatenate([np.linspace(a, b, int(np.ceil((b - a) / h)) + 1),
                                         all_s[(all_s > a) & (all_s < b)]]))
        off = np.stack([np.interp(grid, s, o, left=np.nan, right=np.nan) if len(s) > 1 else np.full(len(grid), np.nan)
                        for s, o in zip(wire_s, wire_off)])
        dist = np.where(np.isfinite(off), np.abs(off), np.inf)
        nearest = dist.argmin(axis=0)
        passes = np.isfinite(dist.min(axis=0))
        best = np.where(passes, off[nearest, np.arange(len(grid))], np.nan)
        line = np.where(passes, nearest, -1)
        half = pan.working_half_width_m
        out = passes & (np.abs(np.nan_to_num(best)) > half)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], out.astype(np.int8), [0]])))
        excursions = []
        for i, j in zip(edges[::2], edges[1::2]):
            k = i + int(np.argmax(np.abs(best[i:j])))
            excursions.append(WorkingWidthExcursion(
                pantograph=p.name, line=model.line_names[line[k]], track=track_name,
                start_m=float(grid[i]), end_m=float(grid[j - 1]), position_m=float(grid[k]),
                lateral_offset_m=float(best[k]), allowed_half_width_m=half))
        checks.append(WorkingWidthCheck(p.name, track_name, half, grid, best, line,
                                        model.line_names, tuple(excursions)))
    return tuple(checks)


def warn_static_state(state: StaticState) -> None:
    """Issue each of :meth:`StaticState.warnings`.

    Parameters
    ----------
    state : StaticState
    """
    for category, message in state.warnings():
        warnings.warn(message, category, stacklevel=2)
