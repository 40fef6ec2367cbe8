"""Track alignment: plan geometry, vertical profile and cant, and the track frame along the track.

The alignment is the boundary condition of the pantograph base trajectory and the reference for placing
OCL supports (Koyama et al. 2021, sec. 2: "the running trajectory of the base point of the pantograph is
calculated from the track conditions in advance"). Parameters come from a TOML table (:class:`TrackParams`);
:meth:`Alignment.from_params` builds an immutable :class:`Alignment` whose methods are vectorised in ``s``.

Axes and coordinate
-------------------
Global X, Y (left of a train running along +X), Z up, in m. ``s`` is the distance along the track
centreline *in plan* (horizontal arc length), 0 at ``origin_m``; it is the coordinate of every method.

Plan geometry (horizontal elements)
-----------------------------------
Heading ``theta`` is the angle of the tangent counter-clockwise from +X; curvature ``kappa = d theta / d s``
is signed, **positive when the track curves to the left** (toward +Y of the track), i.e. a circle of
positive ``radius_m`` turns counter-clockwise. In an element of length ``L`` starting at heading
``theta0`` with curvatures ``k0`` and ``k1`` at its ends, at local distance ``u``::

    kappa(u) = k0 + (k1 - k0) u / L
    theta(u) = theta0 + k0 u + (k1 - k0) u^2 / (2 L)
    x(u) = x0 + int_0^u cos theta,   y(u) = y0 + int_0^u sin theta

A straight (``k0 = k1 = 0``) and a circle (``k0 = k1 = 1/R``) are evaluated in closed form, as a chord of
length ``2 sin(k u / 2) / k`` in the direction ``theta0 + k u / 2``; a clothoid (curvature linear in s,
from ``1/start_radius_m`` to ``1/end_radius_m``) by 8-point Gauss-Legendre quadrature on fixed
sub-intervals of at most 20 m whose end points are precomputed (error far below 1e-9 m, since ``|k| <=
1/50 m^-1``). Each element starts where the previous one ends, with its heading, so the plan is G1
continuous by construction; a clothoid's end radii must equal those of its neighbours (checked), so
transitions are curvature continuous too.

Vertical profile
----------------
Stretches of constant gradient ``g_i = gradient_permille / 1000 = dz/ds`` joined, at each change of
gradient ``s_j``, by a parabolic vertical curve of radius ``R_v`` centred on ``s_j``: over
``|s - s_j| <= T_j = R_v |g_{j+1} - g_j| / 2`` the gradient varies linearly and ``d2z/ds2 = +-1/R_v``
(positive in a sag, negative on a crest); this is the usual railway approximation of a circular curve.
Hence ``z(s) = z0 + g_0 s + sum_j (g_{j+1} - g_j) F_j(s)`` with ``F_j = 0`` before the curve,
``(s - s_j + T_j)^2 / (4 T_j)`` inside and ``s - s_j`` after it.

Cant
----
Cant ``c(s) >= 0`` (m) is the height of the higher rail above the lower one, ramped linearly in each cant
element; it is continuous along the track (checked). **Positive cant raises the rail on the outside of
the curve** the point lies in, so the track frame tilts toward the centre of curvature; on a straight
(``kappa = 0``) positive cant raises the right rail and tilts the frame toward +Y (left). The signed roll
angle is::

    phi(s) = sigma(s) asin(c(s) / b),   sigma = +1 where kappa >= 0, -1 where kappa < 0,

with ``b = cant_reference_m`` the distance between the rail contact points; ``phi > 0`` leans the frame's
vertical toward the left (+l). Where the curve direction reverses the cant must be 0 (checked). The roll
is about the centreline at rail level (the point :meth:`Alignment.point` returns).

Track frame
-----------
:meth:`Alignment.frame` returns rotation matrices whose columns are ``t, l, n``: the unit tangent
``t = (cos theta, sin theta, g) / sqrt(1 + g^2)`` including the gradient, the horizontal left normal
``l = (-sin theta, cos theta, 0)`` and ``n = t x l`` (up). With cant the frame is rolled about ``t``::

    l' = l cos phi - n sin phi,   n' = n cos phi + l sin phi,

which is the car body / pantograph base frame; ``n' = t x l'`` still holds and ``det = +1``.

Positions ``s`` outside ``[0, length_m]`` (beyond a tolerance of 1e-9 m, within which they are clipped)
raise :class:`~catsim_core.params.ParameterError`, a ``ValueError``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from catsim_core.params import ParameterError, load_dataclass, param, parameter_error

__all__ = [
    "Alignment",
    "CantElement",
    "HorizontalElement",
    "TrackParams",
    "VerticalElement",
    "straight_track",
]

MIN_RADIUS_M = 50.0
S_TOLERANCE_M = 1e-9
_CLOTHOID_SUBINTERVAL_M = 20.0
_GAUSS_POINTS = 8
_PROJECT_SAMPLE_M = 1.0
_CANT_ZERO_M = 1e-6

Array = NDArray[np.float64]


def _curvature_of(radius_m: float | None) -> float:
    """Curvature 1/R (1/m) of a signed radius; None or 0 means straight."""
    return 0.0 if radius_m is None or radius_m == 0.0 else 1.0 / radius_m


def _radius_text(curvature_1_m: float) -> str:
    return "straight (0 or absent)" if curvature_1_m == 0.0 else f"{1.0 / curvature_1_m:g} m"


def _missing(key: str, allowed: str) -> ParameterError:
    """Error for a field a check needs but that was not given (message starts with the key)."""
    return ParameterError(f"{key} is missing: {allowed}", key=key)


@dataclass(frozen=True, kw_only=True)
class HorizontalElement:
    """One element of the plan: a straight, a circular arc or a clothoid (transition curve).

    Radii are signed: positive curves to the left (+Y side of the track), negative to the right.
    """

    kind: Literal["straight", "circle", "clothoid"] = param(doc="element type")
    length_m: float = param(unit="m", min=0.0, min_exclusive=True, doc="length along the track in plan")
    radius_m: float | None = param(None, unit="m", doc="circle radius, signed (positive curves to the left)")
    start_radius_m: float | None = param(None, unit="m",
                                         doc="clothoid radius at its start, signed; 0 or absent = straight")
    end_radius_m: float | None = param(None, unit="m",
                                       doc="clothoid radius at its end, signed; 0 or absent = straight")

    def check(self) -> None:
        radius_rule = f'|radius| >= {MIN_RADIUS_M:g} m, signed (positive curves to the left)'
        not_here = {"straight": ("radius_m", "start_radius_m", "end_radius_m"),
                    "circle": ("start_radius_m", "end_radius_m"), "clothoid": ("radius_m",)}[self.kind]
        for key in not_here:
            if getattr(self, key) is not None:
                applies = 'kind = "circle"' if key == "radius_m" else 'kind = "clothoid"'
                raise parameter_error(key, getattr(self, key), "m",
                                      f'absent for kind = "{self.kind}" ({key} applies to {applies})')
        if self.kind == "circle":
            if self.radius_m is None:
                raise _missing("radius_m", f'kind = "circle" needs a radius with {radius_rule}')
            if not abs(self.radius_m) >= MIN_RADIUS_M:
                raise parameter_error("radius_m", self.radius_m, "m", radius_rule, doc="circle radius")
        if self.kind == "clothoid":
            if _curvature_of(self.start_radius_m) == 0.0 and _curvature_of(self.end_radius_m) == 0.0:
                raise _missing("start_radius_m", 'kind = "clothoid" needs start_radius_m or end_radius_m (or '
                               f'both) nonzero, with {radius_rule}; 0 or absent means straight')
            for key in ("start_radius_m", "end_radius_m"):
                r = getattr(self, key)
                if r is not None and r != 0.0 and not abs(r) >= MIN_RADIUS_M:
                    raise parameter_error(key, r, "m", f"0 or absent (straight), or {radius_rule}")

    @property
    def curvatures_1_m(self) -> tuple[float, float]:
        """Plan curvature at the element's start and end (1/m, signed, positive left)."""
        if self.kind == "circle":
            k = _curvature_of(self.radius_m)
            return k, k
        if self.kind == "clothoid":
            return _curvature_of(self.start_radius_m), _curvature_of(self.end_radius_m)
        return 0.0, 0.0


@dataclass(frozen=True, kw_only=True)
class VerticalElement:
    """A stretch of constant gradient of the vertical profile."""

    length_m: float = param(unit="m", min=0.0, min_exclusive=True, doc="length along the track in plan")
    gradient_permille: float = param(0.0, unit="permille", min=-80.0, max=80.0,
                                     doc="rise per 1000 m of plan distance s")

    @property
    def gradient(self) -> float:
        """Gradient dz/ds (-)."""
        return self.gradient_permille / 1000.0


@dataclass(frozen=True, kw_only=True)
class CantElement:
    """A stretch of the cant profile, ramped linearly from its start to its end value."""

    length_m: float = param(unit="m", min=0.0, min_exclusive=True, doc="length along the track in plan")
    start_cant_m: float = param(0.0, unit="m", min=0.0, max=0.2,
                                doc="cant at the start (outer rail raised; on a straight the right rail)")
    end_cant_m: float = param(0.0, unit="m", min=0.0, max=0.2, doc="cant at the end")


@dataclass(frozen=True, kw_only=True)
class TrackParams:
    """A track: plan elements, vertical profile and cant, all measured along s from ``origin_m``.

    The vertical and cant elements, when given, must cover the horizontal length (any excess is unused).
    As a TOML table (here ``[track]``; arrays of tables for the elements)::

        [track]
        name = "curve R1000"
        origin_m = [0.0, 0.0, 0.0]
        heading_deg = 0.0
        vertical_curve_radius_m = 10000.0
        cant_reference_m = 1.5

        [[track.horizontal]]
        kind = "straight"
        length_m = 200.0
        [[track.horizontal]]
        kind = "clothoid"
        length_m = 100.0
        end_radius_m = 1000.0          # start_radius_m absent: from straight
        [[track.horizontal]]
        kind = "circle"
        length_m = 300.0
        radius_m = 1000.0              # positive: curves to the left

        [[track.vertical]]
        length_m = 300.0
        gradient_permille = 0.0
        [[track.vertical]]
        length_m = 300.0
        gradient_permille = 10.0

        [[track.cant]]
        length_m = 200.0               # no cant on the straight
        [[track.cant]]
        length_m = 100.0               # ramp along the clothoid
        end_cant_m = 0.1
        [[track.cant]]
        length_m = 300.0
        start_cant_m = 0.1
        end_cant_m = 0.1
    """

    name: str = param("track", doc="name of the track")
    origin_m: tuple[float, float, float] = param((0.0, 0.0, 0.0), unit="m",
                                                 doc="x, y, z of the centreline at s = 0, at rail level")
    heading_deg: float = param(0.0, unit="deg", min=-360.0, max=360.0,
                               doc="direction of the tangent at s = 0, counter-clockwise from +X")
    horizontal: tuple[HorizontalElement, ...] = param(doc="plan elements, in running order")
    vertical: tuple[VerticalElement, ...] = param((), doc="constant-gradient stretches; empty = level")
    vertical_curve_radius_m: float = param(10000.0, unit="m", min=100.0,
                                           doc="radius of the vertical curve at each change of gradient")
    cant: tuple[CantElement, ...] = param((), doc="cant ramps and stretches; empty = no cant")
    cant_reference_m: float = param(1.5, unit="m", min=0.5, max=2.5,
                                    doc="distance between the rail contact points (1.5 m standard gauge)")

    @property
    def length_m(self) -> float:
        """Length of the track in plan (m): the sum of the horizontal elements."""
        return math.fsum(e.length_m for e in self.horizontal)

    @property
    def heading_rad(self) -> float:
        """Heading at s = 0 (rad)."""
        return math.radians(self.heading_deg)

    def check(self) -> None:
        if len(self.horizontal) == 0:
            raise parameter_error("horizontal", [], "", "at least one [[horizontal]] element")
        self._check_curvature_continuity()
        length = self.length_m
        for key, elements in (("vertical", self.vertical), ("cant", self.cant)):
            lengths = [e.length_m for e in elements]
            if elements and math.fsum(lengths) < length - S_TOLERANCE_M:
                raise parameter_error(f"{key}[].length_m", lengths, "m",
                                      f"lengths adding up to at least the horizontal length {length:g} m "
                                      f"(they add up to {math.fsum(lengths):g} m)")
        self._check_vertical_curves()
        for i in range(1, len(self.cant)):
            if abs(self.cant[i].start_cant_m - self.cant[i - 1].end_cant_m) > _CANT_ZERO_M:
                raise parameter_error(f"cant[{i}].start_cant_m", self.cant[i].start_cant_m, "m",
                                      f"equal to cant[{i - 1}].end_cant_m = {self.cant[i - 1].end_cant_m:g} m "
                                      "(cant is continuous)")
        self._check_cant_at_reversals()

    def _check_curvature_continuity(self) -> None:
        h = self.horizontal
        for i, e in enumerate(h):
            if e.kind != "clothoid":
                continue
            k0, k1 = e.curvatures_1_m
            if i > 0 and not math.isclose(k0, h[i - 1].curvatures_1_m[1], rel_tol=1e-9, abs_tol=1e-12):
                raise parameter_error(f"horizontal[{i}].start_radius_m", e.start_radius_m, "m",
                                      f"the radius where horizontal[{i - 1}] ends, "
                                      f"{_radius_text(h[i - 1].curvatures_1_m[1])} (a clothoid continues "
                                      "the curvature of its neighbours)")
            if i + 1 < len(h) and not math.isclose(k1, h[i + 1].curvatures_1_m[0], rel_tol=1e-9, abs_tol=1e-12):
                raise parameter_error(f"horizontal[{i}].end_radius_m", e.end_radius_m, "m",
                                      f"the radius where horizontal[{i + 1}] starts, "
                                      f"{_radius_text(h[i + 1].curvatures_1_m[0])} (a clothoid continues "
                                      "the curvature of its neighbours)")

    def _check_vertical_curves(self) -> None:
        v, rv = self.vertical, self.vertical_curve_radius_m
        half = [rv * abs(b.gradient - a.gradient) / 2 for a, b in itertools.pairwise(v)]  # tangent lengths T_j
        for i, e in enumerate(v):
            before = half[i - 1] if i > 0 else 0.0
            after = half[i] if i < len(half) else 0.0
            if before + after > e.length_m + S_TOLERANCE_M:
                raise parameter_error("vertical_curve_radius_m", rv, "m",
                                      f"small enough that the vertical curves at the ends of vertical[{i}] "
                                      f"(length {e.length_m:g} m) fit inside it: their half-lengths "
                                      f"R_v |dg| / 2 add up to {before + after:g} m")

    def _check_cant_at_reversals(self) -> None:
        if not self.cant:
            return
        reversals = _direction_changes(self.horizontal)
        cant_s, cant_c = _cant_breakpoints(self.cant)
        for s in reversals:
            c = float(np.interp(s, cant_s, cant_c))
            if c > _CANT_ZERO_M:
                raise parameter_error("cant", c, "m", f"0 where the curve direction reverses, at s = {s:g} m "
                                      "(cant changes side there: positive cant tilts toward the centre of "
                                      "a curve, toward +Y on a straight)")


def _direction_changes(horizontal: Sequence[HorizontalElement]) -> list[float]:
    """Plan distances s (m) where the cant side ``kappa >= 0`` (left or straight) vs ``kappa < 0`` flips."""
    out: list[float] = []
    s0 = 0.0
    previous_end: float | None = None
    for e in horizontal:
        k0, k1 = e.curvatures_1_m
        if previous_end is not None and (previous_end >= 0.0) != (k0 >= 0.0):
            out.append(s0)
        if (k0 >= 0.0) != (k1 >= 0.0):
            out.append(s0 + e.length_m * k0 / (k0 - k1))  # where the linear curvature crosses 0
        previous_end = k1
        s0 += e.length_m
    return out


def _cant_breakpoints(cant: Sequence[CantElement]) -> tuple[Array, Array]:
    """Breakpoints (s in m, cant in m) of the piecewise-linear, continuous cant profile."""
    s = np.concatenate([[0.0], np.cumsum([e.length_m for e in cant])])
    c = np.array([cant[0].start_cant_m] + [e.end_cant_m for e in cant])
    return s, c


def straight_track(length_m: float, *, name: str = "straight", origin_m: Sequence[float] = (0.0, 0.0, 0.0),
                   heading_deg: float = 0.0) -> TrackParams:
    """Parameters of a level, uncanted straight track.

    Parameters
    ----------
    length_m : float
        Track length (m), > 0.
    name : str
        Track name.
    origin_m : sequence of 3 float
        Centreline at s = 0, rail level (m).
    heading_deg : float
        Direction of the track, counter-clockwise from +X (deg).

    Returns
    -------
    TrackParams
        Checked like a loaded table.
    """
    table: dict[str, Any] = {"name": name, "origin_m": list(origin_m), "heading_deg": heading_deg,
                             "horizontal": [{"kind": "straight", "length_m": length_m}]}
    return load_dataclass(TrackParams, table)


@dataclass(frozen=True, kw_only=True, eq=False)
class Alignment:
    """Immutable evaluated alignment; build it with :meth:`from_params`.

    Attributes
    ----------
    params : TrackParams
        The parameters it was built from.
    length_m : float
        Length in plan (m).
    horizontal_starts_m : ndarray, shape (n_elements,)
        s at the start of each horizontal element (m).
    """

    params: TrackParams
    length_m: float
    horizontal_starts_m: Array
    _lengths: Array = field(repr=False)
    _start_xy: Array = field(repr=False)  # (n, 2)
    _start_theta: Array = field(repr=False)
    _k0: Array = field(repr=False)
    _k1: Array = field(repr=False)
    _clothoid_nodes: tuple[Array | None, ...] = field(repr=False)  # per element: (m + 1, 2) offsets or None
    _gauss: tuple[Array, Array] = field(repr=False)
    _vertical_s: Array = field(repr=False)  # gradient changes s_j
    _vertical_dg: Array = field(repr=False)
    _vertical_half: Array = field(repr=False)  # T_j
    _g0: float = field(repr=False)
    _cant_s: Array = field(repr=False)
    _cant_c: Array = field(repr=False)
    _sample_s: Array = field(repr=False)
    _sample_xy: Array = field(repr=False)

    @classmethod
    def from_params(cls, p: TrackParams) -> Alignment:
        """Evaluate the element start points and the quadrature tables once.

        Parameters
        ----------
        p : TrackParams
            Checked track parameters (from :func:`~catsim_core.params.load_dataclass`).

        Returns
        -------
        Alignment
        """
        lengths = np.array([e.length_m for e in p.horizontal])
        k = np.array([e.curvatures_1_m for e in p.horizontal])
        n = len(lengths)
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        start_xy = np.zeros((n, 2))
        start_theta = np.zeros(n)
        xy = np.array(p.origin_m[:2], dtype=float)
        theta = p.heading_rad
        gauss = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
        nodes: list[Array | None] = []
        for i, e in enumerate(p.horizontal):
            start_xy[i], start_theta[i] = xy, theta
            k0, k1, length = k[i, 0], k[i, 1], lengths[i]
            if e.kind == "clothoid":
                m = max(1, math.ceil(length / _CLOTHOID_SUBINTERVAL_M))
                edges = np.linspace(0.0, length, m + 1)
                pieces = _gauss_displacement(edges[:-1], edges[1:], theta, k0, k1, length, gauss)
                table = np.vstack([np.zeros((1, 2)), np.cumsum(pieces, axis=0)])
                nodes.append(table)
                xy = xy + table[-1]
            else:
                nodes.append(None)
                xy = xy + _arc_displacement(np.array([length]), np.array([theta]), np.array([k0]))[0]
            theta = theta + 0.5 * (k0 + k1) * length
        length_m = float(math.fsum(lengths))

        g = np.array([v.gradient for v in p.vertical]) if p.vertical else np.zeros(1)
        vertical_s = np.cumsum([v.length_m for v in p.vertical])[:-1] if p.vertical else np.zeros(0)
        dg = np.diff(g)
        half = p.vertical_curve_radius_m * np.abs(dg) / 2
        cant_s, cant_c = _cant_breakpoints(p.cant) if p.cant else (np.array([0.0, 1.0]), np.zeros(2))

        n_samples = max(2, math.ceil(length_m / _PROJECT_SAMPLE_M) + 1)
        sample_s = np.linspace(0.0, length_m, n_samples)
        partial = cls(params=p, length_m=length_m, horizontal_starts_m=starts, _lengths=lengths,
                      _start_xy=start_xy, _start_theta=start_theta, _k0=k[:, 0].copy(), _k1=k[:, 1].copy(),
                      _clothoid_nodes=tuple(nodes), _gauss=gauss, _vertical_s=vertical_s, _vertical_dg=dg,
                      _vertical_half=half, _g0=float(g[0]), _cant_s=cant_s, _cant_c=cant_c,
                      _sample_s=sample_s, _sample_xy=np.zeros((0, 2)))
        sample_xy = partial._plan(sample_s)[3]
        result = replace(partial, _sample_xy=sample_xy)
        for value in vars(result).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return result

    # -- input checking ------------------------------------------------------------------------------------

    def _s(self, s: ArrayLike) -> Array:
        """Positions as a 1-D float array, checked against [0, length] and clipped within the tolerance."""
        arr = np.atleast_1d(np.asarray(s, dtype=float))
        if arr.ndim != 1:
            raise ValueError(f"s must be a float or a 1-D array (k,), got shape {arr.shape}")
        bad = ~((arr >= -S_TOLERANCE_M) & (arr <= self.length_m + S_TOLERANCE_M))
        if np.any(bad):
            value = float(arr[np.argmax(bad)])
            raise ParameterError(f"s = {value:g} m is out of range: must be within [0, {self.length_m:g}] m "
                                 f"(the length of track {self.params.name!r})", key="s", value=value)
        return np.clip(arr, 0.0, self.length_m)

    @staticmethod
    def _shape(values: Array, s: ArrayLike) -> Any:
        """Drop the leading axis again for scalar s (a float, or one point / frame)."""
        if np.ndim(s) == 0:
            return float(values[0]) if values.ndim == 1 else values[0]
        return values

    # -- plan ------------------------------------------------------------------------------------------------

    def _plan(self, s: Array) -> tuple[NDArray[np.intp], Array, Array, Array]:
        """Element index, heading (rad), curvature (1/m) and plan position (k, 2) at checked s."""
        idx = np.clip(np.searchsorted(self.horizontal_starts_m, s, side="right") - 1, 0, len(self._lengths) - 1)
        u = s - self.horizontal_starts_m[idx]
        k0, k1, length, theta0 = self._k0[idx], self._k1[idx], self._lengths[idx], self._start_theta[idx]
        heading = theta0 + k0 * u + (k1 - k0) * u**2 / (2 * length)
        curvature = k0 + (k1 - k0) * u / length
        xy = self._start_xy[idx] + _arc_displacement(u, theta0, k0)
        for i, table in enumerate(self._clothoid_nodes):
            if table is None:
                continue
            mask = idx == i
            if not np.any(mask):
                continue
            ui = u[mask]
            h = self._lengths[i] / (len(table) - 1)
            j = np.clip(np.floor(ui / h).astype(int), 0, len(table) - 2)
            d = _gauss_displacement(j * h, ui, self._start_theta[i], self._k0[i], self._k1[i], self._lengths[i],
                                    self._gauss)
            xy[mask] = self._start_xy[i] + table[j] + d
        return idx, heading, curvature, xy

    def heading_rad(self, s: ArrayLike) -> Any:
        """Heading of the tangent in plan, counter-clockwise from +X.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).

        Returns
        -------
        float or ndarray, shape (k,)
            Heading (rad), continuous along the track (not wrapped to [-pi, pi]).
        """
        return self._shape(self._plan(self._s(s))[1], s)

    def curvature_1_m(self, s: ArrayLike) -> Any:
        """Plan curvature d heading / d s (1/m), signed, positive when the track curves to the left.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m). At an element junction the next element's value.

        Returns
        -------
        float or ndarray, shape (k,)
        """
        return self._shape(self._plan(self._s(s))[2], s)

    # -- vertical profile and cant ---------------------------------------------------------------------------

    def _profile(self, s: Array) -> tuple[Array, Array]:
        """Height above the origin (m) and gradient dz/ds (-) at checked s."""
        d = s[:, None] - self._vertical_s[None, :] + self._vertical_half[None, :]  # distance from curve start
        half = self._vertical_half[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            inside_f = d**2 / (4 * half)
            inside_df = d / (2 * half)
        f = np.where(d <= 0.0, 0.0, np.where(d >= 2 * half, d - half, inside_f))
        df = np.where(d <= 0.0, 0.0, np.where(d >= 2 * half, 1.0, inside_df))
        z = self._g0 * s + f @ self._vertical_dg
        g = self._g0 + df @ self._vertical_dg
        return z, g

    def gradient(self, s: ArrayLike) -> Any:
        """Gradient dz/ds of the vertical profile (-; 0.01 is 10 permille), continuous along the track.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).

        Returns
        -------
        float or ndarray, shape (k,)
        """
        return self._shape(self._profile(self._s(s))[1], s)

    def cant_m(self, s: ArrayLike) -> Any:
        """Cant: height of the higher rail above the lower one (m), >= 0.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).

        Returns
        -------
        float or ndarray, shape (k,)
        """
        return self._shape(np.interp(self._s(s), self._cant_s, self._cant_c), s)

    def _roll(self, s: Array, curvature: Array) -> Array:
        cant = np.interp(s, self._cant_s, self._cant_c)
        side = np.where(curvature >= 0.0, 1.0, -1.0)
        return side * np.arcsin(cant / self.params.cant_reference_m)

    def cant_rad(self, s: ArrayLike) -> Any:
        """Signed roll angle ``phi = +-asin(cant / cant_reference_m)`` of the track frame (rad).

        Positive leans the frame's vertical toward the left (+l): on left curves and straights for
        positive cant, negative on right curves; the frame always tilts toward the centre of curvature.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).

        Returns
        -------
        float or ndarray, shape (k,)
        """
        checked = self._s(s)
        return self._shape(self._roll(checked, self._plan(checked)[2]), s)

    # -- 3D --------------------------------------------------------------------------------------------------

    def point(self, s: ArrayLike) -> Any:
        """Centreline position at rail level.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).

        Returns
        -------
        ndarray, shape (3,) or (k, 3)
            x, y from the plan geometry and z from the vertical profile (m).
        """
        checked = self._s(s)
        xy = self._plan(checked)[3]
        z = self.params.origin_m[2] + self._profile(checked)[0]
        return self._shape(np.column_stack([xy, z]), s)

    def _frame(self, s: Array, cant: bool) -> tuple[Array, Array]:
        """Frames (k, 3, 3) and centreline points (k, 3) at checked s."""
        _, heading, curvature, xy = self._plan(s)
        z, g = self._profile(s)
        c, sn = np.cos(heading), np.sin(heading)
        norm = np.sqrt(1.0 + g**2)
        t = np.column_stack([c, sn, g]) / norm[:, None]
        lat = np.column_stack([-sn, c, np.zeros_like(c)])
        up = np.column_stack([-g * c, -g * sn, np.ones_like(c)]) / norm[:, None]  # t x l
        if cant:
            phi = self._roll(s, curvature)[:, None]
            lat, up = lat * np.cos(phi) - up * np.sin(phi), up * np.cos(phi) + lat * np.sin(phi)
        points = np.column_stack([xy, self.params.origin_m[2] + z])
        return np.stack([t, lat, up], axis=2), points

    def frame(self, s: ArrayLike, cant: bool = True) -> Any:
        """Track frame: rotation matrices with columns running direction t, lateral l (left), vertical n.

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).
        cant : bool
            Roll the frame about t by :meth:`cant_rad` (car body / pantograph base frame); without cant,
            l is horizontal.

        Returns
        -------
        ndarray, shape (3, 3) or (k, 3, 3)
            ``R[..., :, 0] = t``, ``R[..., :, 1] = l``, ``R[..., :, 2] = n = t x l``; orthonormal, det +1.
            A vector with components (a, b, c) in the frame is ``R @ (a, b, c)`` in global axes.
        """
        return self._shape(self._frame(self._s(s), cant)[0], s)

    def offset_point(self, s: ArrayLike, lateral_m: ArrayLike = 0.0, height_m: ArrayLike = 0.0,
                     cant: bool = True) -> Any:
        """A point at a lateral offset and a height in the track frame, ``p(s) + lateral l + height n``.

        On a canted track a point ``h`` above rail level moves toward the centre of the curve by
        ``h sin(phi)`` and sits ``h cos(phi)`` above it (e.g. the pantograph base point on the roof).

        Parameters
        ----------
        s : float or ndarray, shape (k,)
            Plan distance along the track (m).
        lateral_m, height_m : float or ndarray, shape (k,)
            Offset along l (positive left) and along n (positive up) (m); broadcast against s.
        cant : bool
            Use the canted frame (see :meth:`frame`).

        Returns
        -------
        ndarray, shape (3,) or (k, 3)
            Global position (m).
        """
        checked = self._s(s)
        frames, points = self._frame(checked, cant)
        lat = np.broadcast_to(np.asarray(lateral_m, dtype=float), checked.shape)[:, None]
        up = np.broadcast_to(np.asarray(height_m, dtype=float), checked.shape)[:, None]
        return self._shape(points + lat * frames[:, :, 1] + up * frames[:, :, 2], s)

    def project(self, xy: ArrayLike) -> tuple[Any, Any]:
        """Nearest centreline point in plan: plan distance s and signed lateral offset of points.

        The nearest of the centreline samples (1 m apart) is refined by Newton's method on
        ``(q - p(s)) . t(s) = 0``, whose derivative is ``-(1 - kappa d)`` with d the lateral offset. Points
        beyond either end get s = 0 or ``length_m``; points nearer to another part of the track than to
        the intended one (tight reverse curves, offsets beyond the radius) get that other part.

        Parameters
        ----------
        xy : ndarray, shape (2,) or (k, 2)
            Plan positions (m).

        Returns
        -------
        s : float or ndarray, shape (k,)
            Plan distance of the nearest centreline point (m).
        offset : float or ndarray, shape (k,)
            ``(q - p(s)) . l(s)``, positive to the left of the track (m).
        """
        q = np.asarray(xy, dtype=float)
        if q.shape[-1:] != (2,) or q.ndim > 2:
            raise ValueError(f"xy must have shape (2,) or (k, 2), got {q.shape}")
        q2 = q.reshape(-1, 2)
        s = np.empty(len(q2))
        chunk = max(1, 2_000_000 // len(self._sample_s))
        for a in range(0, len(q2), chunk):
            d2 = ((q2[a:a + chunk, None, :] - self._sample_xy[None, :, :]) ** 2).sum(axis=2)
            s[a:a + chunk] = self._sample_s[np.argmin(d2, axis=1)]
        for _ in range(50):
            _, heading, curvature, p = self._plan(s)
            t = np.column_stack([np.cos(heading), np.sin(heading)])
            r = q2 - p
            along = (r * t).sum(axis=1)
            offset = r[:, 0] * -t[:, 1] + r[:, 1] * t[:, 0]
            slope = 1.0 - curvature * offset
            step = np.where(slope > 0.1, along / np.where(slope > 0.1, slope, 1.0), along)
            s_new = np.clip(s + step, 0.0, self.length_m)
            done = np.all(np.abs(s_new - s) <= 1e-12 * (1.0 + self.length_m))
            s = s_new
            if done:
                break
        _, heading, _, p = self._plan(s)
        r = q2 - p
        offset = -r[:, 0] * np.sin(heading) + r[:, 1] * np.cos(heading)
        if q.ndim == 1:
            return float(s[0]), float(offset[0])
        return s, offset


def _arc_displacement(u: Array, theta0: Array, k: Array) -> Array:
    """Plan displacement (k, 2) along an arc of constant curvature k: a chord ``2 sin(k u / 2) / k`` in the
    direction ``theta0 + k u / 2`` (a straight for k = 0)."""
    chord = u * np.sinc(k * u / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
    direction = theta0 + k * u / 2
    return np.column_stack([chord * np.cos(direction), chord * np.sin(direction)])


def _gauss_displacement(a: Array, b: Array, theta0: float, k0: float, k1: float, length: float,
                        gauss: tuple[Array, Array]) -> Array:
    """``int_a^b (cos theta, sin theta) du`` (k, 2) over clothoid sub-intervals [a, b] of local distance u,
    with ``theta(u) = theta0 + k0 u + (k1 - k0) u^2 / (2 L)``, by Gauss-Legendre quadrature."""
    xi, w = gauss
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    half = (b - a)[:, None] / 2
    u = (a + b)[:, None] / 2 + half * xi[None, :]
    theta = theta0 + k0 * u + (k1 - k0) * u**2 / (2 * length)
    return np.column_stack([(half * w * np.cos(theta)).sum(axis=1), (half * w * np.sin(theta)).sum(axis=1)])
