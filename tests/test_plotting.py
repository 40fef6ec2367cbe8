"""Each plot function writes a PNG of its figure's size with a plot on it; matplotlib stays out of sys.modules
until a plot is drawn."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from catsim_core import plotting
from catsim_core.statistics import contact_force_statistics, lowpass_zero_phase

pytest.importorskip("matplotlib")

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_ROOT = Path(__file__).resolve().parents[1]


def _assert_png(path: Path, size_px: tuple[int, int] = (1200, 540)) -> None:
    """A PNG of ``size_px`` (width, height: the figure's inches at 120 dpi, 10 x 4.5 in by default) with a plot
    on it: more than 2 % of its pixels differ from the background in its corner (none on a blank canvas, 1.8 % on
    one bare pair of axes; about 4 % on the plots below)."""
    from matplotlib.image import imread

    data = path.read_bytes()
    assert data.startswith(_PNG_SIGNATURE)
    pixels = imread(path)
    assert (pixels.shape[1], pixels.shape[0]) == size_px
    drawn = np.any(np.abs(pixels - pixels[0, 0]) > 0.1, axis=-1)
    assert drawn.mean() > 0.02


_WITHOUT_MATPLOTLIB = """
import sys
sys.modules["matplotlib"] = None  # an import of it now fails as if it were not installed
from catsim_core import plotting
print(plotting.plots_available())
try:
    plotting.plot_profile("x.png", [0.0, 1.0], {"a": [1.0, 2.0]}, ylabel="y", title="t")
except ImportError as err:
    print("ImportError", err)
"""
_WHICH_SOURCES = """
import pathlib
print(pathlib.Path(plotting.__file__).resolve())
"""


def test_plots_available_follows_matplotlib(tmp_path: Path) -> None:
    """True here, with matplotlib installed; False in a Python where it cannot be found, where a plot asks for
    it to be installed instead of failing deep inside."""
    assert plotting.plots_available()
    # the sources under test, not whatever catsim_core the interpreter would find from tmp_path (an installed
    # copy, or another checkout's editable install)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(_ROOT), os.environ.get("PYTHONPATH")]))}
    run = subprocess.run([sys.executable, "-c", _WITHOUT_MATPLOTLIB + _WHICH_SOURCES], capture_output=True,
                         text=True, check=True, cwd=tmp_path, env=env)
    first, second, sources = run.stdout.strip().splitlines()
    assert Path(sources) == Path(plotting.__file__).resolve()
    assert first == "False"
    assert second.startswith("ImportError") and "matplotlib" in second


def test_plot_contact_force(tmp_path: Path) -> None:
    dt_s = 1e-3
    t = np.arange(4000) * dt_s
    force = 120.0 + 30.0 * np.sin(2 * np.pi * 1.4 * t) + 10.0 * np.sin(2 * np.pi * 45.0 * t)
    mask = (t >= 1.0) & (t < 3.0)
    stats = contact_force_statistics(force, dt_s, mask)

    path = plotting.plot_contact_force(
        tmp_path / "force.png", t, force, lowpass_zero_phase(force, dt_s), stats, mask, title="pan1"
    )

    assert path == tmp_path / "force.png"
    _assert_png(path)


def test_plot_contact_force_without_stats_or_window(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 200)
    _assert_png(plotting.plot_contact_force(tmp_path / "f.png", t, 100 + t, 100 + t))


def test_plot_heights(tmp_path: Path) -> None:
    x = np.linspace(0.0, 120.0, 500)
    series = {"contact point": 5.3 + 0.05 * np.sin(2 * np.pi * x / 60), "panhead": 5.29 + 0.0 * x}
    _assert_png(plotting.plot_heights(tmp_path / "heights.png", x, series, title="passage"))


def test_a_dollar_in_a_name_or_title_is_drawn_as_it_is(tmp_path: Path) -> None:
    """A line named 'Line $a^$ test' (mathtext would parse '$a^$' and fail) in a title and a legend label."""
    x = np.linspace(0.0, 120.0, 50)
    name = "Line $a^$ test"
    _assert_png(plotting.plot_heights(tmp_path / "h.png", x, {name: 5.3 + 0.0 * x}, title=f"{name}: passage"))
    t = np.arange(3000) * 1e-3
    _assert_png(plotting.plot_wire_histories(tmp_path / "w.png", t, [name, "side $"], **_wire_histories(t),
                                             title=name), (1200, 960))
    _assert_png(plotting.plot_contact_force(tmp_path / "f.png", t, 100 + t, 100 + t, title=f"$ {name}"))


def test_plot_profile(tmp_path: Path) -> None:
    x = np.linspace(0.0, 60.0, 121)
    profiles = {"elasticity": 0.4 + 0.2 * np.sin(np.pi * x / 60) ** 2}
    _assert_png(plotting.plot_profile(tmp_path / "elasticity.png", x, profiles, "elasticity (mm/N)", "span"))


def test_mismatched_trace_raises(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="panhead"):
        plotting.plot_heights(tmp_path / "h.png", np.arange(10.0), {"panhead": np.arange(9.0)})


def _crossing_section(n_points: int = 2000) -> dict[str, np.ndarray]:
    """Two OCLs over 200 m: the side track's contact wire crosses the main one at x = 120 m."""
    x = np.linspace(0.0, 200.0, n_points)
    phase = (x % 50.0) / 50.0
    stagger = 0.2 * (1.0 - 2.0 * np.abs(2.0 * phase - 1.0))
    sag = 4.0 * phase * (1.0 - phase)
    y_side = 2.5 * (1.0 - x / 120.0)
    lines = {
        "main: contact wire": np.column_stack([x, stagger, np.full_like(x, 5.0)]),
        "main: messenger": np.column_stack([x, stagger, 6.2 - sag]),
        "side: contact wire": np.column_stack([x, y_side + stagger, np.full_like(x, 5.06)]),
        "side: messenger": np.column_stack([x, y_side + stagger, 6.26 - sag]),
    }
    for name in ("side: contact wire", "side: messenger"):
        lines[name][x > 170.0] = np.nan  # the side OCL ends: NaN rows must leave the line open
    return lines


def test_plot_geometry(tmp_path: Path) -> None:
    lines = _crossing_section()
    wires = list(lines.items())
    # Ten lines of 2000 points, the size the function is meant to stay fast for.
    wires += [(f"ocl{i}: contact wire", lines["main: contact wire"] + [0.0, 3.0 + i, 0.0]) for i in range(6)]
    every_5_m = slice(None, None, 50)
    droppers = np.stack([lines["main: contact wire"][every_5_m], lines["main: messenger"][every_5_m]], axis=1)
    x = lines["main: contact wire"][:, 0]
    pan = np.column_stack([x, np.clip(2.5 * (1.0 - x / 120.0), 0.0, None), np.full_like(x, 4.99)])
    contact_points = [
        ("main wire contact points", lines["main: contact wire"][x > 110.0][::40]),
        ("side wire contact points", lines["side: contact wire"][x < 130.0][::40]),
        ("horn contacts", np.empty((0, 3))),
    ]

    path = plotting.plot_geometry(
        tmp_path / "geometry.png", wires, pantograph_path_m=pan, contact_points=contact_points,
        droppers=droppers, title="crossing section",
    )

    assert path == tmp_path / "geometry.png"
    _assert_png(path, (1440, 1200))


def test_plot_geometry_accepts_a_mapping_and_nans(tmp_path: Path) -> None:
    wire = _crossing_section(200)["side: contact wire"]
    wire[50:60] = np.nan
    points = {"contact": np.array([[10.0, 0.1, 5.0], [np.nan, np.nan, np.nan]])}
    _assert_png(plotting.plot_geometry(tmp_path / "g.png", {"side: contact wire": wire}, contact_points=points),
                (1440, 1200))


def test_box_aspect_stretches_flat_extents_to_the_minimum_sides() -> None:
    # 200 m long, 5 m wide, 1.5 m high: both short sides are raised to their minimum.
    points = np.array([[0.0, 0.0, 5.0], [200.0, 5.0, 6.5]])
    sides, factors = plotting._box_aspect(points)
    assert sides == pytest.approx((1.0, 0.3, 0.2))
    assert factors == pytest.approx((0.3 / (5.0 / 200.0), 0.2 / (1.5 / 200.0)))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"wires": [("main: contact wire", np.zeros((10, 2)))]},
         r"wires\['main: contact wire'\] must have shape \(k, 3\).*got shape \(10, 2\)"),
        ({"droppers": np.zeros((4, 3))}, r"droppers must have shape \(n, 2, 3\).*got shape \(4, 3\)"),
        ({"pantograph_path_m": np.zeros(10)}, r"pantograph_path_m must have shape \(k, 3\)"),
        ({"contact_points": [("horn contacts", np.zeros((3, 3, 1)))]},
         r"contact_points\['horn contacts'\] must have shape \(k, 3\)"),
        ({"wires": []}, "wires is empty"),
    ],
)
def test_plot_geometry_wrong_shape_raises(tmp_path: Path, arguments: dict[str, object], message: str) -> None:
    keywords: dict[str, object] = {"wires": [("main: contact wire", np.zeros((10, 3)))], **arguments}
    with pytest.raises(ValueError, match=message):
        plotting.plot_geometry(tmp_path / "g.png", **keywords)  # type: ignore[arg-type]
    assert not (tmp_path / "g.png").exists()


def _wire_histories(t: np.ndarray) -> dict[str, np.ndarray]:
    """Two wires, main and side (columns): the main wire is met at 2.3 s (horns from 2.15 s), the side wire
    is left at 2.9 s; NaN where off the head."""
    on_main = t >= 2.3
    on_side = t < 2.9
    return {
        "contact_height_m": np.column_stack([np.where(on_main, 5.0 + 0.01 * np.sin(20.0 * t), np.nan),
                                             np.where(on_side, 5.06 - 0.02 * t, np.nan)]),
        "gap_m": np.column_stack([np.where(t >= 2.0, np.clip(0.2 * (2.3 - t), -0.002, None), np.nan),
                                  np.where(on_side, np.where(t < 2.4, -0.002, 0.03 * (t - 2.4)), np.nan)]),
        "contact_force_N": np.column_stack([np.where(on_main, 60.0 + 10.0 * np.sin(60.0 * t), np.nan),
                                            np.where(on_side, np.where(t < 2.4, 90.0, 0.0), np.nan)]),
        "horn_force_N": np.column_stack([np.where((t >= 2.15) & (t < 2.3), 15.0, 0.0), np.zeros(t.shape)]),
    }


def test_plot_wire_histories(tmp_path: Path) -> None:
    t = np.arange(3000) * 1e-3
    path = plotting.plot_wire_histories(tmp_path / "histories.png", t, ["main contact wire", "side contact wire"],
                                        **_wire_histories(t), title="crossing")
    assert path == tmp_path / "histories.png"
    _assert_png(path, (1200, 960))


def test_sample_cells_give_a_lone_sample_its_cell() -> None:
    t = np.array([0.0, 1.0, 2.0, 4.0])
    edges, marked = plotting._sample_cells(t, np.array([False, True, False, False]))
    assert edges.tolist() == [0.0, 0.5, 0.5, 1.5, 1.5, 3.0, 3.0, 4.0]
    assert marked.tolist() == [False, False, True, True, False, False, False, False]


def test_plot_wire_histories_with_a_wire_never_met(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 100)
    never = np.full((t.size, 1), np.nan)
    _assert_png(plotting.plot_wire_histories(tmp_path / "h.png", t, ["side"], contact_height_m=never, gap_m=never,
                                             contact_force_N=never), (1200, 960))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"gap_m": np.zeros((99, 1))}, r"gap_m must have shape \(n, n_w\) = \(100, 1\), got shape \(99, 1\)"),
        ({"gap_m": np.zeros(100)}, r"gap_m must have shape \(n, n_w\) = \(100, 1\), got shape \(100,\)"),
        ({"horn_force_N": np.zeros((100, 2))}, r"horn_force_N must have shape \(n, n_w\) = \(100, 1\)"),
    ],
)
def test_plot_wire_histories_wrong_shape_raises(tmp_path: Path, change: dict[str, np.ndarray], message: str) -> None:
    t = np.linspace(0.0, 1.0, 100)
    column = np.ones((t.size, 1))
    arrays = {"contact_height_m": 5.0 * column, "gap_m": 0.0 * column, "contact_force_N": 100.0 * column, **change}
    with pytest.raises(ValueError, match=message):
        plotting.plot_wire_histories(tmp_path / "h.png", t, ["main"], **arrays)
    assert not (tmp_path / "h.png").exists()


def test_plot_wire_histories_wrong_time_shape_raises(tmp_path: Path) -> None:
    empty = np.zeros((10, 0))
    with pytest.raises(ValueError, match=r"t_s must have shape \(n,\), got shape \(10, 2\)"):
        plotting.plot_wire_histories(tmp_path / "h.png", np.zeros((10, 2)), [], contact_height_m=empty,
                                     gap_m=empty, contact_force_N=empty)
    with pytest.raises(ValueError, match="wires is empty"):
        plotting.plot_wire_histories(tmp_path / "h.png", np.zeros(10), [], contact_height_m=empty, gap_m=empty,
                                     contact_force_N=empty)


def test_import_does_not_load_matplotlib() -> None:
    root = Path(__file__).resolve().parents[1]
    code = "import sys, catsim_core.plotting, catsim_core.statistics, catsim_core.results; " \
        "print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
