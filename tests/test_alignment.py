"""Tests of the track alignment (catsim_core.alignment), each against its closed form."""

import math
import tomllib

import numpy as np
import pytest
from scipy.special import fresnel

from catsim_core.alignment import Alignment, TrackParams, straight_track
from catsim_core.params import ParameterError, load_dataclass


def build(table: dict) -> Alignment:
    return Alignment.from_params(load_dataclass(TrackParams, table))


def load_error(table: dict) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        load_dataclass(TrackParams, table)
    return info.value


def transition_table(radius_m: float, circle_m: float, transition_m: float) -> dict:
    return {"name": "curve", "origin_m": [100.0, -50.0, 20.0], "heading_deg": 30.0, "horizontal": [
        {"kind": "straight", "length_m": 150.0},
        {"kind": "clothoid", "length_m": transition_m, "end_radius_m": radius_m},
        {"kind": "circle", "length_m": circle_m, "radius_m": radius_m},
        {"kind": "clothoid", "length_m": transition_m, "start_radius_m": radius_m},
        {"kind": "straight", "length_m": 200.0},
    ]}


@pytest.mark.parametrize("radius_m", [1000.0, -650.0])
def test_circle_points_at_radius_heading_and_curvature(radius_m):
    theta0 = math.radians(-40.0)
    length = 5000.0  # more than a full turn of the R = 650 m circle
    a = build({"origin_m": [10.0, 20.0, 0.0], "heading_deg": -40.0,
               "horizontal": [{"kind": "circle", "length_m": length, "radius_m": radius_m}]})
    centre = np.array([10.0, 20.0]) + radius_m * np.array([-math.sin(theta0), math.cos(theta0)])
    s = np.linspace(0.0, length, 1001)
    distance = np.linalg.norm(a.point(s)[:, :2] - centre, axis=1)
    np.testing.assert_allclose(distance, abs(radius_m), rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.heading_rad(s), theta0 + s / radius_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.curvature_1_m(s), 1.0 / radius_m, rtol=1e-15)
    assert a.heading_rad(length) - a.heading_rad(0.0) == pytest.approx(length / radius_m, abs=1e-12)


def test_clothoid_from_straight_matches_fresnel_integrals():
    radius, length = 800.0, 150.0
    a = build({"horizontal": [{"kind": "clothoid", "length_m": length, "end_radius_m": radius}]})
    s = np.linspace(0.0, length, 31)
    np.testing.assert_allclose(a.curvature_1_m(s), s / (radius * length), rtol=0, atol=1e-15)
    scale = math.sqrt(math.pi * radius * length)
    fresnel_s, fresnel_c = fresnel(length / scale)
    np.testing.assert_allclose(a.point(length), [scale * fresnel_c, scale * fresnel_s, 0.0], rtol=0, atol=1e-9)
    assert a.heading_rad(length) == pytest.approx(length / (2 * radius), abs=1e-14)
    fs, fc = fresnel(s / scale)  # every point, not only the end
    np.testing.assert_allclose(a.point(s)[:, :2], np.column_stack([scale * fc, scale * fs]), rtol=0, atol=1e-9)


def test_compound_clothoid_between_radii_is_a_piece_of_the_fresnel_spiral():
    # A clothoid from R1 to R2 over L is the part [u0, u0 + L] of the spiral of sharpness c = (1/R2 - 1/R1) / L
    # from a straight, u0 = c^-1 / R1, moved to the origin and rotated to the start heading.
    r1, r2, length, heading = -2000.0, -400.0, 300.0, math.radians(75.0)
    a = build({"heading_deg": 75.0, "origin_m": [3.0, 4.0, 0.0], "horizontal": [
        {"kind": "clothoid", "length_m": length, "start_radius_m": r1, "end_radius_m": r2}]})
    c = (1 / r2 - 1 / r1) / length
    u0 = (1 / r1) / c
    scale = math.sqrt(math.pi / abs(c))

    def spiral(u):
        fs, fc = fresnel(u / scale)
        return np.column_stack([scale * fc, math.copysign(scale, c) * fs])

    s = np.linspace(0.0, length, 7)
    base = spiral(u0 + s) - spiral(np.array([u0]))
    rot = heading - c * u0**2 / 2
    expected = np.array([3.0, 4.0]) + base @ np.array([[math.cos(rot), math.sin(rot)],
                                                        [-math.sin(rot), math.cos(rot)]])
    np.testing.assert_allclose(a.point(s)[:, :2], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.heading_rad(s), heading + s / r1 + c * s**2 / 2, rtol=0, atol=1e-13)


def test_transition_curve_alignment_is_g1_and_curvature_continuous():
    radius, circle, transition = 1200.0, 500.0, 120.0
    a = build(transition_table(radius, circle, transition))
    eps = 1e-6
    for sj in a.horizontal_starts_m[1:]:
        before, after = a.point(sj - eps), a.point(sj + eps)
        t_before, t_after = a.frame(sj - eps)[:, 0], a.frame(sj + eps)[:, 0]
        np.testing.assert_allclose(before + eps * t_before, after - eps * t_after, rtol=0, atol=1e-9)
        assert a.heading_rad(sj + eps) - a.heading_rad(sj - eps) == pytest.approx(0.0, abs=2 * eps / radius + 1e-12)
        assert a.curvature_1_m(sj + eps) - a.curvature_1_m(sj - eps) == pytest.approx(
            0.0, abs=2 * eps / (radius * transition) + 1e-15)
    total = a.heading_rad(a.length_m) - a.heading_rad(0.0)
    assert total == pytest.approx(circle / radius + 2 * transition / (2 * radius), abs=1e-13)
    # plan derivative of the position is the unit tangent (central differences, error h^2 kappa / 6)
    s = np.linspace(1.0, a.length_m - 1.0, 400)
    h = 1e-3
    dp = (a.point(s + h) - a.point(s - h))[:, :2] / (2 * h)
    heading = a.heading_rad(s)
    np.testing.assert_allclose(dp, np.column_stack([np.cos(heading), np.sin(heading)]), rtol=0, atol=1e-9)


def test_toml_table_loads_and_track_length_is_the_sum():
    text = """
    name = "curve R1000"
    origin_m = [0.0, 0.0, 0.0]
    heading_deg = 0.0
    vertical_curve_radius_m = 10000.0

    [[horizontal]]
    kind = "straight"
    length_m = 200.0

    [[horizontal]]
    kind = "clothoid"
    length_m = 100.0
    end_radius_m = 1000.0

    [[horizontal]]
    kind = "circle"
    length_m = 300.0
    radius_m = 1000.0

    [[vertical]]
    length_m = 300.0
    gradient_permille = 0.0

    [[vertical]]
    length_m = 300.0
    gradient_permille = 10.0

    [[cant]]
    length_m = 200.0

    [[cant]]
    length_m = 100.0
    end_cant_m = 0.1

    [[cant]]
    length_m = 300.0
    start_cant_m = 0.1
    end_cant_m = 0.1
    """
    p = load_dataclass(TrackParams, tomllib.loads(text))
    a = Alignment.from_params(p)
    assert a.length_m == p.length_m == 600.0
    assert a.cant_m(250.0) == pytest.approx(0.05, abs=1e-15)
    assert a.gradient(599.0) == pytest.approx(0.010, abs=1e-15)


def test_vertical_profile_gradients_and_vertical_curves():
    rv, g1, g2, g3 = 5000.0, 0.0, 0.012, -0.006
    a = build({"origin_m": [0.0, 0.0, 7.0], "horizontal": [{"kind": "straight", "length_m": 1500.0}],
               "vertical_curve_radius_m": rv, "vertical": [
                   {"length_m": 400.0, "gradient_permille": 1000 * g1},
                   {"length_m": 500.0, "gradient_permille": 1000 * g2},
                   {"length_m": 600.0, "gradient_permille": 1000 * g3}]})
    # constant gradient between the curves: z = z0 + g s on the tangent lines
    t1, t2 = rv * abs(g2 - g1) / 2, rv * abs(g3 - g2) / 2
    s = np.linspace(0.0, 400.0 - t1, 20)
    np.testing.assert_allclose(a.point(s)[:, 2], 7.0 + g1 * s, rtol=0, atol=1e-12)
    s = np.linspace(400.0 + t1, 900.0 - t2, 20)
    np.testing.assert_allclose(a.point(s)[:, 2], 7.0 + g1 * 400.0 + g2 * (s - 400.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.gradient(s), g2, rtol=0, atol=1e-15)
    # inside the curves d2z/ds2 = +1/R_v (sag) and -1/R_v (crest)
    h = 0.5
    for centre, sign in ((400.0, 1.0), (900.0, -1.0)):
        s = centre + np.linspace(-10.0, 10.0, 5)
        z = a.point(np.concatenate([s - h, s, s + h]))[:, 2].reshape(3, -1)
        np.testing.assert_allclose((z[0] - 2 * z[1] + z[2]) / h**2, sign / rv, rtol=1e-6)
    # the gradient is continuous: it changes by at most |d2z/ds2| ds over a small step
    s = np.linspace(0.0, 1500.0, 150001)
    assert np.max(np.abs(np.diff(a.gradient(s)))) <= 0.01 / rv * (1 + 1e-9)


def test_cant_roll_angle_and_lean_toward_curve_centre():
    b, cant = 1.5, 0.15
    for radius in (900.0, -900.0):
        a = build({"horizontal": [{"kind": "circle", "length_m": 400.0, "radius_m": radius}],
                   "cant_reference_m": b, "cant": [{"length_m": 400.0, "start_cant_m": cant, "end_cant_m": cant}]})
        s = np.linspace(0.0, 400.0, 9)
        roll = math.asin(cant / b)
        np.testing.assert_allclose(a.cant_rad(s), math.copysign(roll, radius), rtol=1e-15)
        frames = a.frame(s)
        level = a.frame(s, cant=False)
        lean = np.einsum("ki,ki->k", frames[:, :, 2], level[:, :, 1])  # n' . l = sin(phi)
        np.testing.assert_allclose(lean, math.copysign(math.sin(roll), radius), rtol=1e-12)
        if radius > 0:  # left curve at s = 0, heading +X: the centre is at +Y and the vertical leans to +Y
            assert frames[0, 1, 2] == pytest.approx(math.sin(roll), rel=1e-12)
        else:
            assert frames[0, 1, 2] == pytest.approx(-math.sin(roll), rel=1e-12)


def test_frames_are_orthonormal_right_handed_with_gradient_and_cant():
    table = transition_table(700.0, 300.0, 90.0)
    table["vertical"] = [{"length_m": 300.0, "gradient_permille": 25.0}, {"length_m": 530.0, "gradient_permille": -30.0}]
    table["cant"] = [{"length_m": 150.0}, {"length_m": 90.0, "end_cant_m": 0.16},
                     {"length_m": 300.0, "start_cant_m": 0.16, "end_cant_m": 0.16},
                     {"length_m": 90.0, "start_cant_m": 0.16}, {"length_m": 200.0}]
    a = build(table)
    s = np.linspace(0.0, a.length_m, 301)
    for cant in (True, False):
        r = a.frame(s, cant=cant)
        np.testing.assert_allclose(np.einsum("kji,kjl->kil", r, r), np.broadcast_to(np.eye(3), r.shape),
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(r), 1.0, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.cross(r[:, :, 0], r[:, :, 1]), r[:, :, 2], rtol=0, atol=1e-14)
        g = a.gradient(s)
        np.testing.assert_allclose(r[:, 2, 0], g / np.sqrt(1 + g**2), rtol=0, atol=1e-15)  # t includes the gradient
    np.testing.assert_allclose(a.frame(s, cant=False)[:, 2, 1], 0.0, atol=1e-15)  # l horizontal without cant


def test_offset_point_on_canted_straight():
    b, cant, h = 1.435 + 0.065, 0.12, 4.2
    a = build({"horizontal": [{"kind": "straight", "length_m": 100.0}], "cant_reference_m": b,
               "cant": [{"length_m": 100.0, "start_cant_m": cant, "end_cant_m": cant}]})
    roll = math.asin(cant / b)
    s = np.array([0.0, 50.0, 100.0])
    base = a.offset_point(s, 0.0, h)
    np.testing.assert_allclose(base[:, 1], h * math.sin(roll), rtol=1e-14)  # toward +Y on a straight
    np.testing.assert_allclose(base[:, 2], h * math.cos(roll), rtol=1e-14)
    np.testing.assert_allclose(base[:, 0], s, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.offset_point(s, 0.0, h, cant=False), np.column_stack([s, 0 * s, h + 0 * s]))
    # a point on the left rail head (lateral b / 2 at rail level) is the lower one
    assert a.offset_point(50.0, b / 2, 0.0)[2] == pytest.approx(-cant / 2, rel=1e-14)


def test_project_recovers_s_and_lateral_offset():
    table = transition_table(-600.0, 400.0, 100.0)
    table["vertical"] = [{"length_m": 1000.0, "gradient_permille": 15.0}]
    a = build(table)
    rng = np.random.default_rng(1)
    s = np.sort(rng.uniform(0.0, a.length_m, 200))
    offset = rng.uniform(-1.5, 1.5, 200)
    xy = a.offset_point(s, offset, 0.0, cant=False)[:, :2]
    s_found, offset_found = a.project(xy)
    np.testing.assert_allclose(s_found, s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(offset_found, offset, rtol=0, atol=1e-9)
    one = a.project(xy[3])
    assert one == (pytest.approx(s[3], abs=1e-9), pytest.approx(offset[3], abs=1e-9))


def test_positions_outside_the_track_raise_naming_s_and_range():
    a = Alignment.from_params(straight_track(250.0, name="short"))
    assert a.point(250.0 + 1e-10)[0] == 250.0  # within the tolerance: clipped
    with pytest.raises(ParameterError) as info:
        a.point(np.array([10.0, 250.1]))
    assert info.value.key == "s" and "s = 250.1 m" in str(info.value) and "[0, 250] m" in str(info.value)
    with pytest.raises(ValueError, match="out of range"):
        a.frame(-0.5)


def test_straight_track_is_level_straight_and_uncanted():
    a = Alignment.from_params(straight_track(500.0, origin_m=(1.0, 2.0, 3.0), heading_deg=90.0))
    s = np.linspace(0.0, 500.0, 11)
    np.testing.assert_allclose(a.point(s), np.column_stack([1.0 + 0 * s, 2.0 + s, 3.0 + 0 * s]), atol=1e-12)
    np.testing.assert_allclose(a.cant_rad(s), 0.0)
    np.testing.assert_allclose(a.curvature_1_m(s), 0.0)


def test_circle_radius_below_minimum_names_field_and_range():
    err = load_error({"horizontal": [{"kind": "circle", "length_m": 20.0, "radius_m": 10.0}]})
    assert err.key == "horizontal[0].radius_m"
    assert str(err).startswith("horizontal[0].radius_m = 10.0 m is not allowed")
    assert "|radius| >= 50 m" in str(err)


def test_vertical_profile_not_covering_the_track_states_both_lengths():
    err = load_error({"horizontal": [{"kind": "straight", "length_m": 1000.0}],
                      "vertical": [{"length_m": 400.0}, {"length_m": 500.0, "gradient_permille": 5.0}]})
    assert err.key == "vertical[].length_m"
    assert "horizontal length 1000 m" in str(err) and "add up to 900 m" in str(err)


def test_clothoid_without_any_radius_names_fields_and_allowed_values():
    err = load_error({"horizontal": [{"kind": "clothoid", "length_m": 80.0, "end_radius_m": 0.0}]})
    assert err.key == "horizontal[0].start_radius_m"
    assert "start_radius_m or end_radius_m" in str(err) and "|radius| >= 50 m" in str(err)


def test_other_checks_name_the_field():
    table = transition_table(1000.0, 200.0, 100.0)
    table["horizontal"][1]["end_radius_m"] = 900.0  # does not meet the circle
    err = load_error(table)
    assert err.key == "horizontal[1].end_radius_m" and "1000 m" in str(err)
    err = load_error({"horizontal": [{"kind": "straight", "length_m": 10.0, "radius_m": 500.0}]})
    assert err.key == "horizontal[0].radius_m" and 'kind = "circle"' in str(err)
    err = load_error({"horizontal": [{"kind": "straight", "length_m": 300.0}], "vertical_curve_radius_m": 20000.0,
                      "vertical": [{"length_m": 100.0}, {"length_m": 200.0, "gradient_permille": 20.0}]})
    assert err.key == "vertical_curve_radius_m" and "vertical[0]" in str(err)
    err = load_error({"horizontal": [{"kind": "straight", "length_m": 100.0},
                                     {"kind": "circle", "length_m": 100.0, "radius_m": -500.0}],
                      "cant": [{"length_m": 200.0, "start_cant_m": 0.1, "end_cant_m": 0.1}]})
    assert err.key == "cant" and "s = 100 m" in str(err)
    err = load_error({"horizontal": [{"kind": "straight", "length_m": 100.0}],
                      "cant": [{"length_m": 50.0, "end_cant_m": 0.1}, {"length_m": 50.0}]})
    assert err.key == "cant[1].start_cant_m"


def test_plan_accuracy_over_five_km_against_adaptive_quadrature():
    from scipy.integrate import quad

    elements = [("straight", 500.0, 0.0, 0.0), ("clothoid", 150.0, 0.0, 1 / 800), ("circle", 600.0, 1 / 800, 1 / 800),
                ("clothoid", 250.0, 1 / 800, -1 / 1500), ("circle", 1200.0, -1 / 1500, -1 / 1500),
                ("clothoid", 200.0, -1 / 1500, 0.0), ("straight", 1000.0, 0.0, 0.0), ("clothoid", 100.0, 0.0, 1 / 300),
                ("circle", 900.0, 1 / 300, 1 / 300), ("clothoid", 100.0, 1 / 300, 0.0)]
    rows = []
    for kind, length, k0, k1 in elements:
        row = {"kind": kind, "length_m": length}
        if kind == "circle":
            row["radius_m"] = 1 / k0
        elif kind == "clothoid":
            row |= {"start_radius_m": 1 / k0 if k0 else 0.0, "end_radius_m": 1 / k1 if k1 else 0.0}
        rows.append(row)
    a = build({"heading_deg": 10.0, "horizontal": rows})
    assert a.length_m == 5000.0
    xy, theta = np.zeros(2), math.radians(10.0)
    for (_, length, k0, k1), s0 in zip(elements, a.horizontal_starts_m, strict=True):
        def heading(u, theta=theta, k0=k0, k1=k1, length=length):
            return theta + k0 * u + (k1 - k0) * u**2 / (2 * length)
        np.testing.assert_allclose(a.point(s0)[:2], xy, rtol=0, atol=1e-9)
        assert a.heading_rad(s0) == pytest.approx(theta, abs=1e-12)
        xy = xy + [quad(lambda u, f=heading: math.cos(f(u)), 0.0, length, epsabs=1e-11, epsrel=1e-13, limit=200)[0],
                   quad(lambda u, f=heading: math.sin(f(u)), 0.0, length, epsabs=1e-11, epsrel=1e-13, limit=200)[0]]
        theta = heading(length)
    np.testing.assert_allclose(a.point(a.length_m)[:2], xy, rtol=0, atol=1e-9)
