"""Optional PNG plots of simulation results.

matplotlib is an optional dependency (``pip install 'catsim[plot]'``) and is imported inside the functions
only, so importing catsim_core never pulls it in: the FMU runs in the importer's Python, where every core
dependency becomes the importer's.

The figures are drawn on matplotlib's Agg canvas through the object-oriented API (``Figure`` plus
``FigureCanvasAgg``) instead of ``pyplot``. That renders headless like the "Agg" backend but neither
switches the caller's backend nor registers figures in pyplot's global figure list, so nothing stays open
after saving and two threads or simulations cannot interfere.

The functions draw what they are given; the physics (filtering, statistics) is computed elsewhere.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from catsim_core.statistics import ContactForceStatistics

__all__ = [
    "plot_contact_force", "plot_geometry", "plot_heights", "plot_measured_fit", "plot_profile", "plot_wear",
    "plot_wire_histories",
    "plots_available",
]

_INSTALL_HINT = "plotting needs matplotlib; install it with: pip install 'catsim[plot]'"
_DPI = 120
_FIGSIZE_IN = (10.0, 4.5)


def plots_available() -> bool:
    """Return True if matplotlib can be imported, without importing it (False where it is blocked too)."""
    try:
        return importlib.util.find_spec("matplotlib") is not None
    except (ImportError, ValueError):  # ValueError: sys.modules["matplotlib"] is None, the idiom that blocks it
        return False


def _plain(text: str) -> str:
    """User text (a title, a line's name) as matplotlib shows it literally: a ``$`` would start math markup,
    and an unpaired one fails the drawing after the run's data are written."""
    return text.replace("$", r"\$")


def _new_canvas(figsize_in: tuple[float, float] = _FIGSIZE_IN) -> Any:
    """Return an empty figure on an Agg canvas; ImportError with an install hint without matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:
        raise ImportError(_INSTALL_HINT) from error
    figure = Figure(figsize=figsize_in, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _new_figure() -> tuple[Any, Any]:
    """Return a (figure, axes) pair on an Agg canvas; ImportError with an install hint without matplotlib."""
    figure = _new_canvas()
    return figure, figure.add_subplot()


def _save(figure: Any, path: str | os.PathLike[str]) -> Path:
    target = Path(path)
    figure.savefig(target, dpi=_DPI, format="png")
    # The figure is not known to pyplot, so clearing it is all the "closing" there is; it frees the artists
    # at once instead of waiting for the garbage collector.
    figure.clear()
    return target


def _as_1d(name: str, values: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1 or (n is not None and array.size != n):
        expected = "(n,)" if n is None else f"({n},)"
        raise ValueError(f"{name} must have shape {expected}, got shape {array.shape}")
    return array


def _as_2d(name: str, values: ArrayLike, shape: tuple[int, int]) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape (n, n_w) = {shape}, got shape {array.shape}")
    return array


def _as_points(name: str, values: ArrayLike) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (k, 3) (x, y, z in m), got shape {array.shape}")
    return array


def plot_contact_force(
    path: str | os.PathLike[str],
    t_s: ArrayLike,
    force_N: ArrayLike,
    filtered_N: ArrayLike,
    stats: ContactForceStatistics | None = None,
    window_mask: ArrayLike | None = None,
    title: str = "",
) -> Path:
    """Plot raw and low-pass filtered contact force against time as a PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    t_s : array_like, shape (n,)
        Time in s.
    force_N : array_like, shape (n,)
        Raw contact force in N.
    filtered_N : array_like, shape (n,)
        Filtered contact force in N (e.g. from ``statistics.lowpass_zero_phase``).
    stats : ContactForceStatistics, optional
        If given, horizontal lines mark the mean and mean +- 3 sigma.
    window_mask : array_like of bool, shape (n,), optional
        If given, the evaluation window is shaded.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If the arrays do not share one shape (n,).
    """
    time = _as_1d("t_s", t_s)
    raw = _as_1d("force_N", force_N, time.size)
    filtered = _as_1d("filtered_N", filtered_N, time.size)
    mask = None if window_mask is None else np.asarray(window_mask, dtype=bool)
    if mask is not None and mask.shape != time.shape:
        raise ValueError(f"window_mask must have shape {time.shape}, got shape {mask.shape}")

    figure, axes = _new_figure()
    if mask is not None:
        # Axes-fraction y coordinates shade the full height whatever the force range.
        axes.fill_between(
            time, 0.0, 1.0, where=mask, transform=axes.get_xaxis_transform(),
            color="tab:green", alpha=0.12, linewidth=0.0, label="evaluation window",
        )
    axes.plot(time, raw, color="0.6", linewidth=0.6, label="raw")
    cutoff = f" {stats.cutoff_Hz:g} Hz" if stats is not None else ""
    axes.plot(time, filtered, color="tab:blue", linewidth=1.0, label=f"low-pass{cutoff}")
    if stats is not None:
        axes.axhline(stats.mean_N, color="tab:red", linestyle="--", linewidth=1.0,
                     label=f"mean {stats.mean_N:.1f} N")
        axes.axhline(stats.stat_max_N, color="tab:red", linestyle=":", linewidth=1.0,
                     label=f"mean $\\pm$ 3$\\sigma$ ({stats.stat_min_N:.1f} / {stats.stat_max_N:.1f} N)")
        axes.axhline(stats.stat_min_N, color="tab:red", linestyle=":", linewidth=1.0)
    axes.set_xlabel("time (s)")
    axes.set_ylabel("contact force (N)")
    axes.set_title(_plain(title))
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="upper right", fontsize="small")
    return _save(figure, path)


def _plot_lines(
    path: str | os.PathLike[str], x_m: ArrayLike, series: Mapping[str, ArrayLike], ylabel: str, title: str,
    x_by_curve: Mapping[str, ArrayLike] | None = None,
) -> Path:
    x = _as_1d("x_m", x_m)
    if not series:
        raise ValueError("nothing to plot: the mapping of traces is empty")
    xs = {label: _as_1d(f"x_m of {label!r}", (x_by_curve or {}).get(label, x)) for label in series}
    traces = {label: _as_1d(f"trace {label!r}", values, xs[label].size) for label, values in series.items()}
    figure, axes = _new_figure()
    for label, values in traces.items():
        axes.plot(xs[label], values, linewidth=1.0, label=_plain(label))
    axes.set_xlabel("position along line (m)")
    axes.set_ylabel(ylabel)
    axes.set_title(_plain(title))
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="best", fontsize="small")
    return _save(figure, path)


def plot_heights(
    path: str | os.PathLike[str],
    x_m: ArrayLike,
    series: Mapping[str, ArrayLike],
    title: str = "",
    ylabel: str = "height above rail (m)",
) -> Path:
    """Plot several height traces (contact point, panhead, ...) against position along the line as a PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    x_m : array_like, shape (n,)
        Position along the line in m.
    series : mapping of str to array_like of shape (n,)
        Legend label to height trace, in the unit named by ``ylabel``.
    title : str, optional
        Figure title.
    ylabel : str, optional
        Label of the vertical axis, with unit.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If ``series`` is empty or a trace does not have the shape of ``x_m``.
    """
    return _plot_lines(path, x_m, series, ylabel, title)


def plot_profile(
    path: str | os.PathLike[str],
    x_m: ArrayLike,
    profiles: Mapping[str, ArrayLike],
    ylabel: str,
    title: str,
    x_by_curve: Mapping[str, ArrayLike] | None = None,
) -> Path:
    """Plot static profiles (contact-wire height along the line, elasticity along a span) as a PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    x_m : array_like, shape (n,)
        Position along the line in m.
    profiles : mapping of str to array_like of shape (n,)
        Legend label to profile, in the unit named by ``ylabel``.
    ylabel : str
        Label of the vertical axis, with unit, e.g. ``"elasticity (mm/N)"``.
    title : str
        Figure title.
    x_by_curve : mapping of str to array_like, optional
        Positions of the profiles that have their own (several OCLs, each on its stations); the others use
        ``x_m``.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If ``profiles`` is empty or a profile does not have the shape of its positions.
    """
    return _plot_lines(path, x_m, profiles, ylabel, title, x_by_curve)


def plot_wear(path: str | os.PathLike[str], x_m: ArrayLike, residual_height_mm: ArrayLike, new_height_mm: float,
              limit_height_mm: float, title: str, window_m: tuple[float, float] | None = None) -> Path:
    """Plot the residual height of a worn contact wire along the line, with the new height and the limit.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    x_m, residual_height_mm : array_like, shape (n,)
        Position along the line (m) and the wire's residual height there (mm).
    new_height_mm, limit_height_mm : float
        The new wire's height and the residual height at the wear limit (mm).
    title : str
    window_m : (float, float), optional
        The evaluation window, shaded.

    Returns
    -------
    pathlib.Path
    """
    x = _as_1d("x_m", x_m)
    h = _as_1d("residual_height_mm", residual_height_mm, x.size)
    figure, ax = _new_figure()
    if window_m is not None:
        ax.axvspan(*window_m, color="0.92", label="evaluation window")
    ax.plot(x, h, label="residual height")
    ax.axhline(new_height_mm, color="0.4", linestyle=":", label=f"new wire {new_height_mm:.1f} mm")
    ax.axhline(limit_height_mm, color="tab:red", linestyle="--", label=f"wear limit {limit_height_mm:.2f} mm")
    low = min(float(np.nanmin(h)), limit_height_mm)
    ax.set_ylim(low - 0.1 * (new_height_mm - low) - 0.05, new_height_mm + 0.1 * (new_height_mm - low) + 0.05)
    ax.set_xlabel("position along the line (m)")
    ax.set_ylabel("contact wire residual height (mm)")
    ax.set_title(_plain(title))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    return _save(figure, path)


def plot_measured_fit(
    path: str | os.PathLike[str],
    x_m: ArrayLike,
    measured_m: ArrayLike,
    static_m: ArrayLike,
    title: str,
    support_x_m: ArrayLike = (),
) -> Path:
    """Plot a measured line's contact wire heights (points) against its static form-found wire, and their
    difference, as a PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    x_m : array_like, shape (n,)
        Sample positions along the track (m).
    measured_m, static_m : array_like, shape (n,)
        Measured and static contact wire height above rail at the samples (m).
    title : str
        Figure title.
    support_x_m : array_like, optional
        Support positions (m), drawn as vertical lines.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If the arrays differ in shape.
    """
    x = _as_1d("x_m", x_m)
    measured = _as_1d("measured_m", measured_m, len(x))
    static = _as_1d("static_m", static_m, len(x))
    figure = _new_canvas((10.0, 6.5))
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    top.plot(x, measured, ".", markersize=2, color="0.45", label="measured")
    top.plot(x, static, "-", linewidth=1.0, color="C0", label="static, form-found to the measurement")
    bottom.plot(x, _MM_PER_M * (measured - static), ".", markersize=2, color="C3")
    for s_x in np.asarray(support_x_m, float):
        for ax in (top, bottom):
            ax.axvline(s_x, color="0.85", linewidth=0.6, zorder=0)
    top.set_ylabel("contact wire height above rail (m)")
    bottom.set_ylabel("measured - static (mm)")
    bottom.set_xlabel("position along the track (m)")
    top.legend(loc="best")
    top.set_title(_plain(title))
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    return _save(figure, path)


_MM_PER_M = 1000.0
_GEOMETRY_FIGSIZE_IN = (12.0, 10.0)
_HISTORY_FIGSIZE_IN = (10.0, 8.0)
# Lines of one OCL share a colour and differ by style; point sets differ by marker.
_LINE_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "D", "v", "P")
# Smallest 3D box sides relative to the running direction: a 200 m line with 5 m of lateral and 1.5 m of
# vertical extent would otherwise show as a flat needle.
_MIN_BOX_LATERAL = 0.3
_MIN_BOX_VERTICAL = 0.2
# Keeps the widened projection of a flat box within the 3D panel of _GEOMETRY_FIGSIZE_IN.
_BIRD_ZOOM = 1.6


def _labelled(items: Sequence[tuple[str, ArrayLike]] | Mapping[str, ArrayLike]) -> list[tuple[str, ArrayLike]]:
    pairs = items.items() if isinstance(items, Mapping) else items
    return [(str(label), values) for label, values in pairs]


def _extent(values: NDArray[np.float64]) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.max() - finite.min()) if finite.size else 0.0


def _box_aspect(points: NDArray[np.float64]) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """3D box sides (x = 1) for points of shape (k, 3) and the resulting exaggeration of y and z."""
    extents = [_extent(points[:, axis]) for axis in range(3)]
    if extents[0] == 0.0:
        return (1.0, 1.0, 1.0), (1.0, 1.0)
    sides = []
    factors = []
    for extent, smallest in zip(extents[1:], (_MIN_BOX_LATERAL, _MIN_BOX_VERTICAL), strict=True):
        true_ratio = extent / extents[0]
        side = min(max(true_ratio, smallest), 1.0)
        sides.append(side)
        factors.append(side / true_ratio if true_ratio > 0.0 else 1.0)
    return (1.0, sides[0], sides[1]), (factors[0], factors[1])


def plot_geometry(
    path: str | os.PathLike[str],
    wires: Sequence[tuple[str, ArrayLike]] | Mapping[str, ArrayLike],
    *,
    pantograph_path_m: ArrayLike | None = None,
    contact_points: Sequence[tuple[str, ArrayLike]] | Mapping[str, ArrayLike] | None = None,
    droppers: ArrayLike | None = None,
    title: str = "",
) -> Path:
    """Plot the 3D line geometry in a bird's-eye, a top and a side view as one PNG.

    The three views follow Koyama et al. (2021), Figs. 7-9: (a) a 3D view, (b) the plan x-y and (c) the
    elevation x-z. The lateral and vertical extents of a line are tiny against its length, so no view has
    an equal aspect: the top and side views scale each axis to its data, and the 3D box is stretched
    laterally and vertically (the factors are printed in its title). Coordinates are x along the line,
    y lateral (left), z height above rail; y is shown in m and z in mm.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    wires : sequence of (str, array_like of shape (k, 3)), or mapping of str to such arrays
        Label and polyline (x, y, z in m) of each wire; k may differ between wires and NaN rows break the
        line. The text before the first colon names the OCL: ``"main: contact wire"`` and
        ``"main: messenger"`` share one colour and differ in line style.
    pantograph_path_m : array_like, shape (k, 3), optional
        Path of the panhead centre, x, y, z in m.
    contact_points : sequence of (str, array_like of shape (m, 3)), or mapping, optional
        Label and points (x, y, z in m) of each set of contact points, drawn as markers, e.g.
        ``("side wire contact points", points)``; m may be 0 and NaN rows are skipped.
    droppers : array_like, shape (n, 2, 3), optional
        Dropper segments, the two ends' x, y, z in m, drawn as thin grey lines.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If ``wires`` is empty or an array does not have the shape given above.
    """
    lines = [(label, _as_points(f"wires[{label!r}]", xyz)) for label, xyz in _labelled(wires)]
    if not lines:
        raise ValueError("nothing to plot: wires is empty")
    path_m = None if pantograph_path_m is None else _as_points("pantograph_path_m", pantograph_path_m)
    point_sets = [
        (label, _as_points(f"contact_points[{label!r}]", xyz)) for label, xyz in _labelled(contact_points or [])
    ]
    segments = None if droppers is None else _as_segments(droppers)

    figure = _new_canvas(_GEOMETRY_FIGSIZE_IN)
    _require_geometry_tools()
    views = _geometry_views(figure)
    if segments is not None and segments.size:
        _draw_droppers(views, segments)
    n_colours = _draw_wires(views, lines)
    if path_m is not None:
        _draw_panhead_path(views, path_m)
    _draw_contact_points(views, point_sets, first_colour=n_colours)
    everything = np.concatenate(
        [xyz for _, xyz in lines] + [xyz for _, xyz in point_sets] + ([path_m] if path_m is not None else [])
    )
    _finish_views(views, everything)
    if title:
        figure.suptitle(_plain(title))
    figure.legend(*views.top.get_legend_handles_labels(), loc="outside right upper", fontsize="small")
    return _save(figure, path)


class _Views(NamedTuple):
    """The three axes of the geometry figure: bird's-eye (3D, z in mm), top (x-y in m) and side (x-z, z in mm)."""

    bird: Any
    top: Any
    side: Any


def _as_segments(droppers: ArrayLike) -> NDArray[np.float64]:
    """Dropper segments as an array of shape (n, 2, 3); ValueError naming the shape otherwise."""
    segments = np.asarray(droppers, dtype=np.float64)
    if segments.ndim != 3 or segments.shape[1:] != (2, 3):
        raise ValueError(
            f"droppers must have shape (n, 2, 3) (two ends x, y, z in m), got shape {segments.shape}"
        )
    return segments


def _require_geometry_tools() -> None:
    """ImportError with the install hint unless matplotlib's collections, tickers and mplot3d import."""
    try:
        for module in ("matplotlib.collections", "matplotlib.ticker", "mpl_toolkits.mplot3d.art3d"):
            importlib.import_module(module)
    except ImportError as error:
        raise ImportError(_INSTALL_HINT) from error


def _geometry_views(figure: Any) -> _Views:
    """The bird's-eye view above the top and side views, which share their x axis."""
    grid = figure.add_gridspec(3, 1, height_ratios=(1.6, 1.0, 1.0))
    bird = figure.add_subplot(grid[0], projection="3d")
    top = figure.add_subplot(grid[1])
    return _Views(bird, top, figure.add_subplot(grid[2], sharex=top))


def _draw_droppers(views: _Views, segments: NDArray[np.float64]) -> None:
    """Dropper segments of shape (n, 2, 3), as thin grey lines in the three views."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # type: ignore[import-untyped]

    scale = np.array([1.0, 1.0, _MM_PER_M])  # x, y in m; z in mm
    grey, thin = "0.55", 0.4
    views.bird.add_collection3d(Line3DCollection(list(segments * scale), colors=grey, linewidths=thin))
    views.top.add_collection(LineCollection(list(segments[:, :, [0, 1]]), colors=grey, linewidths=thin,
                                            label="droppers"))
    views.side.add_collection(LineCollection(list(segments[:, :, [0, 2]] * scale[[0, 2]]), colors=grey,
                                             linewidths=thin))


def _draw_wires(views: _Views, lines: Sequence[tuple[str, NDArray[np.float64]]]) -> int:
    """The wires' polylines, one colour per OCL and one line style per wire of it; returns the colours used."""
    colours: dict[str, str] = {}
    styles_used: dict[str, int] = {}
    for label, xyz in lines:
        ocl = label.split(":", 1)[0].strip()
        colour = colours.setdefault(ocl, f"C{len(colours) % 10}")
        linestyle = _LINE_STYLES[styles_used.get(ocl, 0) % len(_LINE_STYLES)]
        styles_used[ocl] = styles_used.get(ocl, 0) + 1
        style = {"color": colour, "linestyle": linestyle, "linewidth": 1.0}
        views.bird.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2] * _MM_PER_M, **style)
        views.top.plot(xyz[:, 0], xyz[:, 1], label=_plain(label), **style)
        views.side.plot(xyz[:, 0], xyz[:, 2] * _MM_PER_M, **style)
    return len(colours)


def _draw_panhead_path(views: _Views, path_m: NDArray[np.float64]) -> None:
    """The path of the panhead centre, shape (k, 3), as a black dashed line."""
    style = {"color": "k", "linestyle": (0, (4, 2)), "linewidth": 1.0}
    views.bird.plot(path_m[:, 0], path_m[:, 1], path_m[:, 2] * _MM_PER_M, **style)
    views.top.plot(path_m[:, 0], path_m[:, 1], label="panhead centre", **style)
    views.side.plot(path_m[:, 0], path_m[:, 2] * _MM_PER_M, **style)


def _draw_contact_points(views: _Views, point_sets: Sequence[tuple[str, NDArray[np.float64]]],
                         first_colour: int) -> None:
    """Each set of contact points as markers of its own shape, coloured on from colour ``C<first_colour>``."""
    for index, (label, xyz) in enumerate(point_sets):
        style = {
            "marker": _MARKERS[index % len(_MARKERS)], "color": f"C{(first_colour + index) % 10}",
            "edgecolors": "k", "linewidths": 0.4, "s": 22, "zorder": 3,
        }
        views.bird.scatter(xyz[:, 0], xyz[:, 1], xyz[:, 2] * _MM_PER_M, depthshade=False, **style)
        views.top.scatter(xyz[:, 0], xyz[:, 1], label=_plain(label), **style)
        views.side.scatter(xyz[:, 0], xyz[:, 2] * _MM_PER_M, **style)


def _finish_views(views: _Views, everything: NDArray[np.float64]) -> None:
    """Box aspect, projection, labels, titles and grids, once every artist is drawn; `everything` holds all the
    points drawn, shape (k, 3), for the bird's-eye box."""
    from matplotlib.ticker import MaxNLocator

    bird, top, side = views
    box, (lateral, vertical) = _box_aspect(everything)
    # mplot3d squares its axes, so a long, flat box fills little of the wide panel; the zoom widens it into
    # the panel's free sides, and the artists must then not be clipped to the square.
    bird.set_box_aspect(box, zoom=_BIRD_ZOOM)
    for artist in (*bird.lines, *bird.collections):
        artist.set_clip_on(False)
        artist.set_in_layout(False)  # their extent before the first draw is not the zoomed one
    bird.margins(0.02)
    bird.set_proj_type("ortho")  # parallel projection, as a drawing: no depth foreshortening of x
    bird.view_init(elev=22.0, azim=-70.0)
    bird.set_xlabel("x (m)", labelpad=8.0)
    bird.set_ylabel("y (m)", labelpad=8.0)
    bird.set_zlabel("z (mm)", labelpad=8.0)
    for axis in (bird.yaxis, bird.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    bird.set_title(f"bird's-eye view (y stretched x{lateral:.3g}, z x{vertical:.3g})")
    top.set_ylabel("y lateral (m)")
    top.set_title("top view")
    side.set_xlabel("x along the line (m)")
    side.set_ylabel("z height (mm)")
    side.set_title("side view")
    for axes in (top, side):
        axes.autoscale_view()  # collections added directly do not update the data limits' view
        axes.grid(True, linewidth=0.3)


def _sample_cells(
    time: NDArray[np.float64], mask: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Both edges of each sample's cell (midway to its neighbours) and the mask repeated for them, shape (2 n,).

    Shading between these instead of between the samples gives a lone marked sample a band one cell wide
    instead of none.
    """
    middles = 0.5 * (time[1:] + time[:-1])
    starts = np.concatenate([time[:1], middles])
    ends = np.concatenate([middles, time[-1:]])
    return np.column_stack([starts, ends]).ravel(), np.repeat(mask, 2)


def plot_wire_histories(
    path: str | os.PathLike[str],
    t_s: ArrayLike,
    wires: Sequence[str],
    *,
    contact_height_m: ArrayLike,
    gap_m: ArrayLike,
    contact_force_N: ArrayLike,
    horn_force_N: ArrayLike | None = None,
    title: str = "",
) -> Path:
    """Plot contact height, gap and contact force per wire against time as one PNG of three panels.

    The panels follow Koyama et al. (2021), Fig. 10, and share the time axis. A NaN sample (the wire does
    not cross the panhead) leaves a gap in the trace instead of a drop to zero.

    Parameters
    ----------
    path : str or os.PathLike
        Target PNG file; its folder must exist.
    t_s : array_like, shape (n,)
        Time in s.
    wires : sequence of str, length n_w
        Label (legend entry) of each wire, in the order of the arrays' second axis.
    contact_height_m : array_like, shape (n, n_w)
        Height of the contact point above rail in m, plotted in mm.
    gap_m : array_like, shape (n, n_w)
        Signed distance wire minus contact strip along the contact normal in m (negative: penetration),
        plotted in mm.
    contact_force_N : array_like, shape (n, n_w)
        Contact force in N.
    horn_force_N : array_like, shape (n, n_w), optional
        Contact force on the panhead horns in N; where it is positive the force panel is shaded in the
        wire's colour.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If ``wires`` is empty or an array does not have the shape (n, n_w).
    """
    time = _as_1d("t_s", t_s)
    labels = [_plain(str(label)) for label in wires]
    if not labels:
        raise ValueError("nothing to plot: wires is empty")
    shape = (time.size, len(labels))
    heights = _as_2d("contact_height_m", contact_height_m, shape)
    gaps = _as_2d("gap_m", gap_m, shape)
    forces = _as_2d("contact_force_N", contact_force_N, shape)
    horns = None if horn_force_N is None else _as_2d("horn_force_N", horn_force_N, shape)

    figure = _new_canvas(_HISTORY_FIGSIZE_IN)
    height, gap, force = figure.subplots(3, 1, sharex=True)
    for index, label in enumerate(labels):
        colour = f"C{index % 10}"
        height.plot(time, heights[:, index] * _MM_PER_M, color=colour, linewidth=1.0, label=label)
        gap.plot(time, gaps[:, index] * _MM_PER_M, color=colour, linewidth=1.0)
        force.plot(time, forces[:, index], color=colour, linewidth=1.0)
        horn = None if horns is None else horns[:, index]
        if horn is not None and np.any(horn > 0.0):
            cell_edges_s, in_contact = _sample_cells(time, horn > 0.0)
            force.fill_between(
                cell_edges_s, 0.0, 1.0, where=in_contact, transform=force.get_xaxis_transform(),
                color=colour, alpha=0.18, linewidth=0.0, label=f"{label}: horn contact",
            )
    gap.axhline(0.0, color="0.4", linewidth=0.6)
    height.set_ylabel("contact height (mm)")
    gap.set_ylabel("gap (mm)")
    force.set_ylabel("contact force (N)")
    force.set_xlabel("time (s)")
    for axes in (height, gap, force):
        axes.grid(True, linewidth=0.3)
    height.legend(loc="best", fontsize="small")
    if force.get_legend_handles_labels()[0]:
        force.legend(loc="best", fontsize="small")
    if title:
        figure.suptitle(_plain(title))
    return _save(figure, path)


# ------------------------------------------------------------------------------------------------ studies
STUDY_QUANTITIES = (("mean_N", "mean F_m (N)"), ("std_N", "standard deviation (N)"),
                    ("stat_max_N", "F_m + 3 sigma (N)"), ("stat_min_N", "F_m - 3 sigma (N)"),
                    ("max_N", "actual maximum (N)"), ("min_N", "actual minimum (N)"),
                    ("max_uplift_at_support_mm", "uplift at a support (mm)"),
                    ("contact_loss_percent", "contact loss (%)"))
"""The statistics a study plots, with their axis labels."""


def plot_study(out_dir: str | os.PathLike[str], study: Any, report: Mapping[str, Any]) -> list[Path]:
    """The pictures of a parameter study (:mod:`catsim_core.study`), written into ``out_dir``.

    - ``sweep.png`` when a numeric key varies (the first of the grid, else of the explicit cases): each statistic
      of the leading pantograph against it, one curve per value of the next varied key (or per scenario). Where
      the key is the speed and the case is the shipped EN 50318:2002 reconstruction, the standard's acceptance
      ranges at 250 and 300 km/h are drawn as bars.
    - ``tornado.png`` for a study with ``[sample]``: the Spearman rank correlation of each quantity with each
      sampled input, largest first (:func:`catsim_core.study.sensitivities`), and the share of samples inside
      the EN 50318:2002 ranges where they apply.

    Returns the files written (none if nothing applies).
    """
    out = Path(out_dir)
    recs = [r for r in report["cases"] if r["status"] in ("done", "cached") and r["statistics"]]
    written: list[Path] = []
    if not recs:
        return written
    numeric = [k for k in study.keys if k not in study.sampled_keys
               and all(isinstance(r["values"].get(k), int | float) and not isinstance(r["values"].get(k), bool)
                       for r in recs)]
    if numeric:
        written.append(_plot_sweep(out / "sweep.png", study, recs, numeric[0],
                                   next((k for k in study.keys if k != numeric[0] and k not in study.sampled_keys),
                                        None)))
    if study.sampled_keys:
        written.append(_plot_tornado(out / "tornado.png", study, report))
    return written


def _en50318_applies(recs: Sequence[Mapping[str, Any]]) -> bool:
    """Some cases are the shipped EN 50318:2002 reconstruction (whose ranges the bars are)."""
    return any(Path(r["scenario"]).name.startswith("en50318_2002") for r in recs)


def _plot_sweep(path: Path, study: Any, recs: Sequence[Mapping[str, Any]], key: str, group: str | None) -> Path:
    from catsim_core.study import statistic
    from catsim_core.validation import EN50318_2002_RANGES

    figure = _new_canvas((14.0, 7.5))
    axes = figure.subplots(2, 4, sharex=True).ravel()
    label = (lambda r: f"{group} = {r['values'].get(group)}") if group else \
        (lambda r: Path(r["scenario"]).stem)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in recs:
        groups.setdefault(label(r), []).append(r)
    bands = key == "operation.speed_km_h" and _en50318_applies(recs)
    for ax, (q, title) in zip(axes, STUDY_QUANTITIES):
        for name, members in groups.items():
            members = sorted(members, key=lambda r: r["values"][key])
            x = [r["values"][key] for r in members]
            y = [statistic(r, q) for r in members]
            ax.plot(x, y, marker="o", markersize=3, linewidth=1.0, label=_plain(str(name)) if len(groups) > 1 else None)
        if bands:
            for speed, ranges in EN50318_2002_RANGES.items():
                if q in ranges:
                    lo, hi = ranges[q]
                    ax.plot([speed, speed], [lo, hi], color="0.3", linewidth=4, alpha=0.35,
                            label="EN 50318:2002 range (its case)" if (q == "mean_N" and speed == 250.0) else None)
        ax.set_title(title, fontsize="medium")
        ax.grid(True, linewidth=0.3)
    for ax in axes[4:]:
        ax.set_xlabel(key)
    if len(groups) > 1 or bands:
        axes[0].legend(fontsize="x-small", loc="best")
    figure.suptitle(_plain(f"{study.source.name}: leading pantograph, {len(recs)} cases"))
    return _save(figure, path)


def _plot_tornado(path: Path, study: Any, report: Mapping[str, Any]) -> Path:
    from catsim_core.study import sensitivities

    quantities = [q for q, _ in STUDY_QUANTITIES]
    rho = sensitivities(study, report, quantities)
    figure = _new_canvas((14.0, 8.0))
    axes = figure.subplots(2, 4).ravel()
    for ax, (q, title) in zip(axes, STUDY_QUANTITIES):
        items = sorted(rho[q].items(), key=lambda kv: -abs(kv[1]) if math.isfinite(kv[1]) else 0.0)
        names = [k for k, _ in items][::-1]
        values = [0.0 if not math.isfinite(v) else v for _, v in items][::-1]
        ax.barh(range(len(names)), values, color=["C3" if v > 0 else "C0" for v in values])
        ax.set_yticks(range(len(names)), [".".join(n.split(".")[-2:]) for n in names], fontsize="x-small")
        ax.set_xlim(-1.0, 1.0)
        ax.axvline(0.0, color="0.3", linewidth=0.6)
        ax.set_title(title, fontsize="medium")
        ax.grid(True, axis="x", linewidth=0.3)
    for ax in axes[4:]:
        ax.set_xlabel("Spearman rank correlation")
    figure.suptitle(_plain(f"{study.source.name}: which input drives which quantity (leading pantograph, "
                    f"{report['n_done'] + report['n_cached']} samples)"))
    return _save(figure, path)
