"""A line from measured geometry: a recording car's file, and the fit of form-finding to it.

**The file** (``[line.measured] file``) is a CSV file with a header row naming its columns with their units,
``x_m`` (position along the line's track), ``contact_wire_height_m`` (above rail), ``stagger_m`` (offset from
the track centre, + left) and optionally ``messenger_height_m``; ``_mm`` instead of ``_m`` gives a column in
millimetres (converted here, once). Other columns (speed, time, a wear camera's figures) are ignored; lines
starting with ``#`` are comments. Rows are samples in increasing ``x_m`` at any spacing, with gaps.
:func:`read_measured_geometry` refuses a file it cannot take with one :class:`ParameterError` that names
the file, the row (its line number in the file, header and comments counted) and what is wrong.

**The fit.** The contact wire between two consecutive attachments (supports and droppers) is a taut discrete
string (:mod:`catsim_core.ocl.formfinding`), so its node heights are *affine* in the attachment heights
``h``: ``z = B h + z_0``, with ``B`` the linear interpolation in plan distance between the attachments and
``z_0`` the string's sag under its nodal weights between attachments at height zero. A sample at ``x_i`` sees
``W z``, ``W`` the linear interpolation between stations. The heights at the attachments are the least-squares
solution of ``W B h = m - W z_0`` (``m`` the measured heights); the dropper lengths follow as in the design,
from the messenger hanging under the droppers' forces. An attachment with no sample within
``max_distance_m`` is not determined by the data: a support keeps its design height, a dropper its design
length (its height is the messenger's there less that length). A small Tikhonov term
``lambda^2 |h - h_design|^2`` (``lambda`` = :data:`REGULARIZATION`, against sample weights of order 1) keeps
the normal equations regular where two attachments share their samples; its pull on a determined height is
below a micrometre.

The stagger is fitted the same way: in plan the contact wire runs straight between its registration points,
so its offset from the track at a sample is affine in the staggers at the two supports of its span
(:func:`stagger_design_matrix`); a support without a sample within half a span on either side keeps its
design stagger. With ``messenger_height_m`` the messenger's heights at the supports are fitted too (the
messenger's heights are affine in them, :func:`affine_basis`); without it the messenger is
``system_height_m`` above the contact wire at every support, as designed.

**Where the data contradict the design** (:func:`contradictions`): measured heights further than
``height_tolerance_m`` from the fitted wire (a height step, a kink between droppers: a taut wire between two
droppers cannot follow them), and measured staggers beyond ``stagger_limit_m``, are warned about, one
:class:`MeasuredGeometryWarning` per stretch with its position and size.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from catsim_core.params import InputWarning, ParameterError

if TYPE_CHECKING:
    from catsim_core.scenario import LineParams

__all__ = [
    "MeasuredGeometry",
    "MeasuredGeometryWarning",
    "MeasuredLine",
    "check_on_line",
    "contradictions",
    "fit_heights",
    "interpolation_matrix",
    "read_measured_geometry",
]

QUANTITIES = ("x", "contact_wire_height", "stagger", "messenger_height")
"""The columns a measurement file may have, by quantity; the first three are required."""
REQUIRED = QUANTITIES[:3]
UNITS = {"m": 1.0, "mm": 1.0e-3}
"""Units a column may be given in, and their factor to metres."""
REGULARIZATION = 1.0e-3
"""``lambda`` of the fit's Tikhonov term (module docstring)."""
MAX_WARNINGS = 5
"""Stretches warned about one by one, per kind and line; the rest in one more warning."""


class MeasuredGeometryWarning(InputWarning):
    """The measured geometry contradicts the line's design: heights no dropper can give, staggers beyond a limit,
    or droppers the data cannot determine."""


@dataclass(frozen=True)
class MeasuredGeometry:
    """A measurement file's samples, in metres.

    Attributes
    ----------
    file : str
    row : ndarray (n,) int
        Line number of each sample in the file (1 is the first line).
    x_m : ndarray (n,)
        Position along the track, strictly increasing (m).
    contact_wire_height_m, stagger_m : ndarray (n,)
        Height above rail and offset from the track centre (+ left) of the contact wire (m).
    messenger_height_m : ndarray (n,) or None
        Height above rail of the messenger (m), when the file has it.
    """

    file: str
    row: np.ndarray
    x_m: np.ndarray
    contact_wire_height_m: np.ndarray
    stagger_m: np.ndarray
    messenger_height_m: np.ndarray | None


def _header(names: list[str], where: str) -> dict[str, tuple[int, float]]:
    """Column index and unit factor of every quantity in the header ``names``."""
    found: dict[str, tuple[int, float]] = {}
    for k, raw in enumerate(names):
        name = raw.strip()
        if name in QUANTITIES:
            raise ParameterError(f"{where}: column {name!r} has no unit: name it {name}_m (or {name}_mm)")
        quantity, _, unit = name.rpartition("_")
        if quantity not in QUANTITIES:
            continue
        if unit not in UNITS:
            raise ParameterError(f"{where}: column {name!r} has the unit {unit!r}: allowed are "
                                 + ", ".join(f"{quantity}_{u}" for u in UNITS))
        if quantity in found:
            raise ParameterError(f"{where}: column {name!r}: {quantity} is given twice")
        found[quantity] = (k, UNITS[unit])
    missing = [q for q in REQUIRED if q not in found]
    if missing:
        raise ParameterError(f"{where}: missing column {missing[0]}_m (the header has "
                             f"{', '.join(n.strip() for n in names)}; required: x_m, contact_wire_height_m, "
                             f"stagger_m)")
    return found


def _value(cells: list[str], column: tuple[int, float], name: str, where: str) -> float:
    """The number in ``cells`` at ``column``, in metres; a ParameterError unless it is a finite number."""
    text = cells[column[0]].strip()
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"{where}: {name} = {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ParameterError(f"{where}: {name} = {text!r} is not a finite number")
    return value * column[1]


def _data_lines(path: Path) -> list[tuple[int, list[str]]]:
    """The non-blank, non-comment lines of the CSV file ``path`` with their line numbers, split into cells."""
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: a spreadsheet's byte order mark is no header
    except FileNotFoundError:
        raise ParameterError(f"measurement file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"cannot read measurement file {path}: {err}") from None
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((number, next(csv.reader([line]))))
    return out


def read_measured_geometry(path: str | Path) -> MeasuredGeometry:
    """Read and check a measurement file (format: module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    MeasuredGeometry

    Raises
    ------
    ParameterError
        Naming the file, the row and what is wrong: a missing file, a missing column or a column without its
        unit, a row with too few cells, a cell that is not a finite number, ``x_m`` not increasing, fewer
        than two samples.
    """
    file = Path(path)
    lines = _data_lines(file)
    if not lines:
        raise ParameterError(f"{file}: no header row (the file is empty)")
    columns = _header(lines[0][1], f"{file}, row {lines[0][0]} (the header)")
    values: dict[str, list[float]] = {q: [] for q in columns}
    rows: list[int] = []
    for number, cells in lines[1:]:
        where = f"{file}, row {number}"
        if len(cells) < len(lines[0][1]):
            raise ParameterError(f"{where}: {len(cells)} cells, the header names {len(lines[0][1])}")
        for quantity, column in columns.items():
            values[quantity].append(_value(cells, column, lines[0][1][column[0]].strip(), where))
        if len(rows) and values["x"][-1] <= values["x"][-2]:
            raise ParameterError(f"{where}: x = {values['x'][-1]:g} m is not greater than the row before's "
                                 f"{values['x'][-2]:g} m (rows must be in increasing x)")
        rows.append(number)
    if len(rows) < 2:
        raise ParameterError(f"{file}: {len(rows)} samples; at least 2 needed")
    arrays = {q: np.array(v) for q, v in values.items()}
    return MeasuredGeometry(str(file), np.array(rows), arrays["x"], arrays["contact_wire_height"],
                            arrays["stagger"], arrays.get("messenger_height"))


def check_on_line(geometry: MeasuredGeometry, line: LineParams) -> None:
    """Refuse samples that cannot be of ``line``: off its extent along the track, a height outside 3-8 m (the
    line's range), a stagger beyond 3 m, a messenger not above the contact wire.

    Raises
    ------
    ParameterError
        Naming the file, the first such row and what is wrong.
    """
    g = geometry
    start, end = line.start_m, line.start_m + line.length_m
    checks: list[tuple[np.ndarray, Callable[[int], str]]] = [
        ((g.x_m < start) | (g.x_m > end),
         lambda i: f"x = {g.x_m[i]:g} m is off the line {line.name!r} (its supports span {start:g} .. {end:g} m "
                   "along the track)"),
        ((g.contact_wire_height_m < 3.0) | (g.contact_wire_height_m > 8.0),
         lambda i: f"contact wire height {g.contact_wire_height_m[i]:g} m is off the line: allowed 3 .. 8 m"),
        (np.abs(g.stagger_m) > 3.0, lambda i: f"stagger {g.stagger_m[i]:g} m is off the line: allowed -3 .. 3 m"),
    ]
    if g.messenger_height_m is not None:
        checks.append((g.messenger_height_m <= g.contact_wire_height_m,
                       lambda i: f"messenger height {g.messenger_height_m[i]:g} m is not above the contact wire's "  # type: ignore[index]
                                 f"{g.contact_wire_height_m[i]:g} m"))
    for bad, text in checks:
        if bad.any():
            i = int(np.argmax(bad))
            raise ParameterError(f"{g.file}, row {g.row[i]}: {text(i)}")


def interpolation_matrix(x_nodes_m: np.ndarray, x_m: np.ndarray) -> sp.csr_matrix:
    """Linear interpolation between nodes as a matrix: ``(W f)_i`` is f at ``x_m[i]``.

    Parameters
    ----------
    x_nodes_m : ndarray (n,)
        Node positions, increasing (m).
    x_m : ndarray (k,)
        Where to interpolate, inside ``[x_nodes_m[0], x_nodes_m[-1]]`` (m).

    Returns
    -------
    scipy.sparse.csr_matrix (k, n)
    """
    k = np.clip(np.searchsorted(x_nodes_m, x_m, side="right") - 1, 0, len(x_nodes_m) - 2)
    f = (x_m - x_nodes_m[k]) / (x_nodes_m[k + 1] - x_nodes_m[k])
    rows = np.arange(len(x_m))
    return sp.csr_matrix((np.concatenate([1.0 - f, f]), (np.concatenate([rows, rows]), np.concatenate([k, k + 1]))),
                         shape=(len(x_m), len(x_nodes_m)))


def near(x_points_m: np.ndarray, x_samples_m: np.ndarray, distance_m: float) -> np.ndarray:
    """Whether a sample lies within ``distance_m`` of each point (bool, (n,)); samples increasing."""
    k = np.searchsorted(x_samples_m, x_points_m)
    before = np.abs(x_points_m - x_samples_m[np.clip(k - 1, 0, len(x_samples_m) - 1)])
    after = np.abs(x_samples_m[np.clip(k, 0, len(x_samples_m) - 1)] - x_points_m)
    return np.minimum(before, after) <= distance_m


def fit_heights(operator: sp.spmatrix, target_m: np.ndarray, prior_m: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Least-squares unknowns ``h`` of ``operator h = target`` with the entries not ``free`` held at ``prior_m``
    and a pull of :data:`REGULARIZATION` towards ``prior_m`` on the free ones (module docstring).

    Parameters
    ----------
    operator : sparse (k, n)
        What the samples see of each unknown (``W B``).
    target_m : ndarray (k,)
        The samples less the part that does not depend on the unknowns (m).
    prior_m : ndarray (n,)
        Design values (m): the value of each unknown that is not free, the regularization's target of the others.
    free : ndarray (n,) bool
        The unknowns the samples determine.

    Returns
    -------
    ndarray (n,)
        The fitted values (m).
    """
    a = sp.csc_matrix(operator)
    h = prior_m.astype(float).copy()
    if not free.any():
        return h
    rhs = target_m - a[:, ~free] @ prior_m[~free]
    af = a[:, free]
    normal = (af.T @ af).toarray() + REGULARIZATION**2 * np.eye(int(free.sum()))
    h[free] = np.linalg.solve(normal, af.T @ rhs + REGULARIZATION**2 * prior_m[free])
    return h


def hat_matrix(s_m: np.ndarray, attach: np.ndarray) -> sp.csr_matrix:
    """Linear interpolation of node values from the attachments' (nodes ``attach``, increasing, the first and
    the last node among them) in the coordinate ``s_m`` (n,): a sparse (n, len(attach)) matrix."""
    n = len(s_m)
    k = np.clip(np.searchsorted(attach, np.arange(n), side="right") - 1, 0, len(attach) - 2)
    a, b = attach[k], attach[k + 1]
    f = (s_m - s_m[a]) / (s_m[b] - s_m[a])
    rows = np.arange(n)
    return sp.csr_matrix((np.concatenate([1.0 - f, f]), (np.concatenate([rows, rows]), np.concatenate([k, k + 1]))),
                         shape=(n, len(attach)))


def affine_basis(function: Callable[[np.ndarray], np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """``f(0)`` and the matrix ``A`` of an affine function ``f(h) = A h + f(0)`` of ``n`` unknowns, probed at the
    unit vectors."""
    zero = function(np.zeros(n))
    columns = [function(np.eye(n)[j]) - zero for j in range(n)]
    return zero, np.stack(columns, axis=1)


def stagger_design_matrix(x_samples_m: np.ndarray, x_supports_m: np.ndarray, centre_m: Callable[[np.ndarray], np.ndarray],
                          lateral: Callable[[np.ndarray], np.ndarray]) -> tuple[sp.csr_matrix, np.ndarray]:
    """The contact wire's offset from the track at the samples as an affine function of the staggers at the
    supports: ``d = S y + v`` (module docstring).

    The wire is at ``(1 - f) (c_a + y_a n_a) + f (c_b + y_b n_b)`` at the fraction ``f`` of its span (``c`` the
    centre line, ``n`` its horizontal left normal at the supports ``a`` and ``b``); its offset at a sample is
    that point less ``c`` there, along ``n`` there.

    Parameters
    ----------
    x_samples_m, x_supports_m : ndarray (k,), (n_sup,)
        Positions along the track (m).
    centre_m, lateral : callable
        The track's centre line point (m) and horizontal left normal at positions along it, each (m, 3).

    Returns
    -------
    S : scipy.sparse.csr_matrix (k, n_sup)
    v : ndarray (k,)
        The offset with zero staggers (m): the chord's versine on a curve, zero on straight track.
    """
    k = np.clip(np.searchsorted(x_supports_m, x_samples_m, side="right") - 1, 0, len(x_supports_m) - 2)
    f = (x_samples_m - x_supports_m[k]) / (x_supports_m[k + 1] - x_supports_m[k])
    c_sup, n_sup = centre_m(x_supports_m), lateral(x_supports_m)
    c, n = centre_m(x_samples_m), lateral(x_samples_m)
    wa = (1.0 - f) * np.einsum("ij,ij->i", n_sup[k], n)
    wb = f * np.einsum("ij,ij->i", n_sup[k + 1], n)
    v = np.einsum("ij,ij->i", (1.0 - f)[:, None] * c_sup[k] + f[:, None] * c_sup[k + 1] - c, n)
    rows = np.arange(len(x_samples_m))
    s = sp.csr_matrix((np.concatenate([wa, wb]), (np.concatenate([rows, rows]), np.concatenate([k, k + 1]))),
                      shape=(len(x_samples_m), len(x_supports_m)))
    return s, v


@dataclass(frozen=True)
class MeasuredLine:
    """What form-finding made of a line's measurement.

    Attributes
    ----------
    geometry : MeasuredGeometry
    undetermined_droppers : ndarray (m,) int
        Indices (into the line's droppers, in order along it) of the droppers no sample determines: they
        keep their design lengths.
    undetermined_supports : ndarray (j,) int
        Supports whose height no sample determines: they keep their design heights.
    design_dropper_length_m : ndarray (n_d,)
        The dropper lengths of the line's design (without the measurement), to compare with the fitted ones.
    fitted_height_m : ndarray (n,)
        The form-found contact wire's height at every sample (m).
    """

    geometry: MeasuredGeometry
    undetermined_droppers: np.ndarray
    undetermined_supports: np.ndarray
    design_dropper_length_m: np.ndarray
    fitted_height_m: np.ndarray


def _stretches(bad: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) of every run of True in ``bad``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _stretch_messages(x_m: np.ndarray, size: np.ndarray, bad: np.ndarray, text: Callable[[float, float, float, float], str],
                      what: str) -> list[str]:
    """One message per stretch of ``bad`` samples, at its largest ``|size|``, then one for the rest."""
    out = []
    runs = _stretches(bad)
    for a, b in runs[:MAX_WARNINGS]:
        k = a + int(np.argmax(np.abs(size[a:b])))
        out.append(text(float(x_m[k]), float(size[k]), float(x_m[a]), float(x_m[b - 1])))
    if len(runs) > MAX_WARNINGS:
        rest = runs[MAX_WARNINGS:]
        out.append(f"{len(rest)} more stretches of {what}, from {x_m[rest[0][0]]:.2f} m to {x_m[rest[-1][1] - 1]:.2f} m")
    return out


def contradictions(line: LineParams, fit: MeasuredLine, dropper_x_m: np.ndarray) -> list[str]:
    """The warnings of a measured line (module docstring): heights off the fitted wire, staggers beyond the
    limit, droppers the data cannot determine; each with its position (m along the track) and size."""
    assert line.measured is not None
    g, name = fit.geometry, line.name
    tol, limit = line.measured.height_tolerance_m, line.measured.stagger_limit_m
    residual = g.contact_wire_height_m - fit.fitted_height_m
    out = _stretch_messages(g.x_m, residual, np.abs(residual) > tol, lambda x, r, a, b: (
        f"line {name!r}: the measured contact wire height at {x:.2f} m along the track is {1e3 * abs(r):.1f} mm "
        f"{'above' if r > 0 else 'below'} the form-found wire (more than height_tolerance_m = {1e3 * tol:g} mm "
        f"from {a:.2f} to {b:.2f} m, in {g.file}): a height the droppers cannot give (a step or kink between "
        "two attachments); the fit keeps the wire a taut string"), "heights off the form-found wire")
    out += _stretch_messages(g.x_m, g.stagger_m, np.abs(g.stagger_m) > limit, lambda x, y, a, b: (
        f"line {name!r}: the measured stagger at {x:.2f} m along the track is {y:+.3f} m, beyond stagger_limit_m = "
        f"{limit:g} m (from {a:.2f} to {b:.2f} m, in {g.file})"), "staggers beyond the limit")
    if len(fit.undetermined_droppers):
        xs = ", ".join(f"{x:.2f}" for x in dropper_x_m[fit.undetermined_droppers][:20])
        more = len(fit.undetermined_droppers) - 20
        out.append(f"line {name!r}: {len(fit.undetermined_droppers)} droppers have no measured sample within "
                   f"max_distance_m = {line.measured.max_distance_m:g} m and keep their design lengths: at {xs}"
                   + (f" and {more} more" if more > 0 else "") + " m along the track")
    return out


def per_span_errors(x_m: np.ndarray, error_m: np.ndarray, x_supports_m: np.ndarray) -> list[dict[str, float]]:
    """rms and largest ``|error|`` (mm) of the samples of every span that has any: ``{"span", "rms_mm", "max_mm"}``
    (span 0 from the first support)."""
    span = np.clip(np.searchsorted(np.asarray(x_supports_m), x_m, side="right") - 1, 0, len(x_supports_m) - 2)
    out = []
    for k in np.unique(span):
        e = error_m[span == k]
        out.append({"span": int(k), "rms_mm": float(1e3 * np.sqrt(np.mean(e**2))), "max_mm": float(1e3 * np.max(np.abs(e)))})
    return out
