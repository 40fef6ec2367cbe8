"""3D beam-element pantograph (catsim_core.pantograph.frame3d) and the head frequency response (frf).

Closed forms used:
- panhead on two suspensions of stiffness k, spacing b: a centred force F compresses each by F / (2 k); a
  force F at y along the strips loads the left one with F/2 + F y / b, so the panhead rolls by
  F y / (k b^2 / 2);
- stopper (one-sided spring k_s reached at travel d): the travel reaches d at F = 2 k d, beyond it
  w = (F/2 + k_s d) / (k + k_s);
- a rigid vertical translation strains only the ground ties: K 1_z = base_z_load, C 1_z = base_vz_load;
- dynamic mass at low frequency: x^T M x with x = K^-1 h / (h^T K^-1 h);
- two-mass chain: H = (d2 + z1 + z2) / ((d1 + z1)(d2 + z1 + z2) - z1^2), z_i = k_i + i w c_i, d_i = -w^2 m_i.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
import scipy.linalg

from catsim_core.pantograph import HORN, STRIP, PantographModel
from catsim_core.pantograph.frame3d import (
    Frame3DParams,
    SectionParams,
    build_frame3d,
    bundled_frame3d,
    drive_lever_m,
    load_frame3d,
)
from catsim_core.pantograph.frf import (
    compare_with_en50318,
    dynamic_mass_kg,
    en50318_two_mass,
    receptance,
    two_mass_receptance,
)
from catsim_core.params import ParameterError, load_dataclass

SETS = ("single_arm_conventional", "shinkansen")
UPLIFT_N = 120.0
C0_PER_S2 = 4.0 / 1e-3**2  # Newmark average acceleration, dt = 1 ms


@pytest.fixture(scope="module", params=SETS)
def built(request: pytest.FixtureRequest) -> tuple[Frame3DParams, PantographModel]:
    params = load_frame3d(bundled_frame3d(request.param))
    return params, build_frame3d(params, static_uplift_N=UPLIFT_N)


def static_with_stoppers(model: PantographModel, load: np.ndarray) -> np.ndarray:
    """Static solve with the one-sided stoppers, iterating on the set of engaged stoppers."""
    engaged = np.zeros(model.n_stoppers, bool)
    for _ in range(10):
        w, k, d = model.stopper_w[engaged], model.stopper_stiffness_N_m[engaged], model.stopper_limit_m[engaged]
        q = np.linalg.solve(model.stiffness + (w.T * k) @ w, load + w.T @ (k * d))
        now = model.stopper_w @ q > model.stopper_limit_m
        if np.array_equal(now, engaged):
            return q
        engaged = now
    raise AssertionError("stopper set did not settle")


def strip_nodes_at(model: PantographModel, y_m: float) -> list[int]:
    """Indices (into nodes_m) of the strips' nodes at lateral position y."""
    strip_parts = [i for i, (_, kind) in enumerate(model.parts) if kind == STRIP]
    nodes = {int(n) for e, part in zip(model.elements, model.element_part) if part in strip_parts for n in e}
    return sorted(n for n in nodes if abs(model.nodes_m[n, 1] - y_m) < 1e-12)


# ------------------------------------------------------------------------------------------------------
# Matrices
# ------------------------------------------------------------------------------------------------------
def test_matrices_symmetric_definite_and_newmark_matrix_well_conditioned(built) -> None:
    _, m = built
    assert m.n_dof < 400
    for a in (m.mass_kg, m.stiffness, m.damping):
        assert np.array_equal(a, a.T)
    assert np.all(np.diag(m.mass_kg) > 0) and np.count_nonzero(m.mass_kg - np.diag(np.diag(m.mass_kg))) == 0
    k_eig = np.linalg.eigvalsh(m.stiffness)
    assert k_eig.min() > -1e-9 * k_eig.max()
    np.linalg.cholesky(m.stiffness + C0_PER_S2 * m.mass_kg)
    assert np.linalg.cond(m.stiffness + C0_PER_S2 * m.mass_kg) < 1e8
    np.linalg.cholesky(m.damping + 1e-9 * np.eye(m.n_dof))  # C positive semidefinite


def test_unit_base_heave_strains_only_the_ground_ties(built) -> None:
    _, m = built
    heave = np.zeros(m.n_dof)
    heave[2::6] = 1.0
    scale = np.abs(m.stiffness).max()
    np.testing.assert_allclose(m.stiffness @ heave, m.base_z_load, atol=1e-9 * scale)
    np.testing.assert_allclose(m.damping @ heave, m.base_vz_load, atol=1e-9 * np.abs(m.damping).max())
    assert m.head_load @ heave == pytest.approx(1.0, rel=1e-15)
    assert m.base_z_load.sum() > 0 and m.base_force_N(heave * 0.0, heave * 0.0, UPLIFT_N, 0.0, 0.0) == UPLIFT_N


def test_uplift_on_the_drive_equals_a_head_force_up_to_the_suspension(built) -> None:
    """Same virtual work on the mechanism: the head rises by F/k_drive either way; a head force also
    compresses the two suspensions, F / (2 k), and bends the frame (stiffness at the head of order 1e4 N/m,
    as the frame springs of the benchmark's three-mass model, 7000 and 15500 N/m, validation.md 2)."""
    p, m = built
    x_head = np.linalg.solve(m.stiffness, m.head_load)
    x_uplift = np.linalg.solve(m.stiffness, m.uplift_load)
    assert m.head_load @ x_uplift == pytest.approx(1.0 / p.drive_stiffness_N_m, rel=1e-3)
    frame_compliance = m.head_load @ (x_head - x_uplift) - 1.0 / (2.0 * p.suspension.stiffness_N_m)
    assert 1.0 / 1e5 < frame_compliance < 1.0 / 5e3
    assert m.uplift_load[m.uplift_load != 0] == pytest.approx(drive_lever_m(p), rel=1e-12)


# ------------------------------------------------------------------------------------------------------
# Panhead suspension and stoppers
# ------------------------------------------------------------------------------------------------------
def test_centred_force_compresses_each_suspension_by_half_the_force_over_k(built) -> None:
    p, m = built
    force_N = 100.0
    q = np.linalg.solve(m.stiffness, m.head_load * force_N)
    travel = m.stopper_w[[0, 2]] @ q  # upper-stopper rows of the left and right suspension
    np.testing.assert_allclose(travel, force_N / (2.0 * p.suspension.stiffness_N_m), rtol=1e-6)


def test_offset_force_rolls_the_panhead_by_F_y_over_k_b2_half(built) -> None:
    p, m = built
    force_N, k, b = 100.0, p.suspension.stiffness_N_m, p.suspension.spacing_m
    y = 0.25 * b  # the strips have a node there
    load = np.zeros(m.n_dof)
    nodes = strip_nodes_at(m, y)
    assert len(nodes) == 2
    for n in nodes:
        load[m.node_dofs[n, 2]] += force_N / len(nodes)
    q = np.linalg.solve(m.stiffness, load)
    left, right = m.stopper_w[0] @ q, m.stopper_w[2] @ q
    assert left == pytest.approx((force_N / 2 + force_N * y / b) / k, rel=1e-6)
    assert (left - right) / b == pytest.approx(force_N * y / (k * b**2 / 2), rel=1e-6)


def test_held_frame_head_moves_F_over_2k(built) -> None:
    """With the drive, the members and the joints far stiffer, only the suspension gives way. (The joints'
    1e8 N/m, amplified by the linkage's lever ratios, alone add about 3 % to F / (2 k).)"""
    p, _ = built

    def stiff(s: SectionParams) -> SectionParams:
        return dataclasses.replace(s, axial_stiffness_N=1e3 * s.axial_stiffness_N,
                                   bending_stiffness_Nm2=1e3 * s.bending_stiffness_Nm2,
                                   torsional_stiffness_Nm2=1e3 * s.torsional_stiffness_Nm2)

    members = ("lower_arm", "upper_arm", "coupling_rod", "head_rod", "head_support", "panhead_frame", "strip")
    held = dataclasses.replace(p, drive_stiffness_N_m=1e8, joint_stiffness_N_m=1e10, **{f: stiff(getattr(p, f)) for f in members})
    m = build_frame3d(held, static_uplift_N=UPLIFT_N)
    force_N = 100.0
    q = np.linalg.solve(m.stiffness, m.head_load * force_N)
    assert q[m.head_dof] == pytest.approx(force_N / (2.0 * p.suspension.stiffness_N_m), rel=2e-3)


def test_stopper_reached_at_2_k_travel_and_stiffens_by_its_spring(built) -> None:
    p, m = built
    s = p.suspension
    k, k_s = s.stiffness_N_m, s.stopper_stiffness_N_m
    assert k_s == 1.0e5
    for sign, travel, rows in ((1.0, s.stopper_travel_up_m, [0, 2]), (-1.0, s.stopper_travel_down_m, [1, 3])):
        f_reach = 2.0 * k * travel
        below = static_with_stoppers(m, sign * 0.9 * f_reach * m.head_load)
        np.testing.assert_allclose(m.stopper_w[rows] @ below, 0.9 * travel, rtol=1e-6)
        force_N = 1.5 * f_reach
        beyond = static_with_stoppers(m, sign * force_N * m.head_load)
        np.testing.assert_allclose(m.stopper_w[rows] @ beyond, (force_N / 2 + k_s * travel) / (k + k_s), rtol=1e-6)


# ------------------------------------------------------------------------------------------------------
# Frequency response
# ------------------------------------------------------------------------------------------------------
def test_dynamic_mass_at_low_frequency_is_the_mass_of_the_static_shape(built) -> None:
    _, m = built
    undamped = dataclasses.replace(m, damping=np.zeros_like(m.damping))
    x = np.linalg.solve(m.stiffness, m.head_load)
    x /= m.head_load @ x
    assert dynamic_mass_kg(undamped, 0.003) == pytest.approx(x @ m.mass_kg @ x, rel=3e-3)
    # the static shape is the rigid raising mode (lowest eigenmode) up to the suspension's compression
    phi = scipy.linalg.eigh(m.stiffness, m.mass_kg, subset_by_index=[0, 0])[1][:, 0]
    assert (phi @ m.mass_kg @ phi) / (m.head_load @ phi) ** 2 == pytest.approx(x @ m.mass_kg @ x, rel=0.05)


def test_lumped_model_matches_the_closed_form_two_mass_receptance() -> None:
    f = np.array([0.2, 1.0, 3.9, 10.0, 25.0])
    lumped = en50318_two_mass()
    np.testing.assert_allclose(receptance(lumped, f), two_mass_receptance(7.2, 15.0, 4200.0, 50.0, 10.0, 90.0, f),
                               rtol=1e-12)
    undamped = dataclasses.replace(lumped, damping=np.zeros((2, 2)))
    assert dynamic_mass_kg(undamped, 1e-3) == pytest.approx(7.2 + 15.0 * (4200.0 / 4250.0) ** 2, rel=1e-5)


def test_comparison_writes_csv_rows(tmp_path) -> None:
    out = compare_with_en50318(tmp_path, np.array([1.0, 5.0]), models={"en50318": en50318_two_mass()}, plot=False)
    rows = (tmp_path / "pantograph_frf.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("frequency_Hz,en50318.abs_H_m_N")
    assert out["en50318"]["receptance_m_N"].shape == (2,)


# ------------------------------------------------------------------------------------------------------
# Contact geometry
# ------------------------------------------------------------------------------------------------------
def test_strips_and_horns_geometry(built) -> None:
    p, m = built
    kinds = [kind for _, kind in m.parts]
    assert kinds.count(STRIP) == 2 and kinds.count(HORN) == 4
    assert {name for name, _ in m.parts} >= {"front strip", "rear strip", "front left horn", "rear right horn"}
    half = m.working_half_width_m
    assert half == 0.5 * p.strip_length_m
    for part, (name, kind) in enumerate(m.parts):
        chain = [int(e[0]) for e in m.elements[m.element_part == part]] + [int(m.elements[m.element_part == part][-1, 1])]
        xyz = m.nodes_m[chain]
        if kind == STRIP:
            np.testing.assert_allclose(xyz[:, 2], 0.0, atol=1e-12)  # top of the strips is the reference height
            assert np.abs(xyz[:, 1]).max() == pytest.approx(half, rel=1e-12)
            assert abs(xyz[0, 0]) == pytest.approx(0.5 * p.strip_spacing_m, rel=1e-12)
        else:
            assert abs(xyz[0, 1]) == pytest.approx(half, rel=1e-12)  # root at the strip's end
            assert np.all(np.abs(xyz[1:, 1]) > half)  # outside the strip
            assert np.all(np.diff(np.abs(xyz[:, 1])) > 0) and np.all(np.diff(xyz[:, 2]) < 0)  # out and down
            assert np.sign(xyz[1, 1]) == (1.0 if "left" in name else -1.0)
    assert np.all(m.node_dofs >= 0)


# ------------------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------------------
def _table(name: str = "single_arm_conventional") -> dict:
    with bundled_frame3d(name).open("rb") as stream:
        return tomllib.load(stream)


@pytest.mark.parametrize("path, value, key", [
    (("suspension", "stiffness_N_m"), -2100.0, "suspension.stiffness_N_m"),
    (("suspension", "spacing_m"), 1.5, "suspension.spacing_m"),
    (("horn", "segment_drop_angles_deg"), [30.0, 8.0, 60.0], "horn.segment_drop_angles_deg"),
    (("horn", "segment_drop_angles_deg"), [8.0, 30.0], "horn.segment_drop_angles_deg"),
    (("geometry", "upper_arm_length_m"), 1.0, "geometry.upper_arm_length_m"),
    (("lower_arm", "mass_per_length_kg_m"), 0.0, "lower_arm.mass_per_length_kg_m"),
    (("structural_damping_ratio",), 0.5, "structural_damping_ratio"),
])
def test_bad_values_name_the_field(path, value, key) -> None:
    table = _table()
    node = table
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value
    with pytest.raises(ParameterError) as err:
        load_dataclass(Frame3DParams, table)
    assert err.value.key == key and key in str(err.value)


def test_unknown_key_and_unknown_set_are_rejected() -> None:
    table = _table()
    table["suspension"]["stifness_N_m"] = 1.0
    with pytest.raises(ParameterError, match="stifness_N_m"):
        load_dataclass(Frame3DParams, table)
    with pytest.raises(ParameterError, match="single_arm_conventional"):
        bundled_frame3d("nonexistent")
