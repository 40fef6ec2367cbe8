"""Contact-wire wear: the wear law, the worn section of the wire, and the wear of one passage along the line.

**Wear law.** The volume of contact wire worn per unit length slid under the panhead (m^3/m = m^2) is

    dW/ds = k F / H + k_e I^2 R_c / V        while F > 0,
    dW/ds = 0                                while F <= 0 (no contact),

with the contact force ``F`` (N), the sliding speed ``V`` (m/s), the current ``I`` each pantograph collects
(A), the hardness ``H`` of the wire (Pa), the dimensionless wear coefficient ``k`` and ``k_e``, the volume
worn per joule of heat at the contact (m^3/J), and the contact resistance ``R_c`` (ohm). The first term is
Archard's law of adhesive and abrasive wear; the second is the wear from the Joule heat ``I^2 R_c`` released
at the contact, spread over the ``V`` metres slid per second. Bucca and Collina name three contributions
to the wear of a copper contact wire against a carbon strip: mechanical (friction), electrical (current flow
at the contact area) and electrical arcs [C] (G. Bucca, A. Collina, Tribology International 92 (2015)
47-56, abstract; also Wear 266 (2009) 46-59, where the wear map of the couple is measured on a rig against
force, current and speed). catsim models the first two in the simplest forms that have the dependence the
mechanisms give (force over hardness, heat per length); the arcs at contact losses are not modelled (the
law is zero without contact), and the coefficients are not the cited papers' fits. The default
coefficients (:data:`DEFAULT_COEFFICIENTS`) are [U]: values of the usual order for hard-drawn copper alloy
against carbon, not taken from a source consulted here; set them in the scenario's ``[wear]`` table from
the user's own wear measurements.

The panhead slides along the wire at the train speed: its contact point moves at ``V`` along the line (the
stagger sweeps the contact point across the strip, which wears the strip, not the wire: the wire sees the
strip pass at ``V``). The sliding coordinate of a passage is the pantograph's running position.

**Worn section.** A grooved contact wire (AC-100, AC-120, GT110) is round below its grooves; wear cuts a flat
into its bottom. The worn section is taken as a round wire of the catalogue's diameter ``d`` (``R = d / 2``)
with a flat of width ``b = 2 sqrt(2 R h - h^2)`` cut at the depth ``h`` above the bottom: the worn area is
the circular segment

    A_w(h) = R^2 acos((R - h) / R) - (R - h) sqrt(2 R h - h^2),

and the height of the new wire is ``d`` (the residual height is ``d - h``). The remaining area is
``A_0 - A_w(h)`` with ``A_0`` the wire's nominal section (:attr:`catsim_core.wires.WireType.section_area_m2`,
the round ``pi R^2`` where the catalogue gives none): mass per length and ``EA`` scale with ``1 - A_w / A_0``.
The second moments of the round section less the segment (about its own centroid) scale ``EI`` (the vertical
bending one; the beam elements carry one ``EI`` for both planes, and the lateral one changes less) and the
polar moment ``GJ``. The stress at the tension is ``T / (A_0 - A_w)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from catsim_core.params import param, parameter_error

__all__ = [
    "DEFAULT_COEFFICIENTS",
    "TrafficParams",
    "WearParams",
    "WornSection",
    "WornWireParams",
    "check_traffic_pantographs",
    "passage_wear_volume_m3",
    "read_worn_wire_file",
    "segment_area_m2",
    "segment_depth_m",
    "wear_rate_m2",
    "worn_section",
]

DEFAULT_COEFFICIENTS = {
    "wear_coefficient": "1e-4 [U]: Archard coefficient of mild wear of hard-drawn copper alloy against a carbon "
                        "strip, of the order recalled from the literature, not sourced here",
    "hardness_MPa": "1000 MPa [U]: about 100 HV, hard-drawn Cu-Ag or Cu-Mg contact wire, recollection",
    "current_A": "300 A [U]: a 25 kV AC high-speed train of about 8 MW on one pantograph (P / U)",
    "contact_resistance_ohm": "0.01 ohm [U]: order of magnitude of a strip-wire sliding contact, recollection",
    "electrical_wear_mm3_J": "5e-4 mm^3/J [U]: chosen to make the electrical term of the EN 50318 line at "
                             "300 km/h and 300 A about a third of the mechanical one; not a measured value",
    "limit_percent": "20 % [U]: of the new wire's height, a common replacement limit (20-30 %)",
}
"""Where each default of :class:`WearParams` comes from (every one is [U])."""


@dataclass(frozen=True, kw_only=True)
class TrafficParams:
    """One kind of train in the traffic that wears the wire: its speed, pantograph and share of the passages."""

    speed_km_h: float = param(unit="km/h", min=0.0, min_exclusive=True, max=600.0, doc="train speed")
    share: float = param(unit="-", min=0.0, min_exclusive=True, max=1.0,
                         doc="share of the passages (the shares of [[wear.traffic]] add up to 1)")
    pantograph: str = param("", doc="name of the [[pantographs]] entry this train runs with, alone and leading; "
                                    "empty: the scenario's pantographs as given")
    current_A: float | None = param(None, unit="A", min=0.0, max=5000.0,
                                    doc="current per pantograph of this train; empty: [wear] current_A")


@dataclass(frozen=True, kw_only=True)
class WearParams:
    """The ``[wear]`` table: the wear law's coefficients, the limit and the accumulation of ``catsim wear``."""

    wear_coefficient: float = param(1.0e-4, unit="-", min=0.0, max=1.0,
                                    doc="Archard wear coefficient k of the mechanical term k F / H")
    hardness_MPa: float = param(1000.0, unit="MPa", min=0.0, min_exclusive=True, max=10000.0,
                                doc="hardness H of the contact wire")
    current_A: float = param(300.0, unit="A", min=0.0, max=5000.0, doc="current each pantograph collects")
    contact_resistance_ohm: float = param(0.01, unit="ohm", min=0.0, max=10.0,
                                          doc="contact resistance R_c between strip and wire")
    electrical_wear_mm3_J: float = param(5.0e-4, unit="mm^3/J", min=0.0, max=1.0,
                                         doc="volume worn per joule of contact heat, k_e of k_e I^2 R_c / V")
    limit_percent: float = param(20.0, unit="%", min=0.0, min_exclusive=True, max=100.0, max_exclusive=True,
                                 doc="wear limit in % of the new wire's height")
    update_every_passages: int = param(100_000, unit="passages", min=1, max=10**9,
                                       doc="passages between two updates of the worn section")
    traffic: tuple[TrafficParams, ...] = param((), doc="the traffic mix; empty: the scenario's own train, "
                                                       "every passage")

    @property
    def hardness_Pa(self) -> float:
        return self.hardness_MPa * 1.0e6

    @property
    def electrical_wear_m3_J(self) -> float:
        return self.electrical_wear_mm3_J * 1.0e-9

    @property
    def law(self) -> str:
        """The law with its coefficients, as written to ``wear.json``."""
        return (f"dW/ds = k F / H + k_e I^2 R_c / V while F > 0 (Archard plus Joule heat at the contact), "
                f"k = {self.wear_coefficient:g}, H = {self.hardness_MPa:g} MPa, "
                f"k_e = {self.electrical_wear_mm3_J:g} mm^3/J, R_c = {self.contact_resistance_ohm:g} ohm, "
                f"I = {self.current_A:g} A per pantograph")

    def check(self) -> None:
        if self.traffic:
            total = sum(t.share for t in self.traffic)
            if abs(total - 1.0) > 1e-6:
                raise parameter_error("traffic[].share", [t.share for t in self.traffic], "",
                                      f"shares adding up to 1 (they add up to {total:.6g})")


def check_traffic_pantographs(wear: WearParams, pantograph_names: list[str]) -> None:
    """Every ``[[wear.traffic]]`` pantograph names a ``[[pantographs]]`` entry (keys relative to the scenario)."""
    for k, t in enumerate(wear.traffic):
        if t.pantograph and t.pantograph not in pantograph_names:
            raise parameter_error(f"wear.traffic[{k}].pantograph", t.pantograph, "",
                                  "the name of a [[pantographs]] entry: " + ", ".join(map(repr, pantograph_names)))


@dataclass(frozen=True, kw_only=True)
class WornWireParams:
    """``[line.worn_wire]``: the residual height of the contact wire along the line (a worn wire).

    Give ``file``, a CSV with the columns ``x_m`` and ``residual_height_mm`` (the ``wear.csv`` of ``catsim
    wear``; other columns are ignored), relative to the scenario file, or the two arrays. The loader reads the
    file into the arrays (a scenario written back, e.g. into an FMU, carries them). Between the points the
    height is interpolated linearly; outside them the wire is new.
    """

    file: str = param("", doc="CSV file with columns x_m and residual_height_mm, relative to the scenario file")
    x_m: tuple[float, ...] = param((), unit="m", doc="positions along the track, increasing")
    residual_height_mm: tuple[float, ...] = param((), unit="mm", min=0.0, min_exclusive=True,
                                                  doc="residual height of the contact wire at x_m")

    def check(self) -> None:
        if self.file:
            raise parameter_error("file", self.file, "", "read by the scenario loader (a worn wire given "
                                  "directly to the parameter class needs x_m and residual_height_mm)")
        if len(self.x_m) < 2:
            raise parameter_error("x_m", list(self.x_m), "m", "at least two positions")
        if len(self.residual_height_mm) != len(self.x_m):
            raise parameter_error("residual_height_mm", f"{len(self.residual_height_mm)} values", "",
                                  f"one per position of x_m ({len(self.x_m)})")
        x = np.asarray(self.x_m)
        if not np.all(np.diff(x) > 0.0):
            k = int(np.flatnonzero(np.diff(x) <= 0.0)[0]) + 1
            raise parameter_error(f"x_m[{k}]", self.x_m[k], "m", f"> x_m[{k - 1}] = {self.x_m[k - 1]} m "
                                  "(positions strictly increasing)")

    def residual_height_m_at(self, x_m: np.ndarray, new_height_m: float) -> np.ndarray:
        """Residual height (m) at the positions ``x_m`` (m), (n,): interpolated; new outside the points."""
        h = np.interp(x_m, self.x_m, np.asarray(self.residual_height_mm) * 1e-3)
        return np.where((x_m < self.x_m[0]) | (x_m > self.x_m[-1]), new_height_m, h)


# ------------------------------------------------------------------------------------------------ the law
def wear_rate_m2(force_N: np.ndarray, speed_m_s: float, current_A: float | np.ndarray,
                 wear: WearParams) -> np.ndarray:
    """Wear volume per sliding length (m^3/m = m^2) at the contact forces ``force_N`` (N), any shape.

    ``k F / H + k_e I^2 R_c / V`` where ``F > 0``, 0 elsewhere (see module docstring); ``speed_m_s > 0``;
    ``current_A`` (A) a number or an array of ``force_N``'s shape (the current through each contact).
    """
    f = np.asarray(force_N, dtype=float)
    electrical = wear.electrical_wear_m3_J * current_A**2 * wear.contact_resistance_ohm / speed_m_s
    rate = wear.wear_coefficient * f / wear.hardness_Pa + electrical
    return np.where(f > 0.0, rate, 0.0)


def passage_wear_volume_m3(edges_m: np.ndarray, position_m: np.ndarray, rate_m2: np.ndarray) -> np.ndarray:
    """Volume worn in each bin along the wire by one pantograph's passage (m^3), (n_bins,).

    The rate is taken piecewise linear in the sliding coordinate between the samples (the trapezoid rule):
    its running integral ``W(s)`` is evaluated at the bin edges, and a bin receives ``W(right) - W(left)``,
    so the volume of a sample interval that straddles an edge is split between the two bins in proportion.
    Bins outside the run receive nothing.

    Parameters
    ----------
    edges_m : ndarray (n_bins + 1,)
        Bin edges along the line (m), increasing: the contact wire's nodes.
    position_m : ndarray (n_t,)
        The contact point's running position at each sample (m), strictly increasing.
    rate_m2 : ndarray (n_t,)
        Wear rate at each sample (m^2), from :func:`wear_rate_m2`.

    Returns
    -------
    ndarray (n_bins,)
    """
    s = np.asarray(position_m, dtype=float)
    w = np.asarray(rate_m2, dtype=float)
    running = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(s))])
    return np.diff(np.interp(edges_m, s, running))


# ------------------------------------------------------------------------------------------------ the section
def _segment_integrals(c: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area, first and second moment about the centre's horizontal axis, and second moment about the vertical
    axis, of the part of the disc of radius ``r`` (centre at 0) below the height ``c`` (m, -r <= c <= r).

    Antiderivatives of the strip width ``2 sqrt(r^2 - y^2)`` times 1, y, y^2, and of its cube / 12, from
    ``-r`` to ``c``.
    """
    c = np.clip(c, -r, r)
    root = np.sqrt(np.maximum(r * r - c * c, 0.0))
    angle = np.arcsin(c / r) + 0.5 * math.pi  # asin(c / r) - asin(-1)
    area = c * root + r * r * angle
    first = -(2.0 / 3.0) * root**3
    second = 0.25 * (c * (2.0 * c * c - r * r) * root + r**4 * angle)
    lateral = (2.0 / 3.0) * (c * (5.0 * r * r - 2.0 * c * c) * root / 8.0 + 3.0 * r**4 * angle / 8.0)
    return area, first, second, lateral


def segment_area_m2(depth_m: np.ndarray, diameter_m: float) -> np.ndarray:
    """Area ``A_w(h) = R^2 acos((R - h) / R) - (R - h) sqrt(2 R h - h^2)`` worn off a round wire of diameter
    ``diameter_m`` by a flat at the depth ``depth_m`` above its bottom (m^2), elementwise; 0 <= h <= d."""
    r = 0.5 * diameter_m
    return _segment_integrals(np.asarray(depth_m, dtype=float) - r, r)[0]


def segment_depth_m(area_m2: np.ndarray, diameter_m: float) -> np.ndarray:
    """The depth ``h`` (m) whose segment :func:`segment_area_m2` is ``area_m2`` (m^2), elementwise.

    Newton's method on ``A_w(h) - A``, whose derivative is the flat's width ``b(h)``, started from the bottom
    of the disc's inverse on a fine table and polished to ~1e-15 m; ``A`` must lie in ``[0, pi R^2]``.
    """
    a = np.asarray(area_m2, dtype=float)
    r = 0.5 * diameter_m
    if np.any(a < 0.0) or np.any(a > math.pi * r * r * (1 + 1e-12)):
        raise ValueError("worn area outside [0, pi R^2]: the wire is worn through")
    table_h = np.linspace(0.0, diameter_m, 2001)
    h = np.interp(a, segment_area_m2(table_h, diameter_m), table_h)
    for _ in range(30):
        width = 2.0 * np.sqrt(np.maximum(h * (diameter_m - h), 0.0))
        step = np.where(width > 0.0, (segment_area_m2(h, diameter_m) - a) / np.maximum(width, 1e-300), 0.0)
        h = np.clip(h - step, 0.0, diameter_m)
        if np.all(np.abs(step) < 1e-16):
            break
    return h


@dataclass(frozen=True)
class WornSection:
    """Factors on the new wire's section properties, per element, (n,) each.

    Attributes
    ----------
    area_factor : ndarray
        ``1 - A_w / A_0``: on the mass per length and ``EA``.
    bending_factor : ndarray
        Second moment of the worn round section about its horizontal centroidal axis over ``pi R^4 / 4``: on ``EI``.
    torsion_factor : ndarray
        Polar moment of the worn round section over ``pi R^4 / 2``: on ``GJ``.
    """

    area_factor: np.ndarray
    bending_factor: np.ndarray
    torsion_factor: np.ndarray


def worn_section(depth_m: np.ndarray, diameter_m: float, section_area_m2: float) -> WornSection:
    """The factors of a round wire of diameter ``diameter_m`` (m) and nominal section ``section_area_m2`` (m^2)
    worn to the depths ``depth_m`` (m), (n,) (see module docstring)."""
    r = 0.5 * diameter_m
    area, first, second, lateral = _segment_integrals(np.asarray(depth_m, dtype=float) - r, r)
    full_area, full_second = math.pi * r * r, 0.25 * math.pi * r**4
    left_area = full_area - area
    centroid = -first / left_area  # the disc's first moment is 0: the rest's is minus the segment's
    bending = (full_second - second) - left_area * centroid**2
    lateral_left = full_second - lateral
    return WornSection(area_factor=1.0 - area / section_area_m2, bending_factor=bending / full_second,
                       torsion_factor=(bending + lateral_left) / (2.0 * full_second))


# ------------------------------------------------------------------------------------------------ the file
WORN_WIRE_COLUMNS = ("x_m", "residual_height_mm")
"""The columns ``[line.worn_wire] file`` must have (a header row names them; others are ignored)."""


def read_worn_wire_file(table: Mapping[str, Any], key: str, scenario_file: Path) -> dict[str, Any]:
    """The ``worn_wire`` table ``table`` (at ``key`` in ``scenario_file``) with its ``file`` read into the
    arrays ``x_m`` and ``residual_height_mm``; a ParameterError names the file, the row and what is wrong."""
    from catsim_core.params import ParameterError

    name = table["file"]
    if not isinstance(name, str) or not name:
        raise ParameterError(f"{key}.file = {name!r} has the wrong type: must be the name of a CSV file relative "
                             f"to {scenario_file.name} [in {scenario_file}]", key=f"{key}.file", value=name)
    clash = [k for k in WORN_WIRE_COLUMNS if k in table]
    if clash:
        raise ParameterError(f"{key}.{clash[0]} is not allowed together with {key}.file: give the file or the "
                             f"arrays [in {scenario_file}]", key=f"{key}.{clash[0]}")
    path = scenario_file.parent / name
    columns = _read_columns(path, f"{key}.file = {name!r}: {path}")
    rest = {k: v for k, v in table.items() if k != "file"}
    return {**rest, **{c: columns[c] for c in WORN_WIRE_COLUMNS}}


def _read_columns(path: Path, where: str) -> dict[str, list[float]]:
    """The :data:`WORN_WIRE_COLUMNS` of the CSV file ``path`` as lists of finite floats."""
    import csv

    from catsim_core.params import ParameterError

    try:
        with path.open(newline="", encoding="utf-8-sig") as stream:  # a byte order mark is no header
            rows = list(csv.reader(stream))
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"{where}: cannot read the file ({err.__class__.__name__}: {err})") from None
    header = [h.strip() for h in rows[0]] if rows else []
    missing = [c for c in WORN_WIRE_COLUMNS if c not in header]
    if missing:
        raise ParameterError(f"{where}: no column {missing[0]!r} in the header row (found: {', '.join(header) or 'none'};"
                             f" needed: {', '.join(WORN_WIRE_COLUMNS)})")
    index = [header.index(c) for c in WORN_WIRE_COLUMNS]
    out: dict[str, list[float]] = {c: [] for c in WORN_WIRE_COLUMNS}
    for n, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        for c, i in zip(WORN_WIRE_COLUMNS, index):
            cell = row[i].strip() if i < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ParameterError(f"{where}: row {n}, column {c}: {cell!r} is not a finite number")
            out[c].append(value)
    return out
