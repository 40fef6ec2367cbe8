"""The contact wire's cubic: the beam's own interpolation, a smooth static shape, and the point compliance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from catsim_core.fem import beam
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.blas import OneBlasThread
from catsim_core.wire_shape import (
    hermite_offsets,
    joint_neighbours,
    offset_from_chord,
    smooth_offset,
    static_bends,
    unit_load,
)


def _element(rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
    """A wire-like element (mostly along X, some stagger and slope), a position on it."""
    a = rng.normal(size=3)
    b = a + np.array([0.25, 0.02 * rng.normal(), 0.005 * rng.normal()])
    length, frames = beam.element_frames(a[None], b[None])
    return frames[0], float(length[0]), float(rng.uniform())


def test_unit_load_is_the_consistent_load_of_the_beams_interpolation() -> None:
    """``unit_load`` = ``P^T n`` with ``P`` the beam's point interpolation (forces and moments)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        frame, h, s = _element(rng)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        expected = beam.point_interpolation(frame, h, s).T @ n
        np.testing.assert_allclose(unit_load(s, n, frame[0], h), expected, rtol=0, atol=1e-14)


def test_offset_from_chord_is_the_beams_interpolation_less_the_chord() -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        frame, h, s = _element(rng)
        d = rng.normal(size=12)
        chord = (1.0 - s) * d[0:3] + s * d[6:9]
        expected = beam.point_interpolation(frame, h, s) @ d - chord
        np.testing.assert_allclose(offset_from_chord(s, np.zeros((2, 3)), frame[0], h, d), expected, atol=1e-14)


def test_hermite_offsets_vanish_at_the_nodes_and_peak_at_a_third() -> None:
    for s in (0.0, 1.0):
        assert hermite_offsets(s) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    h10, h11, phi = hermite_offsets(1.0 / 3.0)
    assert h10 == pytest.approx(4.0 / 27.0)
    assert h11 == pytest.approx(-2.0 / 27.0)
    assert phi == pytest.approx(2.0 / 27.0)


def test_static_shape_through_a_parabola_of_uneven_nodes_is_the_parabola() -> None:
    """Nodes on ``z = kappa x^2 / 2`` at uneven spacing: the common tangents are the parabola's, so the cubic
    between nodes is the parabola itself (a cubic through two points with their exact tangents), where
    the chords would be off by up to ``kappa h^2 / 8``."""
    kappa = 2e-3
    x = np.cumsum(np.r_[0.0, np.random.default_rng(3).uniform(0.1, 0.4, 12)])
    nodes = np.c_[np.arange(12), np.arange(1, 13)]
    pos = np.zeros((13, 3))
    pos[:, 0], pos[:, 2] = x, 0.5 * kappa * x**2
    ends = pos[nodes]
    bend = static_bends(nodes, ends)
    for e in range(1, 11):  # interior elements: both ends join another element
        for s in (0.2, 0.5, 0.7):
            h10, h11, _ = hermite_offsets(s)
            point = (1 - s) * ends[e, 0] + s * ends[e, 1] + h10 * bend[e, 0] + h11 * bend[e, 1]
            # exact but for the chord lengths standing in for the x spacing (a relative error of slope^2)
            assert point[2] == pytest.approx(0.5 * kappa * point[0] ** 2, rel=1e-6)
    # a wire's end keeps its chord there
    np.testing.assert_array_equal(bend[0, 0], 0.0)
    np.testing.assert_array_equal(bend[-1, 1], 0.0)


@pytest.fixture(scope="module")
def en_model():
    with OneBlasThread():
        return build_model(load_scenario(bundled_scenario("en50318_2002")))


@pytest.mark.parametrize("rest_shape", ["straight", "installed"])
def test_static_wire_is_smooth_across_a_steady_arm(en_model, rest_shape: str) -> None:
    """At a support the design chords meet at a corner (the steady arm holds about 200 N of a 20 kN wire,
    a slope change of about 0.01 rad); the wire the panhead slides on has one slope there. A wire straight
    when free of bending rounds the corner in the static state: the static chords beside the steady arm
    then turn by less (0.0066 rad at 0.25 m); with the installed polyline free of bending they keep it."""
    model = en_model if rest_shape == "straight" else build_model(
        load_scenario(bundled_scenario("en50318_2002"), [f'line.contact_wire_rest_shape="{rest_shape}"']))
    line = model.system.line
    x_sup = 300.0
    ends = line.wire_static_m
    left = int(np.flatnonzero(np.isclose(ends[:, 1, 0], x_sup))[0])
    right = left + 1
    assert ends[right, 0, 0] == pytest.approx(x_sup)
    zero = np.zeros(line.n)

    def slope(element: int, s: float) -> float:
        ds = 1e-6
        a, b = line.wire_point_m(element, s - ds, zero), line.wire_point_m(element, s + ds, zero)
        return float((b[2] - a[2]) / (b[0] - a[0]))

    def chord_slope(x: np.ndarray) -> float:
        return float((x[1, 2] - x[0, 2]) / (x[1, 0] - x[0, 0]))

    design = model.network.structure.positions_m[model.network.structure.beams.nodes[[left, right]]]
    design_corner = chord_slope(design[0]) - chord_slope(design[1])
    static_corner = chord_slope(ends[left]) - chord_slope(ends[right])
    assert design_corner > 0.008
    if rest_shape == "straight":
        assert 0.5 * design_corner < static_corner < 0.8 * design_corner
    else:
        assert static_corner == pytest.approx(design_corner, rel=1e-4)
    assert slope(left, 1.0 - 1e-5) == pytest.approx(slope(right, 1e-5), abs=1e-6)


def _point_compliance(model, element: int, s: float, k_lu) -> float:
    """Static compliance of the line at ``s`` on a contact-wire element along the vertical (m/N)."""
    dofs, w = model.system.line.contact_element_vector(element, s, np.array([0.0, 0.0, 1.0]))
    f = np.zeros(model.system.line.n)
    f[dofs] = w
    return float(w @ k_lu.solve(f)[dofs])


def _ripple(c: np.ndarray) -> float:
    """Largest departure of compliances at equally spaced ``s`` from the straight line between the nodes'
    values, as a fraction of their mean."""
    trend = np.linspace(c[0], c[-1], len(c))
    return float(np.abs(c - trend).max() / c.mean())


@pytest.mark.parametrize("x_m", [330.0, 315.0, 301.0, 299.75])
def test_point_compliance_along_an_element_has_no_element_ripple(en_model, x_m: float) -> None:
    """The compliance the panhead meets along an element (the beam's cubic, no in-element correction)
    follows the line's trend between nodes: its departure from the straight line between the nodes'
    values is below 0.15 % of the compliance, at mid-span (a dropper), inside the span and on both sides
    of a steady arm (measured: 0.01-0.15 %; the largest, beside the mid-span dropper, is mostly the line's
    own: the same 0.25 m on a 0.0625 m mesh departs by 0.12 %). The chord alone dips by 0.43-0.80 % there,
    the chord with a taut string's kink ``s (1 - s) h / T`` (the scheme before this one) bulges by
    0.26-0.48 %: either makes the contact stiffness, and the force, ripple at the element-passing frequency
    V / h. (With the tension on the chords only, ``solver.tension_stiffness = "chord"``, the figures were
    0.02-0.12, 0.45-0.86 and 0.23-0.42 %: the chord's ratio to the cubic, 2.85 beside the dropper now, was 3.7.)"""
    line = en_model.system.line
    lu = spla.splu((line.k_struct + line.clamp_stiffness()).tocsc())
    element = int(np.flatnonzero(np.isclose(line.wire_static_m[:, 0, 0], x_m))[0])
    ss = np.linspace(0.0, 1.0, 9)
    up = np.array([0.0, 0.0, 1.0])
    cubic = np.array([_point_compliance(en_model, element, s, lu) for s in ss])
    dofs = line.wire_dofs[element].ravel()
    keep = dofs >= 0
    chord = []
    for s in ss:
        w = np.concatenate([(1 - s) * up, s * up])[keep]
        f = np.zeros(line.n)
        f[dofs[keep]] = w
        chord.append(float(w @ lu.solve(f)[dofs[keep]]))
    string = np.array(chord) + ss * (1 - ss) * line.wire_lengths_m[element] / line.wire_tension_N[element]
    assert _ripple(cubic) < 1.5e-3
    assert _ripple(np.array(chord)) > 2.5 * _ripple(cubic)
    assert _ripple(string) > 1.5 * _ripple(cubic)


def test_joint_neighbours_link_the_elements_of_one_wire_and_stop_at_ends_and_branches() -> None:
    # a wire 0-1-2-3 and a branch 2-4 leaving node 2: node 2 is no simple joint
    nodes = np.array([[0, 1], [1, 2], [2, 3], [2, 4]])
    np.testing.assert_array_equal(joint_neighbours(nodes), [[-1, 1], [0, -1], [-1, -1], [-1, -1]])
    straight = np.c_[np.arange(4), np.arange(1, 5)]
    np.testing.assert_array_equal(joint_neighbours(straight), [[-1, 1], [0, 2], [1, 3], [2, -1]])


def test_smooth_offset_is_the_static_shapes_rule_for_any_positions() -> None:
    """The smooth wire of the damper's rate takes its tangents by :func:`static_bends`'s parabola rule; on
    nodes of ``z = kappa x^2 / 2`` it is the parabola (up to the chord lengths standing in for the spacing),
    and with no neighbour on a side the end keeps the chord's tangent."""
    kappa = 3e-3
    x = np.cumsum(np.r_[0.0, np.random.default_rng(5).uniform(0.1, 0.4, 6)])
    pos = np.zeros((7, 3))
    pos[:, 0], pos[:, 2] = x, 0.5 * kappa * x**2
    nodes = np.c_[np.arange(6), np.arange(1, 7)]
    ends = pos[nodes]
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    bend = static_bends(nodes, ends)
    for e in (1, 3):
        for s in (0.25, 0.6):
            h10, h11, _ = hermite_offsets(s)
            got = smooth_offset(s, ends[[e - 1, e, e + 1]], lengths[[e - 1, e, e + 1]])
            np.testing.assert_allclose(got, h10 * bend[e, 0] + h11 * bend[e, 1], rtol=0, atol=1e-15)
            point = (1 - s) * ends[e, 0] + s * ends[e, 1] + got
            assert point[2] == pytest.approx(0.5 * kappa * point[0] ** 2, rel=1e-5)
    no_left = ends[[0, 0, 1]].copy()
    no_left[0] = np.nan
    h10, h11, _ = hermite_offsets(0.4)
    np.testing.assert_allclose(smooth_offset(0.4, no_left, lengths[[0, 0, 1]]), h11 * bend[0, 1], atol=1e-15)


def test_the_sliding_wire_is_the_contact_wire_at_rest_and_under_a_rigid_translation(en_model) -> None:
    """``sliding_offset_m`` (the smooth wire of the damper's rate less the cubic) is zero at the static state
    (by construction: the smooth wire's static part is taken as the cubic's), and stays zero when every wire DOF moves by one
    translation (chords and tangents unchanged, no rotations): a slide term then counts only the bends the
    motion makes. Checked on every contact-wire element, ends and steady arms included."""
    line = en_model.system.line
    zero = np.zeros(line.n)
    shift = np.zeros(line.n)
    translations = line.wire_dofs[line.wire_dofs >= 0]
    dof_axis = np.zeros(line.n, int)
    for k in range(3):
        dof_axis[line.wire_dofs[:, :, k][line.wire_dofs[:, :, k] >= 0]] = k
    shift[translations] = np.array([0.01, -0.02, 0.03])[dof_axis[translations]]
    near = line.wire_neighbours
    worst, checked = 0.0, 0
    for e in range(len(line.wire_lengths_m)):
        # an element next to a fixed node (a wire's anchored end) is not moved rigidly by the shift
        rigid = all(line.wire_dofs[k].min() >= 0 for k in (e, *near[e]) if k >= 0)
        for s in (0.0, 0.3, 0.8):
            worst = max(worst, float(np.abs(line.sliding_offset_m(e, s, zero)).max()))
            if rigid:
                worst = max(worst, float(np.abs(line.sliding_offset_m(e, s, shift)).max()))
                checked += 1
    assert worst < 1e-12
    assert checked > 0.9 * 3 * len(line.wire_lengths_m)


def test_the_contact_kink_is_the_element_mean_of_a_strings_or_none(en_model) -> None:
    """``solver.contact_kink``: the mean of the string's kink ``s (1 - s) h / T`` over the element, ``h / (6 T)``
    (2.1e-6 m/N for 0.25 m at 20 kN), at every ``s``; with ``"none"`` nothing."""
    import dataclasses

    line = en_model.system.line
    h, tension = float(line.wire_lengths_m[100]), float(line.wire_tension_N[100])
    for s in (0.0, 0.3, 1.0):
        assert line.contact_local_compliance(100, s) == pytest.approx(h / (6.0 * tension), rel=1e-12)
    assert h / (6.0 * tension) == pytest.approx(2.08e-6, rel=0.01)
    assert dataclasses.replace(line, contact_kink=False).contact_local_compliance(100, 0.3) == 0.0
    none = build_model(load_scenario(bundled_scenario("en50318_2002"), ['solver.contact_kink="none"']))
    assert none.system.line.contact_kink is False and en_model.system.line.contact_kink is True
