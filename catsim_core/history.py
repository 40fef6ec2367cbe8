"""The time history of a passage: typed arrays per pantograph, OCL and panhead part, and the channel table.

:class:`PassageHistory` is what a run records: the time axis and one array per quantity with explicit axes
(time, pantograph, OCL, panhead part; supports; droppers). Statistics, contact intervals and plots index
these arrays; nothing downstream of the recorder parses a name.

Names with units are made in one place, from one table, :data:`CHANNELS`: each :class:`ChannelSpec` gives a
quantity's name stem, unit, description and how to take its array from the history. :func:`named_channels`
expands the table over the history's pantographs, OCLs, supports and droppers into the columns of
``timeseries.csv`` (``pan1.contact_force_N``, ``pan1.main.horn_force_N``, ``support3.uplift_m``,
``side.dropper4.force_N``, ...) and its sidecar; the CatenaryPantograph FMU (``fmu_src``) takes the names
and units of its outputs that are recorded channels from the same specifications (its structured names
are prefix and stem, without the unit that :meth:`ChannelSpec.column_name` adds).

Conventions: heights are above rail level, forces in N positive pressing wire and panhead together, gaps
wire minus strip along the contact normal (negative: penetration), uplifts from the static state; NaN marks
a quantity that does not exist at a sample (no wire crosses the panhead).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from catsim_core.results import Channel, TimeHistory

__all__ = ["CHANNELS", "PARTS", "ChannelSpec", "PassageHistory", "named_channels"]

PARTS = ("strip", "horn")
"""The kinds of panhead part, in the order of the last axis of :attr:`PassageHistory.part_force_N`."""


@dataclass(frozen=True)
class PassageHistory:
    """What a run records at every step ``t = n dt``, n = 0 .. n_steps, as arrays with explicit axes.

    Shapes use n_t time samples, n_p pantographs, n_l OCLs, n_sup supports and n_d droppers (both all OCLs',
    the main OCL's first).

    Attributes
    ----------
    t_s : ndarray, shape (n_t,)
        Time of each sample in s.
    pantographs : tuple of str, length n_p
        Name of each pantograph, in scenario order.
    lines : tuple of str, length n_l
        Result-name key of each OCL (``model.line_names``), the main OCL first.
    support_x_m : ndarray, shape (n_sup,)
        Running coordinate of each support (steady arm) of every OCL in m, the main OCL's first.
    dropper_x_m : ndarray, shape (n_d,)
        Running coordinate of each dropper in m.
    dropper_line : ndarray of int, shape (n_d,)
        Index into ``lines`` of each dropper's OCL (non-decreasing).
    position_m : ndarray, shape (n_t, n_p)
        Position of each pantograph along the line in m.
    contact_force_N : ndarray, shape (n_t, n_p)
        Total contact force on each pantograph in N, all OCLs and panhead parts, unfiltered.
    in_contact : ndarray of bool, shape (n_t, n_p)
        Whether that contact force is positive.
    contact_point_m : ndarray, shape (n_t, n_p, 3)
        Contact point carrying the largest force (x running, y lateral, z height) in m; NaN when no wire
        crosses the panhead.
    panhead_height_m : ndarray, shape (n_t, n_p)
        Height of the collector strips (panhead reference point) in m.
    gap_m : ndarray, shape (n_t, n_p)
        Smallest gap of each pantograph's contact pairs in m.
    line_contact_force_N : ndarray, shape (n_t, n_p, n_l)
        Contact force per pantograph and OCL in N, strips and horns.
    line_contact_height_m, line_gap_m : ndarray, shape (n_t, n_p, n_l)
        Height of the OCL's contact wire where it crosses the panhead and its gap there in m; NaN when it
        does not cross the panhead.
    part_force_N : ndarray, shape (n_t, n_p, n_l, 2)
        Contact force per pantograph, OCL and kind of panhead part (:data:`PARTS`: 0 strips, 1 horns) in N.
    support_uplift_m : ndarray, shape (n_t, n_sup)
        Contact wire uplift at each support from the static state in m.
    dropper_force_N : ndarray, shape (n_t, n_d)
        Force in each dropper in N (0 when slack).
    n_slack : ndarray of int, shape (n_t,)
        Number of slack droppers.
    support_line : ndarray of int, shape (n_sup,), optional
        Index into ``lines`` of each support's OCL (non-decreasing); default: all the main OCL's.

    Raises
    ------
    ValueError
        If an array does not have the shape its axes give.

    Notes
    -----
    The arrays are made read-only (not copied), so a history does not change after it is built.
    """

    t_s: NDArray[np.float64]
    pantographs: tuple[str, ...]
    lines: tuple[str, ...]
    support_x_m: NDArray[np.float64]
    dropper_x_m: NDArray[np.float64]
    dropper_line: NDArray[np.intp]
    position_m: NDArray[np.float64]
    contact_force_N: NDArray[np.float64]
    in_contact: NDArray[np.bool_]
    contact_point_m: NDArray[np.float64]
    panhead_height_m: NDArray[np.float64]
    gap_m: NDArray[np.float64]
    line_contact_force_N: NDArray[np.float64]
    line_contact_height_m: NDArray[np.float64]
    line_gap_m: NDArray[np.float64]
    part_force_N: NDArray[np.float64]
    support_uplift_m: NDArray[np.float64]
    dropper_force_N: NDArray[np.float64]
    n_slack: NDArray[np.intp]
    support_line: NDArray[np.intp] | None = None

    def __post_init__(self) -> None:
        n_t, n_p, n_l = len(self.t_s), len(self.pantographs), len(self.lines)
        n_sup, n_d = len(self.support_x_m), len(self.dropper_x_m)
        if self.support_line is None:  # every support the main OCL's
            object.__setattr__(self, "support_line", np.zeros(n_sup, dtype=np.intp))
        lines = np.asarray(self.support_line)
        if lines.shape == (n_sup,) and n_sup and (np.any(np.diff(lines) < 0) or lines.min() < 0 or lines.max() >= n_l):
            raise ValueError(f"PassageHistory.support_line must be OCL indices 0 .. {n_l - 1} in non-decreasing "
                             f"order, got {lines.tolist()}")
        shapes = {
            "t_s": (n_t,), "support_x_m": (n_sup,), "support_line": (n_sup,), "dropper_x_m": (n_d,),
            "dropper_line": (n_d,),
            "position_m": (n_t, n_p), "contact_force_N": (n_t, n_p), "in_contact": (n_t, n_p),
            "contact_point_m": (n_t, n_p, 3), "panhead_height_m": (n_t, n_p), "gap_m": (n_t, n_p),
            "line_contact_force_N": (n_t, n_p, n_l), "line_contact_height_m": (n_t, n_p, n_l),
            "line_gap_m": (n_t, n_p, n_l), "part_force_N": (n_t, n_p, n_l, len(PARTS)),
            "support_uplift_m": (n_t, n_sup), "dropper_force_N": (n_t, n_d), "n_slack": (n_t,),
        }
        for f in fields(self):
            if f.name not in shapes:
                continue
            values = np.asarray(getattr(self, f.name))
            if values.shape != shapes[f.name]:
                raise ValueError(f"PassageHistory.{f.name} has shape {values.shape}, expected {shapes[f.name]} "
                                 f"(n_t={n_t}, n_p={n_p}, n_l={n_l}, n_sup={n_sup}, n_d={n_d})")
            values.flags.writeable = False
            object.__setattr__(self, f.name, values)

    def parts_resolved(self, pantograph: int) -> bool:
        """Whether the contact of ``pantograph`` (index) needs telling apart by OCL and panhead part.

        True with several OCLs or when a horn of its panhead carried force during the run; otherwise its
        total contact force is all on the one OCL's strips, and ``timeseries.csv`` has no per-OCL columns
        for it.
        """
        return len(self.lines) > 1 or bool(self.part_force_N[:, pantograph, :, 1].any())

    def dropper_index_in_line(self) -> NDArray[np.intp]:
        """Index of each dropper within its OCL (``k`` of ``dropper{k}``), shape (n_d,)."""
        return _index_in_line(self.dropper_line)

    def support_index_in_line(self) -> NDArray[np.intp]:
        """Index of each support within its OCL (``k`` of ``support{k}``), shape (n_sup,)."""
        return _index_in_line(np.asarray(self.support_line))


def _index_in_line(lines: NDArray[np.intp]) -> NDArray[np.intp]:
    """Each item's index among those of its OCL, for ``lines`` (the OCL of each item) non-decreasing."""
    return np.arange(len(lines)) - np.searchsorted(lines, lines, side="left")


Scope = Literal["pantograph", "pantograph_line", "support", "dropper", "droppers"]
"""What one instance of a channel belongs to, and so the axes after time of its array:
``"pantograph"`` (n_p,), ``"pantograph_line"`` (n_p, n_l), ``"support"`` (n_sup,), ``"dropper"`` (n_d,),
``"droppers"`` (none: one channel for all droppers)."""


@dataclass(frozen=True)
class ChannelSpec:
    """One recorded quantity: its name stem, unit, meaning and where it is in a :class:`PassageHistory`.

    Attributes
    ----------
    scope : {"pantograph", "pantograph_line", "support", "dropper", "droppers"}
        What each instance belongs to (see :data:`Scope`); the instance's name prefix says which one:
        ``pan1.``, ``pan1.main.``, ``support3.``, ``dropper4.`` or ``side.dropper4.``, ``dropper.``.
    quantity : str
        Name stem, e.g. ``"contact_force"``; the FMU's structured names are prefix and stem.
    unit : str
        SI unit symbol, ``"1"`` for a count or a flag.
    description : str
        Meaning, a :meth:`str.format` template over the instance's labels: ``pantograph`` (its name),
        ``line`` (the OCL's key), ``k`` (support index or dropper index within its OCL), ``x_m``
        (dropper position in m).
    values : callable
        ``values(history)``: the array of every instance, shape (n_t, *axes of ``scope``).
    """

    scope: Scope
    quantity: str
    unit: str
    description: str
    values: Callable[[PassageHistory], NDArray[Any]]

    def column_name(self, prefix: str) -> str:
        """The column name of the instance with ``prefix``: prefix, stem and, unless dimensionless, unit
        (``pan1.`` + ``contact_force`` + ``_N``; ``pan1.`` + ``in_contact``)."""
        return f"{prefix}{self.quantity}" + ("" if self.unit == "1" else f"_{self.unit}")


CHANNELS: tuple[ChannelSpec, ...] = (
    ChannelSpec("pantograph", "position", "m", "{pantograph}: position along the line", lambda h: h.position_m),
    ChannelSpec("pantograph", "contact_force", "N", "{pantograph}: contact force (unfiltered)",
                lambda h: h.contact_force_N),
    ChannelSpec("pantograph", "in_contact", "1", "{pantograph}: 1 while the contact force is positive",
                lambda h: h.in_contact),
    ChannelSpec("pantograph", "contact_x", "m", "{pantograph}: contact point, global X (the running coordinate on a track "
                "laid straight along X)",
                lambda h: h.contact_point_m[..., 0]),
    ChannelSpec("pantograph", "contact_y", "m", "{pantograph}: contact point, global Y (the stagger on a track laid "
                "straight along X at y = 0)",
                lambda h: h.contact_point_m[..., 1]),
    ChannelSpec("pantograph", "contact_height", "m", "{pantograph}: contact point, global Z (its height above rail on a "
                "level track at z = 0)",
                lambda h: h.contact_point_m[..., 2]),
    ChannelSpec("pantograph", "panhead_height", "m", "{pantograph}: collector strip height above rail",
                lambda h: h.panhead_height_m),
    ChannelSpec("pantograph", "gap", "m",
                "{pantograph}: wire minus strip along the contact normal (negative: penetration)",
                lambda h: h.gap_m),
    ChannelSpec("pantograph_line", "contact_force", "N", "{pantograph}: contact force on the {line} contact wire",
                lambda h: h.line_contact_force_N),
    ChannelSpec("pantograph_line", "strip_force", "N", "{pantograph}: part of it on the collector strips",
                lambda h: h.part_force_N[..., 0]),
    ChannelSpec("pantograph_line", "horn_force", "N", "{pantograph}: part of it on the horns",
                lambda h: h.part_force_N[..., 1]),
    ChannelSpec("pantograph_line", "contact_height", "m",
                "{pantograph}: height of the {line} wire where it crosses the panhead (NaN when it does not)",
                lambda h: h.line_contact_height_m),
    ChannelSpec("pantograph_line", "gap", "m",
                "{pantograph}: gap to the {line} wire (NaN when it does not cross the panhead)",
                lambda h: h.line_gap_m),
    ChannelSpec("support", "uplift", "m", "contact wire uplift of {line} at its support {k} (steady arm, "
                "{x_m:.2f} m) from static", lambda h: h.support_uplift_m),
    ChannelSpec("dropper", "force", "N", "force in the dropper at {x_m:.2f} m (0 when slack)",
                lambda h: h.dropper_force_N),
    ChannelSpec("droppers", "n_slack", "1", "number of slack droppers", lambda h: h.n_slack),
)
"""Every recorded quantity, in column order within its scope."""


def named_channels(history: PassageHistory) -> TimeHistory:
    """The columns of ``timeseries.csv``: :data:`CHANNELS` expanded over the history's instances.

    Column order: for each pantograph its ``pan{i}.*`` columns, then, when :meth:`PassageHistory.parts_resolved`,
    its ``pan{i}.{line}.*`` columns OCL by OCL; then ``support{k}.uplift_m`` for the main OCL and
    ``{line}.support{k}.uplift_m`` for the others; then every dropper's force, ``dropper{k}.force_N`` for the
    main OCL and ``{line}.dropper{k}.force_N`` for the others; then
    ``dropper.n_slack``.

    Parameters
    ----------
    history : PassageHistory

    Returns
    -------
    TimeHistory
        One channel per instance, named by :meth:`ChannelSpec.column_name`, with its unit and description.
    """
    by_scope: dict[str, list[ChannelSpec]] = {}
    for spec in CHANNELS:
        by_scope.setdefault(spec.scope, []).append(spec)
    out: dict[str, tuple[Channel, NDArray[Any]]] = {}

    def add(scope: Scope, prefix: str, index: tuple[int, ...], **labels: object) -> None:
        for spec in by_scope.get(scope, ()):
            name = spec.column_name(prefix)
            key: tuple[slice | int, ...] = (slice(None), *index)
            out[name] = (Channel(name, spec.unit, spec.description.format(**labels)), spec.values(history)[key])

    for i, pantograph in enumerate(history.pantographs):
        add("pantograph", f"pan{i + 1}.", (i,), pantograph=pantograph)
        if history.parts_resolved(i):
            for li, line in enumerate(history.lines):
                add("pantograph_line", f"pan{i + 1}.{line}.", (i, li), pantograph=pantograph, line=line)
    for j, (li, k) in enumerate(zip(np.asarray(history.support_line), history.support_index_in_line())):
        add("support", f"support{k}." if li == 0 else f"{history.lines[li]}.support{k}.", (j,), k=int(k),
            line=history.lines[li], x_m=float(history.support_x_m[j]))
    for j, (li, k) in enumerate(zip(history.dropper_line, history.dropper_index_in_line())):
        line_prefix = "" if li == 0 else f"{history.lines[li]}."
        add("dropper", f"{line_prefix}dropper{k}.", (j,), k=int(k), x_m=float(history.dropper_x_m[j]))
    add("droppers", "dropper.", ())
    return TimeHistory(history.t_s, out)
