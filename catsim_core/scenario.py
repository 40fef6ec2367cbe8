"""Scenario parameters: one TOML file describing line, pantographs, operation, environment, solver, output.

Every table maps onto a frozen dataclass below; :func:`load_scenario` rejects unknown keys and
out-of-range values with a message naming the key, the value, the unit and what is allowed
(see :mod:`catsim_core.params`). Units are in the field names; values are SI except ``speed_km_h``,
which is converted once, in :attr:`OperationParams.speed_m_s`.

Shipped scenarios live in ``catsim_core/scenarios/``; :func:`bundled_scenario` finds them by name.

A scenario may start from another one: a top-level ``base = "en50318_2002"`` (a shipped scenario's name)
or ``base = "other.toml"`` (a file, relative to the one that names it) loads that scenario's tables first
and lays this file's over them (:func:`catsim_core.params.merge_tables`: tables merge key by key, arrays
and other values replace). A base may have a base of its own.
"""

from __future__ import annotations

import copy
import itertools
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

from catsim_core import wires
from catsim_core.accelerators import compiled_available
from catsim_core.alignment import TrackParams
from catsim_core.params import (
    InputWarning,
    ParameterError,
    apply_overrides,
    apply_values,
    load_dataclass,
    load_toml,
    merge_tables,
    param,
    parameter_error,
    shipped_toml,
)
from catsim_core.wear import WearParams, WornWireParams, check_traffic_pantographs, read_worn_wire_file

__all__ = [
    "SPEED_RATIO_WARNING",
    "AuxiliarySupportParams",
    "AuxiliaryWireParams",
    "ContactWireMassParams",
    "CrossingParams",
    "DropperParams",
    "EnvironmentParams",
    "HangerParams",
    "LineParams",
    "MeasuredParams",
    "MeshWarning",
    "MidpointAnchorParams",
    "OperationParams",
    "OutputParams",
    "PantographParams",
    "Scenario",
    "SolverParams",
    "SpeedWarning",
    "StitchWireParams",
    "SupportParams",
    "WireParams",
    "bundled_scenario",
    "load_scenario",
    "load_scenario_table",
    "scenario_path",
    "scenario_table",
]


#: Fraction of the contact wire's wave speed above which a train speed is warned about.
SPEED_RATIO_WARNING = 0.7


class MeshWarning(InputWarning):
    """The mesh and step resolve the passage poorly: the element-passing frequency lies inside the band the
    statistics evaluate, or the pantograph runs past more than two elements in one step."""


class SpeedWarning(InputWarning):
    """The train speed is a large fraction of the contact wire's wave speed."""


MIN_PASSAGE_STEPS = 15
"""Fewest steps of a passage: with its first sample, 16 samples, one more than the 15 by which the statistics'
fourth-order zero-phase Butterworth filter pads the record (:func:`catsim_core.statistics.lowpass_zero_phase`)."""


@dataclass(frozen=True, kw_only=True)
class WireParams:
    """A wire of the line: catalogue type, tension and optional overrides of catalogue values."""

    type: str = param(doc="wire type from the catalogue (catsim_core.wires)")
    tension_N: float = param(unit="N", min=0.0, min_exclusive=True, doc="nominal tension")
    mass_per_length_kg_m: float | None = param(None, unit="kg/m", min=0.0, min_exclusive=True,
                                               doc="override of the catalogue linear mass")
    ea_N: float | None = param(None, unit="N", min=0.0, min_exclusive=True, doc="override of EA")
    ei_Nm2: float | None = param(None, unit="N m^2", min=0.0, min_exclusive=True, doc="override of EI")

    def check(self) -> None:
        if self.type not in wires.CATALOGUE:
            raise parameter_error("type", self.type, "", "one of " + ", ".join(sorted(wires.CATALOGUE)),
                                  doc="wire type")

    def resolved(self) -> wires.WireType:
        """Catalogue entry with this wire's overrides applied."""
        w = wires.wire_type(self.type)
        changes: dict[str, Any] = {}
        for key in ("mass_per_length_kg_m", "ea_N", "ei_Nm2"):
            value = getattr(self, key)
            if value is not None:
                changes[key] = value
        if not changes:
            return w
        from dataclasses import replace

        return replace(w, **changes, provenance=w.provenance + f"; overridden by scenario: {changes}")


@dataclass(frozen=True, kw_only=True)
class DropperParams:
    """Droppers and their clamps (the paper's three springs between dropper top and messenger)."""

    type: str = param("EN50318-dropper", doc="dropper wire type from the catalogue")
    positions_m: tuple[float, ...] = param(unit="m", doc="dropper positions measured from the span's first support")
    clamp_stiffness_N_m: float = param(1.0e5, unit="N/m", min=0.0, min_exclusive=True,
                                       doc="vertical clamp spring while the dropper pulls (0 when slack)")
    clamp_lateral_stiffness_N_m: float = param(1.0e7, unit="N/m", min=0.0, min_exclusive=True,
                                               doc="running and lateral clamp springs ('large')")
    messenger_clamp_mass_kg: float = param(0.0, unit="kg", min=0.0,
                                           doc="clamp mass at the upper end (on the messenger, or the stitch wire "
                                               "the dropper hangs from)")
    contact_clamp_mass_kg: float = param(0.0, unit="kg", min=0.0,
                                         doc="clamp mass at the lower end (on the contact wire; on the auxiliary "
                                             "messenger of a compound catenary)")

    def check(self) -> None:
        if self.type not in wires.CATALOGUE:
            raise parameter_error("type", self.type, "", "one of " + ", ".join(sorted(wires.CATALOGUE)))
        _check_positions(self.positions_m, "dropper")


@dataclass(frozen=True, kw_only=True)
class SupportParams:
    """A support: messenger support bracket or steady arm (registration), as springs and a mass."""

    vertical_stiffness_N_m: float = param(unit="N/m", min=0.0, min_exclusive=True, doc="vertical stiffness")
    lateral_stiffness_N_m: float = param(1.0e6, unit="N/m", min=0.0, doc="lateral stiffness")
    running_stiffness_N_m: float = param(0.0, unit="N/m", min=0.0, doc="stiffness along the track")
    mass_kg: float = param(0.0, unit="kg", min=0.0, doc="mass lumped at the supported wire node")


@dataclass(frozen=True, kw_only=True)
class MidpointAnchorParams:
    """The mid-point anchor of a tension length compensated at both ends.

    Balance weights at both ends keep the tensions constant and leave the wires free to move along the track
    as the temperature changes; the anchor ropes at one support in the middle hold them there, so the line
    does not wander along the track and expands from the middle both ways. Modelled as a running (X) spring
    to the ground on the contact wire's and the messenger's support node at that support.
    """

    support: int = param(unit="-", min=1, doc="index of the anchored support (0: the first), an interior one")
    running_stiffness_N_m: float = param(1.0e6, unit="N/m", min=0.0, min_exclusive=True,
                                         doc="stiffness of the anchor along the track, per wire")


@dataclass(frozen=True, kw_only=True)
class MeasuredParams:
    """The line as a recording car measured it: a CSV file of contact wire heights and staggers along the track.

    The file (:func:`catsim_core.ocl.measured.read_measured_geometry` describes its format) gives at positions
    ``x_m`` along the track the contact wire height above rail and its stagger, and may give the messenger
    height. Form-finding then puts the contact wire through these points (:mod:`catsim_core.ocl.measured`):
    the heights at the supports and droppers, and with them the dropper lengths, are fitted to the samples,
    the staggers at the supports to the measured staggers. The measurement is taken as the line at its
    installation temperature without wind.
    """

    file: str = param(doc="CSV file of the measurement, relative to the scenario file that names it")
    max_distance_m: float = param(2.0, unit="m", min=0.0, min_exclusive=True, max=10.0,
                                  doc="a dropper or support with no sample within this distance along the track "
                                      "is not determined by the data: it keeps its design length (height)")
    height_tolerance_m: float = param(0.01, unit="m", min=0.0, min_exclusive=True, max=0.5,
                                      doc="measured heights further than this from the fitted wire are warned about "
                                          "(a height the droppers cannot give)")
    stagger_limit_m: float = param(0.4, unit="m", min=0.0, min_exclusive=True, max=3.0,
                                   doc="measured staggers beyond this are warned about")


@dataclass(frozen=True, kw_only=True)
class ContactWireMassParams:
    """A concentrated mass on the contact wire (a heavy clamp, a connector, a section insulator's weight)."""

    x_m: float = param(unit="m", min=0.0, doc="position along the track (the line's track)")
    mass_kg: float = param(unit="kg", min=0.0, min_exclusive=True, max=200.0, doc="mass")


def _check_positions(positions_m: tuple[float, ...], what: str) -> None:
    """At least one position, strictly increasing (droppers, hangers)."""
    if len(positions_m) == 0:
        raise parameter_error("positions_m", list(positions_m), "m", f"at least one {what} per span")
    if any(b <= a for a, b in itertools.pairwise(positions_m)):
        raise parameter_error("positions_m", list(positions_m), "m", "strictly increasing positions")


@dataclass(frozen=True, kw_only=True)
class StitchWireParams(WireParams):
    """A stitch wire (Y-stitch) at every interior support of a stitched catenary.

    A tensioned wire under the messenger, clamped to it ``length_m / 2`` before and ``length_m / 2`` after
    the support and free in between (the cantilever holds the messenger only); the droppers between its two
    clamps hang from it instead of the messenger. Its tension pulls the two clamps towards each other, so
    between them the messenger carries its own tension less the stitch wire's. The end supports of the
    modelled line have none (there the line is cut or anchored).
    """

    length_m: float = param(unit="m", min=0.0, min_exclusive=True,
                            doc="length along the track between the two clamps on the messenger, centred on "
                                "the support")
    clamp_mass_kg: float = param(0.0, unit="kg", min=0.0, doc="mass of each of the two clamps on the messenger")


@dataclass(frozen=True, kw_only=True)
class HangerParams:
    """The hangers of a compound catenary: short droppers from the auxiliary messenger to the contact wire,
    each with the paper's three clamp springs at its top (slack when it stops pulling)."""

    type: str = param(doc="hanger wire type from the catalogue")
    positions_m: tuple[float, ...] = param(unit="m", doc="hanger positions measured from the span's first support")
    clamp_stiffness_N_m: float = param(1.0e5, unit="N/m", min=0.0, min_exclusive=True,
                                       doc="vertical clamp spring while the hanger pulls (0 when slack)")
    clamp_lateral_stiffness_N_m: float = param(1.0e7, unit="N/m", min=0.0, min_exclusive=True,
                                               doc="running and lateral clamp springs ('large')")
    auxiliary_clamp_mass_kg: float = param(0.0, unit="kg", min=0.0, doc="clamp mass on the auxiliary messenger")
    contact_clamp_mass_kg: float = param(0.0, unit="kg", min=0.0, doc="clamp mass on the contact wire")

    def check(self) -> None:
        if self.type not in wires.CATALOGUE:
            raise parameter_error("type", self.type, "", "one of " + ", ".join(sorted(wires.CATALOGUE)))
        _check_positions(self.positions_m, "hanger")


@dataclass(frozen=True, kw_only=True)
class AuxiliarySupportParams(SupportParams):
    """The auxiliary messenger's fitting at a support: registered sideways like the contact wire, and either
    resting on a bracket (``vertical_stiffness_N_m > 0``) or free vertically (0: across the support it
    hangs from its nearest droppers, which hold it as a stitch wire holds its droppers)."""

    vertical_stiffness_N_m: float = param(unit="N/m", min=0.0,
                                          doc="vertical stiffness; 0: free vertically at the interior supports")


@dataclass(frozen=True, kw_only=True)
class AuxiliaryWireParams(WireParams):
    """The auxiliary messenger of a compound catenary, between the messenger and the contact wire.

    The droppers (``[line.dropper]``) hang it from the messenger; the hangers hang the contact wire from it.
    At every support its fitting registers it in the contact wire's vertical plane (its stagger),
    ``height_m`` above the contact wire, and holds it vertically unless its vertical stiffness is 0 (the
    line's ends hold it always). Its design height at the droppers and where it is held is the contact
    wire's design line plus ``height_m``; between them it hangs under its weight and the hangers' pull.
    """

    height_m: float = param(unit="m", min=0.02, max=1.0,
                            doc="design height above the contact wire's design line, at the supports and droppers")
    hanger: HangerParams = param(doc="hangers from the auxiliary messenger to the contact wire")
    support: AuxiliarySupportParams = param(doc="fitting of the auxiliary messenger at each support")


@dataclass(frozen=True, kw_only=True)
class LineParams:
    """An overhead contact line (OCL): a simple, stitched or compound catenary along a track.

    A simple catenary has a messenger, droppers and a contact wire; ``stitch_wire`` adds a stitch wire at
    every interior support (the droppers near the support hang from it), ``auxiliary_wire`` an auxiliary
    messenger between messenger and contact wire (the droppers then hang it from the messenger, and hangers
    the contact wire from it).

    Supports stand every ``span_length_m`` along the track from ``start_m``. The contact wire is registered
    at each support at a lateral offset from the track centre line (the stagger, alternating +/- by
    default, or one value per support in ``stagger_at_supports_m``) and runs in straight chords between
    registration points in plan, so on a curve its offset from the track varies by the chord's versine.
    Heights are above rail level at the support, vertical.
    """

    name: str = param("line", doc="name of the line")
    track: str = param("", doc="name of the [[tracks]] entry the line follows; empty: the first track "
                               "(a straight track along X when there are none)")
    start_m: float = param(0.0, unit="m", min=0.0, doc="position of the first support along the track")
    stagger_at_supports_m: tuple[float, ...] = param((), unit="m",
                                                     doc="contact wire offset from the track centre at each "
                                                         "support (+ left); empty: +/- stagger_m alternating")
    height_at_supports_m: tuple[float, ...] = param((), unit="m",
                                                    doc="contact wire height above rail at each support; "
                                                        "empty: contact_wire_height_m everywhere")
    n_spans: int = param(unit="-", min=1, max=200, doc="number of spans")
    span_length_m: float = param(unit="m", min=5.0, max=150.0, doc="span length")
    contact_wire_height_m: float = param(unit="m", min=3.0, max=8.0, doc="contact wire height at the supports above rail level")
    system_height_m: float = param(unit="m", min=0.2, max=4.0, doc="system height (encumbrance) at the supports")
    stagger_m: float = param(0.0, unit="m", min=0.0, max=0.5, doc="contact wire stagger, alternating +/- at supports")
    messenger_stagger_m: float | None = param(None, unit="m", min=0.0, max=0.5,
                                              doc="messenger stagger; default: the contact wire's (vertical droppers)")
    presag_m: float = param(0.0, unit="m", min=0.0, max=0.5, doc="contact wire pre-sag at mid-span (parabolic)")
    contact_wire: WireParams = param(doc="contact wire")
    messenger: WireParams = param(doc="messenger wire")
    dropper: DropperParams = param(doc="droppers (from the messenger, or the stitch wire, to the contact wire; "
                                       "to the auxiliary messenger of a compound catenary)")
    stitch_wire: StitchWireParams | None = param(None, doc="stitch wire at every interior support; none: no "
                                                           "stitch wires")
    auxiliary_wire: AuxiliaryWireParams | None = param(None, doc="auxiliary messenger of a compound catenary; "
                                                                 "none: a simple catenary")
    steady_arm: SupportParams = param(doc="steady arm at each contact wire support")
    messenger_support: SupportParams = param(doc="messenger support at each support")
    midpoint_anchor: MidpointAnchorParams | None = param(None, doc="mid-point anchor (needed when both ends "
                                                                   "are compensated); none: no anchor")
    measured: MeasuredParams | None = param(None, doc="the measured geometry the line is form-found to; none: "
                                                      "the design heights and staggers")
    contact_wire_masses: tuple[ContactWireMassParams, ...] = param((), doc="concentrated masses on the contact "
                                                                           "wire (clamps); none: none")
    worn_wire: WornWireParams | None = param(None, doc="residual height of a worn contact wire along the line "
                                                       "(catsim wear's wear.csv); none: a new wire")
    contact_wire_rest_shape: Literal["straight", "installed"] = param(
        "straight", doc="the contact wire's shape free of bending: straight, as it comes off the drum (the static "
                        "state rounds its corners at steady arms and droppers over sqrt(EI / T)), or the "
                        "installed polyline, corners included")
    termination_start: Literal["fixed", "compensated"] = param("fixed", doc="termination at the first support")
    termination_end: Literal["fixed", "compensated"] = param("fixed", doc="termination at the last support")
    damping_ratio: float = param(0.0, unit="-", min=0.0, max=0.2, doc="structural (Rayleigh) damping ratio")
    damping_frequencies_Hz: tuple[float, ...] = param((1.0, 20.0), unit="Hz",
                                                      doc="two frequencies at which the Rayleigh damping ratio is met")

    @property
    def length_m(self) -> float:
        return self.n_spans * self.span_length_m

    @property
    def key(self) -> str:
        """The name as used in result and variable names: runs of other characters than letters, digits and
        '_' become '_', and a name starting with a digit gets ``ocl_`` before it (as the FMU's variable names),
        so that every key makes a channel name (``results._NAME_PATTERN``). The FMU's variable names use the same
        rule (``fmu_src/catsim_catenary_pantograph_fmu.line_identifier``)."""
        key = re.sub(r"[^A-Za-z0-9_]+", "_", self.name).strip("_") or "line"
        return "ocl_" + key if key[0].isdigit() else key

    def check(self) -> None:
        self._check_per_support()
        pos = self.dropper.positions_m
        if pos[0] <= 0.0 or pos[-1] >= self.span_length_m:
            bad = pos[0] if pos[0] <= 0.0 else pos[-1]
            raise parameter_error("dropper.positions_m", bad, "m",
                                  f"inside the span, 0 < x < span_length_m = {self.span_length_m} m",
                                  doc="dropper outside its span")
        self._check_anchoring()
        f = self.damping_frequencies_Hz
        if len(f) != 2 or not (0.0 < f[0] < f[1]):
            raise parameter_error("damping_frequencies_Hz", list(f), "Hz", "two frequencies 0 < f1 < f2")
        if self.presag_m >= self.system_height_m / 2:
            raise parameter_error("presag_m", self.presag_m, "m", f"< system_height_m / 2 = {self.system_height_m / 2}")
        self._check_stitch_wire(self.stitch_wire)
        self._check_auxiliary_wire(self.auxiliary_wire)
        self._check_masses()
        self._check_measured()
        self._check_worn_wire(self.worn_wire)

    def _check_masses(self) -> None:
        """Every concentrated mass on the line."""
        end = self.start_m + self.length_m
        for k, m in enumerate(self.contact_wire_masses):
            if not self.start_m <= m.x_m <= end:
                raise parameter_error(f"contact_wire_masses[{k}].x_m", m.x_m, "m",
                                      f"on the line, {self.start_m:g} .. {end:g} m along the track")

    def _check_measured(self) -> None:
        """A measured line is a simple or stitched catenary, and its file is readable, complete and on the line."""
        if self.measured is None:
            return
        if self.auxiliary_wire is not None:
            raise parameter_error("measured", {"file": self.measured.file}, "", "no [line.measured] on a compound "
                                  "catenary (with auxiliary_wire): its fit to measured heights is not modelled")
        from catsim_core.ocl.measured import check_on_line, read_measured_geometry

        try:
            check_on_line(read_measured_geometry(self.measured.file), self)
        except ParameterError as err:
            raise ParameterError(f"measured.file = {self.measured.file!r}: {err}", key="measured.file",
                                 value=self.measured.file) from None

    def _check_worn_wire(self, ww: WornWireParams | None) -> None:
        """A residual height no larger than the new wire's (its catalogue diameter, see catsim_core.wear)."""
        if ww is None:
            return
        kind = self.contact_wire.resolved()
        new_mm = 1e3 * kind.diameter_m
        k = max(range(len(ww.residual_height_mm)), key=ww.residual_height_mm.__getitem__)
        if ww.residual_height_mm[k] > new_mm * (1 + 1e-9):
            raise parameter_error(f"worn_wire.residual_height_mm[{k}]", ww.residual_height_mm[k], "mm",
                                  f"<= the new wire's height, the diameter of {self.contact_wire.type} = {new_mm:g} mm")
        # the flat's area may not reach the nominal section (the grooves make that less than the round disc's):
        # beyond it the worn element would keep no mass and no EA, and the run failed with an unrelated message
        import numpy as np  # here, not at the top: the loader's verdict on other input comes without numpy

        from catsim_core.wear import segment_depth_m

        lowest_mm = new_mm - 1e3 * float(segment_depth_m(np.array([kind.nominal_area_m2]), kind.diameter_m)[0])
        k = min(range(len(ww.residual_height_mm)), key=ww.residual_height_mm.__getitem__)
        if ww.residual_height_mm[k] <= lowest_mm:
            raise parameter_error(f"worn_wire.residual_height_mm[{k}]", ww.residual_height_mm[k], "mm",
                                  f"> {lowest_mm:.3f} mm, where the flat's area reaches the nominal section of "
                                  f"{self.contact_wire.type} ({1e6 * kind.nominal_area_m2:g} mm^2): the wire is "
                                  "worn through")

    def _check_anchoring(self) -> None:
        """A line compensated at both ends has a mid-point anchor, at an interior support."""
        both = self.termination_start == "compensated" and self.termination_end == "compensated"
        if both and self.midpoint_anchor is None:
            raise parameter_error("termination_end", "compensated", "",
                                  "'fixed' at one end at least, or a [line.midpoint_anchor] (a line compensated at "
                                  "both ends would be free to move along the track)")
        if self.midpoint_anchor is not None and not 1 <= self.midpoint_anchor.support <= self.n_spans - 1:
            raise parameter_error("midpoint_anchor.support", self.midpoint_anchor.support, "",
                                  f"an interior support, 1 .. n_spans - 1 = {self.n_spans - 1}")

    def _check_per_support(self) -> None:
        """The per-support lists: one value per support, staggers and heights in range."""
        for key in ("stagger_at_supports_m", "height_at_supports_m"):
            values = getattr(self, key)
            if values and len(values) != self.n_spans + 1:
                raise parameter_error(key, list(values), "m", f"one value per support: n_spans + 1 = "
                                      f"{self.n_spans + 1} values")
        for k, y in enumerate(self.stagger_at_supports_m):
            if abs(y) > 3.0:
                raise parameter_error(f"stagger_at_supports_m[{k}]", y, "m", "-3 .. 3 (out-of-running anchors "
                                      "included)")
        for k, h in enumerate(self.height_at_supports_m):
            if not 3.0 <= h <= 8.0:
                raise parameter_error(f"height_at_supports_m[{k}]", h, "m", "3 .. 8")

    def _check_stitch_wire(self, sw: StitchWireParams | None) -> None:
        """A stitch wire holds the first and the last dropper of a span, its clamps off the droppers, and less
        tension than the messenger (which carries the difference between the clamps)."""
        if sw is None:
            return
        half, span, pos = sw.length_m / 2, self.span_length_m, self.dropper.positions_m
        if self.auxiliary_wire is not None:
            raise parameter_error("stitch_wire", {"type": sw.type}, "", "no stitch wire on a compound catenary (with "
                                  "auxiliary_wire): a stitched compound catenary is not modelled")
        if self.n_spans < 2:
            raise parameter_error("n_spans", self.n_spans, "", ">= 2 with a stitch wire (stitch wires are at the "
                                  "interior supports)")
        if not max(pos[0], span - pos[-1]) < half < span / 2:
            raise parameter_error("stitch_wire.length_m", sw.length_m, "m",
                                  f"between 2 x the first dropper's distance from a support "
                                  f"({2 * max(pos[0], span - pos[-1]):g} m: the stitch wire holds the droppers "
                                  f"nearest each support) and span_length_m = {span:g} m")
        if any(abs(x - half) < 1e-6 or abs(x - (span - half)) < 1e-6 for x in pos):
            raise parameter_error("stitch_wire.length_m", sw.length_m, "m",
                                  "a length whose clamps (length_m / 2 from the support) are off every dropper "
                                  f"position ({list(pos)} m)")
        if sw.tension_N >= self.messenger.tension_N:
            raise parameter_error("stitch_wire.tension_N", sw.tension_N, "N",
                                  f"< messenger.tension_N = {self.messenger.tension_N:g} N (between the stitch "
                                  "wire's clamps the messenger carries the difference)")

    def _check_auxiliary_wire(self, aw: AuxiliaryWireParams | None) -> None:
        """The hangers inside the span and the auxiliary messenger below the messenger."""
        if aw is None:
            return
        pos = aw.hanger.positions_m
        if pos[0] <= 0.0 or pos[-1] >= self.span_length_m:
            raise parameter_error("auxiliary_wire.hanger.positions_m", pos[0] if pos[0] <= 0.0 else pos[-1], "m",
                                  f"inside the span, 0 < x < span_length_m = {self.span_length_m} m",
                                  doc="hanger outside its span")
        if aw.height_m >= self.system_height_m / 2:
            raise parameter_error("auxiliary_wire.height_m", aw.height_m, "m",
                                  f"< system_height_m / 2 = {self.system_height_m / 2:g} m (room for the droppers "
                                  "above it)")


@dataclass(frozen=True, kw_only=True)
class CrossingParams:
    """A crossing clamp: where two OCLs' contact wires cross in plan, a spring joins them (paper, 4.2)."""

    line_a: str = param(doc="name of the first OCL")
    line_b: str = param(doc="name of the second OCL")
    near_m: float | None = param(None, unit="m", doc="approximate position of the crossing along line_a's "
                                                      "track; empty: the first crossing")
    stiffness_N_m: tuple[float, ...] = param((1.0e6, 1.0e6, 1.0e6), unit="N/m",
                                             doc="clamp spring along X, Y, Z [estimate: a rigid fitting]")

    def check(self) -> None:
        if len(self.stiffness_N_m) != 3 or min(self.stiffness_N_m) <= 0.0:
            raise parameter_error("stiffness_N_m", list(self.stiffness_N_m), "N/m", "three values > 0")


@dataclass(frozen=True, kw_only=True)
class PantographParams:
    """A lumped-mass pantograph: a chain of masses, head first, the last one on the base springs.

    Mass i (0 = panhead) is joined to mass i+1 by stiffness[i] and damping[i]; the last mass is joined
    to the base (roof) by the last stiffness and damping. The static uplift and the aerodynamic lift act
    on the last mass (the frame), as in the EN 50318 model.
    """

    name: str = param("pantograph", doc="name")
    offset_m: float = param(0.0, unit="m", min=0.0, doc="distance behind the leading pantograph")
    model: Literal["lumped", "frame3d"] = param("lumped", doc="lumped-mass chain, or the 3D beam-element "
                                                             "pantograph with horns and stoppers")
    frame3d: str = param("", doc="3D pantograph parameter set: a bundled name (single_arm_conventional, "
                                 "shinkansen) or a TOML file; for model = 'frame3d'")
    masses_kg: tuple[float, ...] = param((), unit="kg", doc="masses, panhead first (lumped model)")
    stiffnesses_N_m: tuple[float, ...] = param((), unit="N/m",
                                               doc="stiffnesses, head suspension first, base last (lumped model)")
    dampings_Ns_m: tuple[float, ...] = param((), unit="N s/m", doc="dampings, same order as the stiffnesses")
    static_uplift_N: float = param(unit="N", min=0.0, max=1000.0, doc="static uplift force")
    aero_lift_coefficients: tuple[float, ...] = param((0.0, 0.0, 0.0), unit="N, N/(km/h), N/(km/h)^2",
                                                      doc="aerodynamic lift c0 + c1 v + c2 v^2, v in km/h")
    collector_width_m: float = param(1.2, unit="m", min=0.2, max=3.0, doc="length of the collector strip across the track")
    base_height_m: float = param(3.9, unit="m", min=0.5, max=6.0,
                                 doc="height of the pantograph base point (roof) above rail; lever of base rotations")
    contact_stiffness_N_m: float = param(5.0e4, unit="N/m", min=0.0, min_exclusive=True, doc="penalty stiffness alpha")
    contact_damping_Ns_m: float = param(1.0e4, unit="N s/m", min=0.0, doc="penalty damping beta while penetrating")
    provenance: str = param("", doc="where the values come from")

    def check(self) -> None:
        if self.model == "frame3d":
            bundled = sorted(p.stem for p in (Path(__file__).parent / "pantograph" / "data").glob("*.toml"))
            allowed = (f"a bundled 3D pantograph name ({', '.join(bundled)}) or an existing TOML file (a relative "
                       "path from the scenario file's folder), for model = 'frame3d'")
            if not self.frame3d:
                raise parameter_error("frame3d", "", "", allowed)
            # checked here, with its key: the model reads the file only when it is built, after the loader
            if (not Path(self.frame3d).is_file()) if self.frame3d.endswith(".toml") else self.frame3d not in bundled:
                raise parameter_error("frame3d", self.frame3d, "", allowed)
            if self.masses_kg:
                raise parameter_error("masses_kg", list(self.masses_kg), "kg", "empty for model = 'frame3d' (the "
                                      "3D pantograph has its own masses)")
            return
        self._check_chain()
        if len(self.aero_lift_coefficients) != 3:
            raise parameter_error("aero_lift_coefficients", list(self.aero_lift_coefficients), "",
                                  "three coefficients [c0, c1, c2]")

    def _check_chain(self) -> None:
        """The lumped chain: one stiffness and one damping per mass, masses > 0, the others >= 0."""
        n = len(self.masses_kg)
        if n == 0:
            raise parameter_error("masses_kg", [], "kg", "at least one mass")
        for key in ("stiffnesses_N_m", "dampings_Ns_m"):
            values = getattr(self, key)
            if len(values) != n:
                raise parameter_error(key, list(values), "", f"{n} values, one per mass (masses_kg has {n})")
        for key, values in (("masses_kg", self.masses_kg), ("stiffnesses_N_m", self.stiffnesses_N_m),
                            ("dampings_Ns_m", self.dampings_Ns_m)):
            for i, v in enumerate(values):
                if not v >= 0.0 or (key == "masses_kg" and v == 0.0):
                    raise parameter_error(f"{key}[{i}]", v, "", "> 0" if key == "masses_kg" else ">= 0")

    def aero_lift_N(self, speed_km_h: float) -> float:
        c0, c1, c2 = self.aero_lift_coefficients
        return c0 + c1 * speed_km_h + c2 * speed_km_h**2


@dataclass(frozen=True, kw_only=True)
class OperationParams:
    """The train's run."""

    speed_km_h: float = param(unit="km/h", min=0.0, max=600.0,
                              doc="train speed; 0: a standing train (the FMU; a passage needs > 0)")
    track: str = param("", doc="track the train runs on; empty: the first line's track")
    start_m: float = param(unit="m", min=0.0, doc="position of the leading pantograph at t = 0")
    end_m: float = param(unit="m", min=0.0, doc="position of the leading pantograph at the end of the run")

    @property
    def speed_m_s(self) -> float:
        return self.speed_km_h / 3.6

    def check(self) -> None:
        if self.end_m <= self.start_m:
            raise parameter_error("end_m", self.end_m, "m", f"> start_m = {self.start_m} m")


@dataclass(frozen=True, kw_only=True)
class EnvironmentParams:
    gravity_m_s2: float = param(9.81, unit="m/s^2", min=0.0, min_exclusive=True, max=20.0,
                                doc="gravitational acceleration (a line without weight has no sag to form: > 0)")
    temperature_change_K: float = param(0.0, unit="K", min=-80.0, max=80.0,
                                        doc="wire temperature change from the installation temperature")
    cross_wind_speed_m_s: float = param(0.0, unit="m/s", min=0.0, max=60.0, doc="lateral wind speed (+Y)")
    air_density_kg_m3: float = param(1.225, unit="kg/m^3", min=0.5, max=1.5, doc="air density")
    wire_drag_coefficient: float = param(1.0, unit="-", min=0.0, max=3.0, doc="drag coefficient of a round wire")


@dataclass(frozen=True, kw_only=True)
class SolverParams:
    mode: Literal["linearized", "nonlinear"] = param("linearized", doc="time integration mode")
    time_step_s: float = param(1.0e-3, unit="s", min=1e-5, max=1e-2, doc="internal time step")
    element_length_m: float = param(0.25, unit="m", min=0.02, max=5.0, doc="maximum wire element length")
    newmark_beta: float = param(0.25, unit="-", min=0.0, min_exclusive=True, max=0.5, doc="Newmark beta")
    newmark_gamma: float = param(0.5, unit="-", min=0.5, max=1.0, doc="Newmark gamma (>= 0.5 for stability)")
    newton_tolerance_m: float = param(
        2.0e-9, unit="m", min=0.0, min_exclusive=True, max=1.0e-3,
        doc="Newton-Raphson stops when the out-of-balance force the last solve left, divided at every DOF by "
            "that DOF's diagonal of the iteration matrix (the displacement it would give the DOF alone), is at "
            "most this")
    max_newton_iterations: int = param(20, unit="-", min=1, max=200, doc="Newton-Raphson iteration cap")
    influence_tolerance: float = param(1.0e-10, unit="-", min=0.0, min_exclusive=True, max=1e-4,
                                       doc="relative size below which influence-column entries are dropped")
    kernels: Literal["auto", "compiled", "numpy"] = param(
        "auto", choices=("auto", "compiled", "numpy"),
        doc="line-wide passes of a step: numba-compiled, numpy/LAPACK, or compiled when numba is installed")
    factor: Literal["one_sided", "two_sided"] = param(
        "two_sided", choices=("one_sided", "two_sided"),
        doc="banded factor of the effective matrix: eliminated from the first DOF on (one_sided), or from both "
            "ends towards a middle block (two_sided: two independent chains per sweep)")
    threads: int = param(1, unit="-", min=1, max=2,
                         doc="threads of the line-wide sweeps: 2 runs the two-sided factor's chains on two cores")
    contact_interpolation: Literal["hermite", "chord"] = param(
        "hermite", choices=("hermite", "chord"),
        doc="the wire the contact law and its load use: the beams' cubic (Hermite) interpolation, smooth across "
            "nodes, with forces and moments on both nodes (catsim_core/wire_shape.py); or the elements' chords")
    contact_rate: Literal["path", "wire_point"] = param(
        "path", choices=("path", "wire_point"),
        doc="the penetration rate in the contact damper: its change along the contact's path, the strip's "
            "sliding along a smooth wire through the nodes included; or its change at a fixed point of the wire "
            "(the scheme before, whose figures change with the time step at first order)")
    contact_kink: Literal["element_mean", "none"] = param(
        "element_mean", choices=("element_mean", "none"),
        doc="the kink a point force makes inside an element, h / (6 T), added to the contact's compliance as its "
            "element mean (it keeps the raw force from rippling at the element-passing frequency and gives a "
            "point force inside an element the wire's softness the cubic lacks); or none, an analysis option: "
            "the raw force is rougher and the filtered statistics converge more slowly in h")
    crossing_clamps: Literal["ties", "band"] = param(
        "ties", choices=("ties", "band"),
        doc="how the linearized step solves the clamps that join two lines at a crossing: as unknown forces "
            "of the step, with each line numbered on its own and the band as narrow as one line's (ties); or "
            "inside the banded matrix, the lines numbered side by side and the band about as wide as both "
            "(band, the scheme before; the same solution to rounding)")
    tension_stiffness: Literal["consistent", "chord"] = param(
        "consistent", choices=("consistent", "chord"),
        doc="the wires' static tension in the line's operators: on the beams' cubics (the consistent geometric "
            "stiffness, which ties the rotations to the tension as in a beam-column), or on their chords only "
            "(the string's part; the mesh is then more compliant than the wire by an amount falling as h^2)")

    #: keys of earlier versions, with what took their place (the loader's message for a file that has one)
    REPLACED_KEYS: ClassVar[Mapping[str, str]] = {
        "newton_tolerance_N": "the Newton iterations stop on the out-of-balance force divided by the iteration "
                              "matrix's diagonal, solver.newton_tolerance_m (m, default 2e-9; 0.01 N on a "
                              "contact-wire DOF is about 5e-9 m)",
    }

    def check(self) -> None:
        if self.threads == 2 and self.factor != "two_sided":
            raise parameter_error("threads", self.threads, "", "1 with factor = 'one_sided': two threads run the "
                                  "two chains of factor = 'two_sided'")
        if self.threads == 2 and self.kernels == "numpy":
            raise parameter_error("threads", self.threads, "", "1 with kernels = 'numpy': two threads run the "
                                  "compiled kernels")
        if self.kernels == "compiled" and not compiled_available():
            raise parameter_error("kernels", self.kernels, "", "'auto' or 'numpy' on this interpreter: 'compiled' "
                                  "needs numba (pip install 'catsim[fast]')")
        if self.newmark_beta < 0.25 * (0.5 + self.newmark_gamma) ** 2 - 1e-12:
            raise parameter_error("newmark_beta", self.newmark_beta, "",
                                  f">= (0.5 + gamma)^2 / 4 = {0.25 * (0.5 + self.newmark_gamma) ** 2:.4g} "
                                  "(unconditional stability)")


@dataclass(frozen=True, kw_only=True)
class OutputParams:
    statistics_start_m: float = param(unit="m", min=0.0,
                                      doc="start of the evaluation window (each pantograph's own position)")
    statistics_end_m: float = param(unit="m", min=0.0, doc="end of the evaluation window")
    filter_cutoff_Hz: float = param(20.0, unit="Hz", min=1.0, max=200.0, doc="zero-phase low-pass cut-off")
    sample_every: int = param(1, unit="steps", min=1, max=1000,
                              doc="write every n-th step to timeseries.csv (the statistics use every step)")

    def check(self) -> None:
        if self.statistics_end_m <= self.statistics_start_m:
            raise parameter_error("statistics_end_m", self.statistics_end_m, "m",
                                  f"> statistics_start_m = {self.statistics_start_m} m")


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A complete simulation case."""

    pantographs: tuple[PantographParams, ...] = param(doc="pantographs, leading first")
    operation: OperationParams = param(doc="train run")
    output: OutputParams = param(doc="results and evaluation")
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    solver: SolverParams = field(default_factory=SolverParams)
    description: str = param("", doc="what the scenario is and where its values come from")
    line: LineParams | None = param(None, doc="the overhead contact line (one OCL); or give [[lines]]")
    lines: tuple[LineParams, ...] = param((), doc="several OCLs in one 3D space (overlaps, crossings)")
    tracks: tuple[TrackParams, ...] = param((), doc="track alignments; none: one straight track along X")
    crossings: tuple[CrossingParams, ...] = param((), doc="crossing clamps between OCLs")
    wear: WearParams | None = param(None, doc="contact-wire wear law and its accumulation (catsim wear); none: "
                                              "the defaults of catsim_core.wear")

    @property
    def ocls(self) -> tuple[LineParams, ...]:
        """Every OCL of the scenario, the main one first."""
        return (self.line,) if self.line is not None else self.lines

    def line_key(self, k: int) -> str:
        """The table of OCL ``k`` as the scenario writes it: ``line`` or ``lines[k]`` (for messages)."""
        return "line" if self.line is not None else f"lines[{k}]"

    @property
    def main_line(self) -> LineParams:
        """The first OCL: the one whose supports and spans the statistics report."""
        return self.ocls[0]

    @property
    def run_track_lines(self) -> tuple[int, ...]:
        """The OCLs (indices in :attr:`ocls`) laid on the track the pantographs run on: their supports are
        where the run's positions are."""
        run = self.track_of(self.operation.track or self.main_line.track)
        return tuple(k for k, ln in enumerate(self.ocls) if self.track_of(ln.track) == run)

    def track_of(self, name: str) -> TrackParams | None:
        """The [[tracks]] entry ``name`` (empty: the first), None when the scenario has no tracks."""
        if not self.tracks:
            return None
        if not name:
            return self.tracks[0]
        for t in self.tracks:
            if t.name == name:
                return t
        raise ParameterError(f"no track named {name!r}; tracks: {', '.join(t.name for t in self.tracks)}")

    def check(self) -> None:
        """The checks across tables, in this order: names and references, pantographs, the run on its track,
        the evaluation window, the mesh, the speed against the wave speed."""
        self._check_names()
        offsets = self._check_pantographs()
        if self.wear is not None:
            check_traffic_pantographs(self.wear, [p.name for p in self.pantographs])
        self._check_run(max(offsets))
        if self.output.statistics_end_m > self.operation.end_m or self.output.statistics_start_m < self.operation.start_m:
            raise parameter_error("output.statistics_start_m/statistics_end_m",
                                  [self.output.statistics_start_m, self.output.statistics_end_m], "m",
                                  f"inside the run [{self.operation.start_m}, {self.operation.end_m}] m")
        last = max(offsets)
        if last > 0.0 and self.output.statistics_end_m > self.operation.end_m - last:
            # each pantograph's statistics are over the window along its own position: the last one runs to
            # end_m - offset, and a window beyond it would give it statistics over part of the window, or none
            k = offsets.index(last)
            raise parameter_error(
                "output.statistics_end_m", self.output.statistics_end_m, "m",
                f"<= operation.end_m - the last pantograph's offset = {self.operation.end_m - last:g} m (pantograph "
                f"{k + 1}, pantographs[{k}].offset_m = {last:g} m, runs {self.operation.start_m - last:g} .. "
                f"{self.operation.end_m - last:g} m), so that every pantograph crosses the whole window; or "
                f"operation.end_m >= {self.output.statistics_end_m + last:g} m")
        self._check_sampling()
        shortest = min(ln.span_length_m for ln in self.ocls)
        if self.solver.element_length_m > shortest / 4:
            raise parameter_error("solver.element_length_m", self.solver.element_length_m, "m",
                                  f"<= span_length_m / 4 = {shortest / 4} m")
        v = self.operation.speed_m_s
        for k, c in enumerate(self.wave_speeds_m_s):  # every OCL: the panhead runs under each of them
            if v >= c:
                which = ("the contact wire's wave speed sqrt(T / rho_A) = " if k == 0 else
                         f"the wave speed sqrt(T / rho_A) of the contact wire of line {self.ocls[k].name!r} "
                         f"(lines[{k}]), ")
                raise parameter_error("operation.speed_km_h", self.operation.speed_km_h, "km/h",
                                      f"below {which}{c * 3.6:.1f} km/h "
                                      "(the line cannot carry a pantograph faster than its waves)")

    def _check_sampling(self) -> None:
        """The statistics' samples: the filter's cut-off below the Nyquist frequency of the step, a passage of at
        least :data:`MIN_PASSAGE_STEPS` steps (its zero-phase filter pads the record by 15 samples on each side
        and needs more than that) and a window at least one step's travel long, so that it holds a sample.
        Checked here, before the run: after it, the statistics would fail or come out empty."""
        dt, out, op = self.solver.time_step_s, self.output, self.operation
        if out.filter_cutoff_Hz >= 0.5 / dt:
            raise parameter_error("output.filter_cutoff_Hz", out.filter_cutoff_Hz, "Hz",
                                  f"< the Nyquist frequency of the step, 1 / (2 solver.time_step_s) = {0.5 / dt:g} Hz")
        travel = self.step_travel_m
        if travel <= 0.0:  # a standing train (the FMU): no passage, no statistics
            return
        if (op.end_m - op.start_m) / travel < MIN_PASSAGE_STEPS - 1e-9:
            raise parameter_error("operation.end_m", op.end_m, "m",
                                  f">= operation.start_m + {MIN_PASSAGE_STEPS} steps' travel = "
                                  f"{op.start_m + MIN_PASSAGE_STEPS * travel:.6g} m (a step is {travel:.4g} m at "
                                  f"{op.speed_km_h:g} km/h; the statistics' zero-phase filter needs more than 15 "
                                  "samples)")
        if out.statistics_end_m - out.statistics_start_m < travel:
            raise parameter_error("output.statistics_end_m", out.statistics_end_m, "m",
                                  f">= statistics_start_m + one step's travel = {out.statistics_start_m + travel:.6g} "
                                  f"m ({travel:.4g} m at {op.speed_km_h:g} km/h), so that the window holds a sample")

    def _check_names(self) -> None:
        """One of [line] / [[lines]]; distinct OCL and track names; every track and line a table names exists."""
        if (self.line is None) == (len(self.lines) == 0):
            raise parameter_error("line/lines", "both" if self.line is not None else "neither", "",
                                  "either one [line] table or one or more [[lines]] tables")
        names = [ln.name for ln in self.ocls]
        keys = [ln.key for ln in self.ocls]
        if len(set(keys)) != len(names):
            a, b = next((i, j) for j in range(len(keys)) for i in range(j) if keys[i] == keys[j])
            raise parameter_error("lines[].name", names, "",
                                  f"distinct names, also as result names (lines[{a}] {names[a]!r} and lines[{b}] "
                                  f"{names[b]!r} both give {keys[a]!r}: runs of characters other than letters, "
                                  "digits and '_' become '_', and a name starting with a digit gets 'ocl_' before it)")
        track_names = [t.name for t in self.tracks]
        if len(set(track_names)) != len(track_names):
            raise parameter_error("tracks[].name", track_names, "", "distinct names")
        known_tracks = "one of " + (", ".join(track_names) or "(no [[tracks]] given)")
        for k, ln in enumerate(self.ocls):
            if ln.track and ln.track not in track_names:
                raise parameter_error(f"{self.line_key(k)}.track", ln.track, "", known_tracks)
        if self.operation.track and self.operation.track not in track_names:
            raise parameter_error("operation.track", self.operation.track, "", known_tracks)
        self._check_crossings(names)

    def _check_crossings(self, names: list[str]) -> None:
        """Every crossing joins two OCLs of the scenario, two different ones."""
        for k, cr in enumerate(self.crossings):
            for key in ("line_a", "line_b"):
                if getattr(cr, key) not in names:
                    raise parameter_error(f"crossings[{k}].{key}", getattr(cr, key), "", "one of " + ", ".join(names))
            if cr.line_b == cr.line_a:  # a clamp from a wire to itself would join a node to itself, silently
                raise parameter_error(f"crossings[{k}].line_b", cr.line_b, "",
                                      f"another OCL than line_a (one of {', '.join(n for n in names if n != cr.line_a)})"
                                      if len(names) > 1 else "another OCL than line_a (the scenario has one)")

    def _check_pantographs(self) -> list[float]:
        """At least one pantograph, the first leading (offset 0), offsets increasing; returns the offsets (m)."""
        if len(self.pantographs) == 0:
            raise parameter_error("pantographs", [], "", "at least one [[pantographs]] table")
        names = [p.name for p in self.pantographs]
        if len(set(names)) != len(names):  # results, contact intervals and a traffic's pantograph go by name
            twice = next(n for n in names if names.count(n) > 1)
            raise parameter_error("pantographs[].name", names, "", f"distinct names ({twice!r} is given twice)")
        if self.pantographs[0].offset_m != 0.0:
            raise parameter_error("pantographs[0].offset_m", self.pantographs[0].offset_m, "m",
                                  "0 (the first pantograph leads)")
        offsets = [p.offset_m for p in self.pantographs]
        if any(b <= a for a, b in itertools.pairwise(offsets)):
            raise parameter_error("pantographs[].offset_m", offsets, "m", "strictly increasing offsets")
        return offsets

    def _check_run(self, last_offset_m: float) -> None:
        """Every pantograph on the line at the start, the run's end on its track, every OCL on its track."""
        main = self.main_line
        track = self.track_of(self.operation.track or main.track)
        # without [[tracks]] the track is straight and runs to where the last OCL ends (an overlap's
        # incoming line ends beyond the main one)
        extent = max(ln.start_m + ln.length_m for ln in self.ocls)
        length = extent if track is None else track.length_m
        first = min(self.ocls[k].start_m for k in self.run_track_lines)
        if self.operation.start_m - last_offset_m < first:
            raise parameter_error("operation.start_m", self.operation.start_m, "m",
                                  f">= where the earliest OCL on the run's track starts, {first:g} m, plus the last "
                                  f"pantograph's offset {last_offset_m:g} m = {first + last_offset_m:g} m (every "
                                  "pantograph on the line)")
        if self.operation.end_m > length:
            if track is not None:
                allowed = f"<= the length of track {track.name!r}, {length:g} m"
            elif len(self.ocls) == 1 and main.start_m == 0.0:
                allowed = f"<= the line length {length} m ({main.n_spans} spans)"
            else:
                allowed = f"<= where the last OCL ends, max(start_m + n_spans * span_length_m) = {length:g} m"
            raise parameter_error("operation.end_m", self.operation.end_m, "m", allowed)
        for k, ln in enumerate(self.ocls):
            lt = self.track_of(ln.track)
            if lt is not None and ln.start_m + ln.length_m > lt.length_m + 1e-9:
                raise parameter_error(f"{self.line_key(k)}.n_spans", ln.n_spans, "",
                                      f"start_m + n_spans * span_length_m <= the length of track {lt.name!r}, "
                                      f"{lt.length_m:g} m (start_m = {ln.start_m:g} m, span_length_m = "
                                      f"{ln.span_length_m:g} m)")

    @property
    def wave_speed_m_s(self) -> float:
        """Transverse wave speed of the main line's contact wire, ``sqrt(T / rho_A)`` (m/s)."""
        return self.wave_speeds_m_s[0]

    @property
    def step_travel_m(self) -> float:
        """How far the pantographs run in one time step, ``V dt`` (m); 0 for a standing train."""
        return self.operation.speed_m_s * self.solver.time_step_s

    @property
    def wave_speeds_m_s(self) -> tuple[float, ...]:
        """:attr:`wave_speed_m_s` of every OCL's contact wire, the main line's first (m/s)."""
        return tuple(math.sqrt(ln.contact_wire.tension_N / ln.contact_wire.resolved().mass_per_length_kg_m)
                     for ln in self.ocls)

    @property
    def speed_ratio(self) -> float:
        """Train speed over the contact wire's wave speed."""
        return self.operation.speed_m_s / self.wave_speed_m_s


def load_scenario(path: str | Path, overrides: Sequence[str] = (), *, values: Mapping[str, Any] | None = None
                  ) -> Scenario:
    """Load and check a scenario file.

    Parameters
    ----------
    path : str or Path
        TOML file; a top-level ``base`` names a scenario it starts from (see module docstring).
    overrides : sequence of str
        ``dotted.key=value`` assignments applied after the base is merged and before checking (``--set``
        on the command line).
    values : mapping of str to value, optional
        The same as Python values, ``{"dotted.key": value}``, applied after ``overrides`` (an FMU's
        parameters: nothing is written as text and parsed back).

    Returns
    -------
    Scenario

    Raises
    ------
    ParameterError
        Missing or malformed file (or base), unknown key, value out of range, a cycle of bases; the
        message names the key, the value, the unit and what is allowed.

    Warns
    -----
    SpeedWarning
        When the speed exceeds 70 % of the contact wire's wave speed.
    """
    return load_scenario_table(load_toml(Path(path)), Path(path), overrides, values=values)


def load_scenario_table(table: Mapping[str, Any], source: Path, overrides: Sequence[str] = (), *,
                        values: Mapping[str, Any] | None = None) -> Scenario:
    """:func:`load_scenario` of tables already read, e.g. a scenario given inside another file.

    ``source`` names where the tables come from: a ``base`` is resolved next to it, and errors name it.
    """
    table = _with_base(dict(table), source, ())
    if overrides:
        table = apply_overrides(table, list(overrides))
    if values:
        table = apply_values(table, values)
    table = _with_files_read(table, source)  # a file an override names, relative to the scenario
    path = source
    scenario = load_dataclass(Scenario, table, source=str(path))
    for k, c in enumerate(scenario.wave_speeds_m_s):
        ratio = scenario.operation.speed_m_s / c
        if ratio > SPEED_RATIO_WARNING:
            warnings.warn(
                f"operation.speed_km_h = {scenario.operation.speed_km_h} km/h is {100 * ratio:.0f} % of the "
                + (f"contact wire's wave speed ({c * 3.6:.0f} km/h)" if k == 0 else
                   f"wave speed of the contact wire of line {scenario.ocls[k].name!r} ({c * 3.6:.0f} km/h)")
                + f"; contact quality degrades sharply above {100 * SPEED_RATIO_WARNING:.0f} %",
                SpeedWarning,
                stacklevel=2,
            )
    # The panhead meets every element boundary of the contact wire: that excitation, at v / L_e, is a mesh
    # artefact, harmless far above the filter band of the statistics but taken for dynamics inside it.
    v, length = scenario.operation.speed_m_s, scenario.solver.element_length_m
    cutoff = scenario.output.filter_cutoff_Hz
    if v > 0 and v / length <= cutoff:
        warnings.warn(
            f"solver.element_length_m = {length:g} m at {scenario.operation.speed_km_h:g} km/h: the element-passing "
            f"frequency v / L = {v / length:.1f} Hz lies inside the statistics' 0-{cutoff:g} Hz band "
            f"(output.filter_cutoff_Hz), so the mesh's own excitation enters the filtered contact force; use "
            f"elements shorter than v / f_c = {v / cutoff:.2f} m (0.25 m is usual)",
            MeshWarning,
            stacklevel=2,
        )
    # a step over more than two elements passes nodes of the wire unseen: 0.01 s at 300 km/h over 0.25 m gave a
    # standard deviation of 49.3 N against 38.4 N at 1 ms; the convergence table's 0.0625 m at 1 ms (1.3 elements
    # a step) is within 1 % of 0.5 ms
    if scenario.step_travel_m > 2.0 * length:
        warnings.warn(
            f"solver.time_step_s = {scenario.solver.time_step_s:g} s at {scenario.operation.speed_km_h:g} km/h: the "
            f"pantograph runs {scenario.step_travel_m:.3g} m a step, more than two elements (solver.element_length_m "
            f"= {length:g} m), so the contact passes nodes of the wire between two steps without meeting them; use a "
            f"step of at most "
            f"2 L / v = {2 * length / v:.2g} s (1 ms is usual)",
            MeshWarning,
            stacklevel=2,
        )
    return scenario


def resolved_table(table: Mapping[str, Any], source: Path) -> dict[str, Any]:
    """``table`` (read from ``source``) with its ``base`` chain merged in, unchecked: what
    :func:`load_scenario_table` checks, for a caller that needs a value before the checks (which may refuse a
    value the caller replaces)."""
    return _with_base(dict(table), source, ())


def scenario_table(path: str | Path) -> dict[str, Any]:
    """The tables of scenario file ``path`` with its ``base`` chain merged in, as plain TOML data (unchecked).

    ``dump_toml(scenario_table(path))`` is the same scenario as one file that needs no other.
    """
    return _scenario_table(Path(path), ())


def _scenario_table(path: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    """The tables of scenario file `path` laid over those of its ``base`` (see module docstring).

    ``chain`` holds the files that named this one as their base, to refuse a cycle.
    """
    return _with_base(load_toml(path), path, chain)


def data_file_slots(table: Mapping[str, Any]) -> list[tuple[str, int, dict[str, Any], str]]:
    """Where a scenario table names the files a run reads by path: ``(kind, k, holder, key)`` with the name
    in ``holder[key]``, ``kind`` ``"measured"`` for the k-th line's ``[line.measured] file`` (``[line]`` then
    ``[[lines]]``) and ``"frame3d"`` for the k-th pantograph's 3D parameter file (a TOML file, not a bundled
    name). The one walk of them: the loader makes them absolute, the study hashes them, the FMU build packs
    them. Holders are the table's own dicts (a caller that changes them works on a copy)."""
    lines = ([table["line"]] if isinstance(table.get("line"), Mapping) else []) + \
        [ln for ln in table.get("lines") or [] if isinstance(ln, Mapping)]
    slots: list[tuple[str, int, dict[str, Any], str]] = []
    for k, ln in enumerate(lines):
        measured = ln.get("measured")
        if isinstance(measured, dict) and isinstance(measured.get("file"), str) and measured["file"]:
            slots.append(("measured", k, measured, "file"))
    for k, pan in enumerate(table.get("pantographs") or []):
        if isinstance(pan, dict) and isinstance(pan.get("frame3d"), str) and pan["frame3d"].endswith(".toml"):
            slots.append(("frame3d", k, pan, "frame3d"))
    return slots


def data_files(table: Mapping[str, Any], folder: Path) -> list[Path]:
    """The files a scenario table names and a run reads (:func:`data_file_slots`), relative ones from
    ``folder``; after :func:`scenario_table` they are absolute already."""
    names = [Path(holder[key]) for _kind, _k, holder, key in data_file_slots(table)]
    return [n if n.is_absolute() else folder / n for n in names]


def _resolve_data_files(table: dict[str, Any], path: Path) -> dict[str, Any]:
    """``table`` (read from ``path``) with the data files it names (:func:`data_file_slots`) made absolute,
    relative to ``path``'s folder: a scenario that starts from it as its ``base`` finds them, wherever it runs
    from. A copy where anything changes; values of the wrong type are left to the loader."""
    if not any(not Path(holder[key]).is_absolute() for _kind, _k, holder, key in data_file_slots(table)):
        return table
    out = copy.deepcopy(table)
    for _kind, _k, holder, key in data_file_slots(out):
        if not Path(holder[key]).is_absolute():
            holder[key] = str((path.parent / holder[key]).resolve())
    return out


def _with_base(table: dict[str, Any], path: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    """``table`` (read from ``path``) laid over the tables of its ``base``, if it names one; the data files
    it names made absolute (:func:`_resolve_data_files`) and read where the scenario holds their values."""
    table = _with_files_read(_resolve_data_files(table, path), path)
    if "base" not in table:
        return table
    base = table.pop("base")
    base_path = scenario_path(base, path)
    here = (*chain, path.resolve())
    if base_path.resolve() in here:
        raise ParameterError(f"base = {base!r}: scenario files name each other as base in a cycle ("
                             + " -> ".join(p.name for p in (*here, base_path)) + f") [in {path}]",
                             key="base", value=base, source=str(path))
    return merge_tables(_scenario_table(base_path, here), table)


def _with_files_read(table: dict[str, Any], path: Path) -> dict[str, Any]:
    """``table`` (of the scenario file ``path``) with every ``worn_wire.file`` of its lines read into the worn
    wire's arrays (:func:`catsim_core.wear.read_worn_wire_file`), so that the tables need no other file."""
    lines = [("line", table["line"])] if isinstance(table.get("line"), Mapping) else []
    if isinstance(table.get("lines"), list):
        lines += [(f"lines[{k}]", ln) for k, ln in enumerate(table["lines"]) if isinstance(ln, Mapping)]
    if not any(isinstance(ln.get("worn_wire"), Mapping) and "file" in ln["worn_wire"] for _, ln in lines):
        return table
    table = copy.deepcopy(table)
    for key, ln in lines:
        worn = ln.get("worn_wire")
        if isinstance(worn, Mapping) and "file" in worn:
            target = table["line"] if key == "line" else table["lines"][int(key[6:-1])]
            target["worn_wire"] = read_worn_wire_file(worn, f"{key}.worn_wire", path)
    return table


def scenario_path(name: Any, relative_to: Path, key: str = "base") -> Path:
    """The file that a scenario reference ``key = name`` in file ``relative_to`` names: a shipped scenario's
    name (``"en50318_2002"``) or a TOML file next to ``relative_to``; a ParameterError names the key, the value
    and what is allowed."""
    if not isinstance(name, str) or not name:
        raise ParameterError(f"{key} = {name!r} has the wrong type: must be the name of a shipped scenario "
                             f"(e.g. \"en50318_2002\") or a TOML file relative to {relative_to.name} [in {relative_to}]",
                             key=key, value=name, source=str(relative_to))
    if name.endswith(".toml"):
        path = relative_to.parent / name
        if not path.is_file():
            raise ParameterError(f"{key} = {name!r}: scenario file not found: {path} [in {relative_to}]",
                                 key=key, value=name, source=str(relative_to))
        return path
    try:
        return bundled_scenario(name)
    except ParameterError as err:
        raise ParameterError(f"{key} = {name!r}: {err} [in {relative_to}]", key=key, value=name,
                             source=str(relative_to)) from None


def bundled_scenario(name: str) -> Path:
    """Path of a scenario shipped with catsim (``en50318_2002``, ``koyama2021_table1``, ...)."""
    return shipped_toml("scenarios", name, "bundled scenario")
