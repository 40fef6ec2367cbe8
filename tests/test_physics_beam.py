"""Beam element statics against closed-form results (validation.md section 6).

Structures are built by hand from the arrays of :mod:`catsim_core.fem.model` (nodes along a line, six
DOFs per node, clamped DOFs listed in ``fixed_dofs``) and solved with the tangent stiffness at ``u = 0``,
``K u = f``, except the taut string, which is geometrically nonlinear and goes through
:func:`static_equilibrium`. Euler-Bernoulli cubic elements reproduce the nodal values of a beam under
nodal loads exactly, so the cantilever checks are tight; the uniformly loaded beam uses lumped nodal
forces, whose mid-span error is ``0.8 / n^2`` of the deflection (3e-4 for n = 50).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from catsim_core.fem import beam
from catsim_core.fem.model import (
    DOF_PER_NODE,
    BeamSet,
    SpringSet,
    Structure,
    beam_operators,
    element_forces,
    tangent_stiffness,
    tension_rotation_stiffness,
)
from catsim_core.solver.statics import static_equilibrium

UX, UY, UZ, RX, RY, RZ = range(DOF_PER_NODE)

# A stiff steel-like section; EI about local e2 (vertical bending) and e3 (lateral) differ on purpose so
# that a swapped pair of planes would show.
EA_N = 2.0e7
EI_2_NM2 = 300.0
EI_3_NM2 = 750.0
GJ_NM2 = 120.0


def _dof(node: int, k: int) -> int:
    return DOF_PER_NODE * node + k


def _line_structure(
    positions_m: np.ndarray,
    fixed_dofs: list[int],
    *,
    ea_N: float = EA_N,
    ei_2_Nm2: float = EI_2_NM2,
    ei_3_Nm2: float = EI_3_NM2,
    gj_Nm2: float = GJ_NM2,
    tension_N: float = 0.0,
) -> Structure:
    """Beams joining consecutive nodes; ``tension_N`` is the axial force at ``u = 0`` (via the rest length)."""
    n_nodes = len(positions_m)
    n_el = n_nodes - 1
    nodes = np.stack([np.arange(n_el), np.arange(1, n_nodes)], axis=1)
    chord = np.linalg.norm(np.diff(positions_m, axis=0), axis=1)
    ones = np.ones(n_el)
    beams = BeamSet(
        nodes=nodes,
        rest_length_m=chord / (1.0 + tension_N / ea_N),
        ea_N=ea_N * ones,
        ei_2_Nm2=ei_2_Nm2 * ones,
        ei_3_Nm2=ei_3_Nm2 * ones,
        gj_Nm2=gj_Nm2 * ones,
        mass_per_length_kg_m=ones,
        polar_radius_sq_m2=1e-5 * ones,
        group=np.zeros(n_el, int),
    )
    return Structure(
        positions_m=positions_m,
        beams=beams,
        springs=SpringSet.empty(),
        point_mass=np.zeros((n_nodes, DOF_PER_NODE)),
        fixed_dofs=np.array(sorted(fixed_dofs), int),
        external_load_N=np.zeros(DOF_PER_NODE * n_nodes),
        group_names=("beam",),
    )


def _along(direction: np.ndarray, length_m: float, n_el: int) -> np.ndarray:
    """Node positions from the origin along ``direction`` (unit vector)."""
    return np.linspace(0.0, length_m, n_el + 1)[:, None] * direction[None, :]


def _solve_linear(structure: Structure, load_N: np.ndarray) -> np.ndarray:
    """``K u = f`` on the free DOFs with the tangent stiffness at ``u = 0``."""
    free = structure.free_dofs()
    k = tangent_stiffness(structure, beam_operators(structure), np.zeros(structure.n_dof))
    u = np.zeros(structure.n_dof)
    u[free] = spla.spsolve(k[free][:, free].tocsc(), load_N[free])
    return u


def _clamped_at_node_0() -> list[int]:
    return list(range(DOF_PER_NODE))


# ------------------------------------------------------------------------------------------------------
# Cantilever, axial bar, torsion
# ------------------------------------------------------------------------------------------------------
LENGTH_M = 2.0
N_EL = 8
TIP = N_EL
LOAD_N = 25.0


@pytest.fixture(scope="module")
def cantilever_x() -> Structure:
    return _line_structure(_along(np.array([1.0, 0.0, 0.0]), LENGTH_M, N_EL), _clamped_at_node_0())


def _tip_load(structure: Structure, k: int, value: float) -> np.ndarray:
    f = np.zeros(structure.n_dof)
    f[_dof(TIP, k)] = value
    return f


def test_cantilever_vertical_tip_load_deflects_p_l3_over_3_ei(cantilever_x: Structure) -> None:
    P, L, EI = LOAD_N, LENGTH_M, EI_2_NM2  # vertical (Z) bending is about local e2 = Y
    u = _solve_linear(cantilever_x, _tip_load(cantilever_x, UZ, P))
    assert u[_dof(TIP, UZ)] == pytest.approx(P * L**3 / (3 * EI), rel=1e-10)
    # upward slope dw/dx > 0 is a negative rotation about +Y (right-handed)
    assert u[_dof(TIP, RY)] == pytest.approx(-P * L**2 / (2 * EI), rel=1e-10)
    # and it stays in its plane
    assert np.abs(u[[_dof(TIP, UY), _dof(TIP, RZ), _dof(TIP, UX), _dof(TIP, RX)]]).max() < 1e-12


def test_cantilever_lateral_tip_load_deflects_p_l3_over_3_ei(cantilever_x: Structure) -> None:
    P, L, EI = LOAD_N, LENGTH_M, EI_3_NM2  # lateral (Y) bending is about local e3 = Z
    u = _solve_linear(cantilever_x, _tip_load(cantilever_x, UY, P))
    assert u[_dof(TIP, UY)] == pytest.approx(P * L**3 / (3 * EI), rel=1e-10)
    assert u[_dof(TIP, RZ)] == pytest.approx(P * L**2 / (2 * EI), rel=1e-10)
    assert np.abs(u[[_dof(TIP, UZ), _dof(TIP, RY), _dof(TIP, UX), _dof(TIP, RX)]]).max() < 1e-12


def test_cantilever_deflection_along_span_is_the_cubic(cantilever_x: Structure) -> None:
    P, L, EI = LOAD_N, LENGTH_M, EI_2_NM2
    u = _solve_linear(cantilever_x, _tip_load(cantilever_x, UZ, P))
    x = cantilever_x.positions_m[:, 0]
    assert u[UZ::DOF_PER_NODE] == pytest.approx(P * x**2 * (3 * L - x) / (6 * EI), rel=1e-10, abs=1e-15)


def test_axial_bar_extends_p_l_over_ea(cantilever_x: Structure) -> None:
    P, L, EA = 1000.0, LENGTH_M, EA_N
    u = _solve_linear(cantilever_x, _tip_load(cantilever_x, UX, P))
    assert u[_dof(TIP, UX)] == pytest.approx(P * L / EA, rel=1e-10)


def test_torsion_twists_t_l_over_gj(cantilever_x: Structure) -> None:
    T, L, GJ = 3.0, LENGTH_M, GJ_NM2
    u = _solve_linear(cantilever_x, _tip_load(cantilever_x, RX, T))
    assert u[_dof(TIP, RX)] == pytest.approx(T * L / GJ, rel=1e-10)


# ------------------------------------------------------------------------------------------------------
# Simply supported beam under a uniform load
# ------------------------------------------------------------------------------------------------------
def test_simply_supported_uniform_load_mid_span_5_w_l4_over_384_ei() -> None:
    w, L, EI, n = 40.0, 6.0, EI_2_NM2, 50  # N/m, m, N m^2, elements
    # pin at node 0 (all translations and the torsion), roller at node n (lateral and vertical)
    fixed = [_dof(0, UX), _dof(0, UY), _dof(0, UZ), _dof(0, RX), _dof(n, UY), _dof(n, UZ)]
    st = _line_structure(_along(np.array([1.0, 0.0, 0.0]), L, n), fixed)
    f = np.zeros(st.n_dof)
    f[UZ::DOF_PER_NODE] = -w * L / n  # lumped nodal loads; the end ones go into the supports
    u = _solve_linear(st, f)
    assert u[_dof(n // 2, UZ)] == pytest.approx(-5 * w * L**4 / (384 * EI), rel=1e-3)
    # end slopes w L^3 / (24 EI); downward sag at the left end is a positive rotation about +Y
    assert u[_dof(0, RY)] == pytest.approx(w * L**3 / (24 * EI), rel=1e-3)


# ------------------------------------------------------------------------------------------------------
# Inclined elements: the response must not depend on the orientation of the beam
# ------------------------------------------------------------------------------------------------------
def _rotation_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@pytest.mark.parametrize(
    "rotation",
    [_rotation_z(np.radians(30.0)), _rotation_z(np.radians(30.0)) @ _rotation_y(np.radians(-20.0))],
    ids=["yaw30", "yaw30_pitch20"],
)
def test_inclined_cantilever_deflects_as_the_straight_one(rotation: np.ndarray) -> None:
    """Axis e1 = R X; the element frame puts e3 along the part of Z normal to e1 and e2 = e3 x e1."""
    P, L = LOAD_N, LENGTH_M
    e1 = rotation @ np.array([1.0, 0.0, 0.0])
    e3 = np.array([0.0, 0.0, 1.0]) - e1[2] * e1
    e3 /= np.linalg.norm(e3)
    e2 = np.cross(e3, e1)
    st = _line_structure(_along(e1, L, N_EL), _clamped_at_node_0())
    tip = slice(_dof(TIP, UX), _dof(TIP, UX) + 3)
    tip_rot = slice(_dof(TIP, RX), _dof(TIP, RX) + 3)
    for direction, ei, rotation_axis in ((e3, EI_2_NM2, -e2), (e2, EI_3_NM2, e3)):
        f = np.zeros(st.n_dof)
        f[tip] = P * direction
        u = _solve_linear(st, f)
        assert u[tip] == pytest.approx(P * L**3 / (3 * ei) * direction, rel=1e-9, abs=1e-10)
        assert np.linalg.norm(u[tip]) == pytest.approx(P * L**3 / (3 * ei), rel=1e-10)
        assert u[tip_rot] == pytest.approx(P * L**2 / (2 * ei) * rotation_axis, rel=1e-9, abs=1e-10)
    f = np.zeros(st.n_dof)
    f[tip] = 1000.0 * e1
    assert _solve_linear(st, f)[tip] == pytest.approx(1000.0 * L / EA_N * e1, rel=1e-9, abs=1e-15)


# ------------------------------------------------------------------------------------------------------
# The 12 x 12 element stiffness
# ------------------------------------------------------------------------------------------------------
def _single_element(tension_N: float = 0.0) -> tuple[Structure, np.ndarray]:
    """One free element in a general 3D direction and its dense global stiffness at u = 0."""
    x_j = np.array([1.2, -0.7, 0.4])
    st = _line_structure(np.array([np.zeros(3), x_j]), [], tension_N=tension_N)
    k = tangent_stiffness(st, beam_operators(st), np.zeros(st.n_dof)).toarray()
    return st, k


def _rigid_body_modes(x: np.ndarray) -> np.ndarray:
    """The 6 rigid-body displacement fields of nodes at ``x`` (n, 3): columns of shape (6 n, 6)."""
    modes = np.zeros((DOF_PER_NODE * len(x), 6))
    for axis in range(3):
        e = np.eye(3)[axis]
        for node, xn in enumerate(x):
            modes[_dof(node, UX) + axis, axis] = 1.0  # translation
            modes[_dof(node, UX):_dof(node, UX) + 3, 3 + axis] = np.cross(e, xn)  # small rotation
            modes[_dof(node, RX) + axis, 3 + axis] = 1.0
    return modes


def test_element_stiffness_is_symmetric_with_six_rigid_body_modes() -> None:
    st, k = _single_element()
    scale = np.abs(k).max()
    assert k.shape == (12, 12)
    assert np.abs(k - k.T).max() <= 1e-12 * scale
    eig = np.linalg.eigvalsh(k)
    assert np.sum(np.abs(eig) < 1e-9 * scale) == 6
    assert eig.min() > -1e-9 * scale  # positive semi-definite
    # the null space is spanned by the rigid-body motions: K r = 0 for each of them
    modes = _rigid_body_modes(st.positions_m)
    assert np.abs(k @ modes).max() <= 1e-9 * scale


def test_tension_adds_n_over_l_geometric_stiffness() -> None:
    """With axial force N the bar tangent ``EA/L0 e e^T + N/l (I - e e^T)`` exceeds the unstressed one
    (``EA/l e e^T``, L0 = l) by exactly ``N/l I`` per node pair, since ``EA/L0 - EA/l = N/l``. A rigid
    rotation about an axis normal to the element is then no longer free (the force turns with the
    chord); the translations and the rotation about the element's own axis still are."""
    N = 5000.0
    st, k = _single_element(tension_N=N)
    _, k0 = _single_element()
    x_j = st.positions_m[1]
    length = np.linalg.norm(x_j)
    kg = np.zeros((12, 12))
    block = N / length * np.eye(3)
    kg[0:3, 0:3] = kg[6:9, 6:9] = block
    kg[0:3, 6:9] = kg[6:9, 0:3] = -block
    assert k - k0 == pytest.approx(kg, abs=1e-9 * np.abs(k).max())
    assert np.abs(k - k.T).max() <= 1e-12 * np.abs(k).max()
    eig = np.linalg.eigvalsh(k)
    assert np.sum(np.abs(eig) < 1e-9 * np.abs(k).max()) == 4


# ------------------------------------------------------------------------------------------------------
# Taut string (geometric stiffness), nonlinear static solve
# ------------------------------------------------------------------------------------------------------
def test_taut_string_point_load_deflects_p_a_b_over_t_l() -> None:
    """Bar elements (EA of a contact wire, EI tiny) between two fixed points, pretension T through the
    rest length ``L_e / (1 + T / EA)``; a point load P at ``a`` from the left. The stretch due to the
    deflection raises the tension by ``EA (d^2/2a + d^2/2b) / L``, 5e-4 of T here: the linear string
    formula holds to about 1e-3."""
    T, L, a, P, n = 20000.0, 10.0, 3.0, 50.0, 20
    b = L - a
    load_node = round(n * a / L)
    fixed = [_dof(end, k) for end in (0, n) for k in (UX, UY, UZ, RX)]
    st = _line_structure(
        _along(np.array([1.0, 0.0, 0.0]), L, n), fixed,
        ea_N=1.4e7, ei_2_Nm2=1e-3, ei_3_Nm2=1e-3, gj_Nm2=1e-3, tension_N=T,
    )
    load = np.zeros(st.n_dof)
    load[_dof(load_node, UZ)] = -P
    sol = static_equilibrium(st, beam_operators(st), load_N=load, tolerance_N=1e-7)
    uz = sol.u[UZ::DOF_PER_NODE]
    assert uz[load_node] == pytest.approx(-P * a * b / (T * L), rel=1e-3)
    # straight on both sides of the load: the triangle of a string
    x = st.positions_m[:, 0]
    triangle = -P * a * b / (T * L) * np.where(x <= a, x / a, (L - x) / b)
    assert uz == pytest.approx(triangle, rel=1e-3, abs=1e-9)


def _tensioned_clamped_beam_compliance(h_m: float, consistent: bool) -> tuple[float, float]:
    """Mid-span point compliance of a 12 m beam clamped at both ends under 20 kN, EI 195 N m^2, and
    Timoshenko's closed form ``(L / 2 - 2 l tanh(L / (4 l))) / (2 T)`` with ``l = sqrt(EI / T)`` (m/N)."""
    T, ei, L = 20000.0, 195.0, 12.0
    ell = np.sqrt(ei / T)
    mid_node = round(L / h_m) // 2  # the start (s = 0) of the element beginning there is the node itself
    return (_clamped_beam_solver(h_m, consistent)(mid_node, 0.0),
            (L / 2.0 - 2.0 * ell * np.tanh(L / (4.0 * ell))) / (2.0 * T))


@pytest.mark.parametrize(("h_m", "excess_m_N"), [(0.25, 0.95e-6), (0.125, 0.30e-6), (0.0625, 0.08e-6)])
def test_tension_on_the_chords_only_leaves_the_mesh_more_compliant_than_the_beam_column(h_m: float,
                                                                                         excess_m_N: float) -> None:
    """A tensioned beam clamped at both ends (tension T, bending stiffness EI, ``l = sqrt(EI / T)``), a point
    force at mid-span: ``w = P / (2 T) (L / 2 - 2 l tanh(L / (4 l)))`` (Timoshenko's beam-column in tension);
    for ``L >> l`` the string's ``P L / (4 T)`` less ``P l / T``, the stiffening of the two clamps' and the
    force's bends. With the tension's stiffness on the chords only (the string's;
    ``solver.tension_stiffness = "chord"``) the rotations feel only EI: the mesh is more compliant than the
    beam, by a part of the force's own ``l / (2 T)`` that falls as ``h^2`` (about 0.95e-6 m/N at 0.25 m for a
    20 kN contact wire, against the contact spring's 2e-5 m/N)."""
    compliance, closed_form = _tensioned_clamped_beam_compliance(h_m, consistent=False)
    assert compliance - closed_form == pytest.approx(excess_m_N, rel=0.1)
    assert 0.0 < compliance - closed_form < np.sqrt(195.0 / 20000.0) / (2.0 * 20000.0)


@pytest.mark.parametrize(("h_m", "excess_m_N"), [(0.25, -8.5e-8), (0.125, -7.6e-9), (0.0625, -5.3e-10)])
def test_tension_on_the_cubics_brings_the_mesh_to_the_beam_column(h_m: float, excess_m_N: float) -> None:
    """The same beam with the tension's consistent geometric stiffness on the rotations too
    (:func:`tension_rotation_stiffness`, the default ``solver.tension_stiffness = "consistent"``): the
    mesh is now a little stiffer than the beam-column (a cubic is not its hyperbolic shape), by 11 and 14
    times less at each halving of h, and at 0.25 m by a ninth of the chord scheme's excess."""
    compliance, closed_form = _tensioned_clamped_beam_compliance(h_m, consistent=True)
    chord, _ = _tensioned_clamped_beam_compliance(h_m, consistent=False)
    assert compliance - closed_form == pytest.approx(excess_m_N, rel=0.1)
    assert abs(compliance - closed_form) < (chord - closed_form) / 9.0


def _clamped_beam_solver(h_m: float, consistent: bool):
    """A 12 m beam clamped at both ends under 20 kN, EI 195 N m^2, the vertical plane only, factorised: a
    function of an element and ``s`` giving the mesh's point compliance there, the force and the response both through the
    element's Hermite interpolation (as the contact applies and measures them)."""
    T, ei, L = 20000.0, 195.0, 12.0
    n = round(L / h_m)
    fixed = [_dof(end, k) for end in (0, n) for k in range(DOF_PER_NODE)]
    fixed += [_dof(i, k) for i in range(1, n) for k in (UX, UY, RX, RZ)]  # the vertical plane only
    st = _line_structure(_along(np.array([1.0, 0.0, 0.0]), L, n), fixed, ea_N=1.4e7, ei_2_Nm2=ei,
                         ei_3_Nm2=ei, gj_Nm2=ei, tension_N=T)
    ops, u0, free = beam_operators(st), np.zeros(st.n_dof), st.free_dofs()
    k = tangent_stiffness(st, ops, u0)
    if consistent:
        k = k + tension_rotation_stiffness(st, ops, u0)
    lu = spla.splu(k.tocsr()[free][:, free].tocsc())

    def compliance(element: int, s: float) -> float:
        w = beam.point_interpolation(ops.frames[element], ops.length_m[element], s)[2]
        f = np.zeros(st.n_dof)
        np.add.at(f, ops.dofs[element], w)
        u = np.zeros(st.n_dof)
        u[free] = lu.solve(f[free])
        return float(w @ u[ops.dofs[element]])

    return compliance


def test_inside_an_element_the_cubic_misses_a_small_part_of_a_string_kink() -> None:
    """A point force inside an element of the tensioned clamped beam (20 kN, EI 195 N m^2, ``l = sqrt(EI / T)``
    = 0.1 m), the element just past mid-span: against a 64 times finer mesh with a node at the point, the
    0.25 m mesh's compliance (through the cubic, with the tension on the rotations) is short by 1.2e-7 m/N on
    the element's mean, 6 % of a string's in-element kink ``h / (6 T)`` = 2.1e-6 m/N, and by 2 % of it at
    0.125 m: the wire's bending rounds the kink over ``l``, and the cubic with tied rotations holds that. So
    the contact's element-mean kink (``solver.contact_kink``) is now mostly a series softening of the
    contact, an O(h) bias (README, "What the in-element kink does")."""
    T = 20000.0
    hf = 0.25 / 64
    fine = _clamped_beam_solver(hf, consistent=True)
    for h, share in ((0.25, 0.058), (0.125, 0.018)):
        coarse = _clamped_beam_solver(h, consistent=True)
        ss = np.linspace(0.0, 1.0, 17)
        first_fine = round(6.0 / hf)
        exact = [fine(first_fine + round(s * h / hf), 0.0) if s < 1.0 else fine(first_fine + round(h / hf) - 1, 1.0)
                 for s in ss]
        missing = np.array(exact) - np.array([coarse(round(6.0 / h), s) for s in ss])
        mean = float(np.trapezoid(missing, ss))
        assert mean / (h / (6.0 * T)) == pytest.approx(share, rel=0.1)
        assert (missing > 0.0).all()


def test_the_lines_operators_carry_the_static_tension_on_the_rotations_by_default(tmp_path) -> None:
    """``solver.tension_stiffness``: the line's ``k_struct`` with "consistent" (the default) is the one with
    "chord" plus :func:`tension_rotation_stiffness` at the static state, on the free DOFs; the static state and
    the nonlinear mode's cable tangent are the same in both."""
    from fmu_support import short_scenario_text

    from catsim_core.model import build_model
    from catsim_core.scenario import load_scenario

    path = tmp_path / "short.toml"
    path.write_text(short_scenario_text())
    models = {ts: build_model(load_scenario(path, ["solver.mode=nonlinear", f"solver.tension_stiffness={ts}"]))
              for ts in ("consistent", "chord")}
    default = build_model(load_scenario(path, ["solver.mode=nonlinear"]))
    a, b = models["consistent"], models["chord"]
    extra = tension_rotation_stiffness(a.network.structure, a.ops, a.static.u)[a.free][:, a.free]
    assert abs(a.system.line.k_struct - b.system.line.k_struct - extra).max() <= 1e-9 * abs(extra).max()
    assert abs(default.system.line.k_struct - a.system.line.k_struct).max() == 0.0
    assert abs(extra).max() > 1e3  # about N / (5 l) = 16 kN/m on a contact wire's node
    np.testing.assert_array_equal(a.static.u, b.static.u)
    assert abs(a.system.line.cable.k_cable - b.system.line.cable.k_cable).max() == 0.0


@pytest.mark.parametrize("tension_N", [-0.6, 20000.0])
def test_a_compressed_beam_gets_no_tension_stiffness_on_its_rotations(tension_N: float) -> None:
    """A slack dropper beam (EI 0.01 N m^2, 1 m, -0.6 N: the EN 50318 line 30 K cold) would have its rotations'
    stiffness ``4 EI / l - 2 |N| l / 15`` turn negative and buckle in the linearized line; compression gets
    none of :func:`tension_rotation_stiffness`, tension its ``N / (30 l) 4 l^2`` on each end's rotation."""
    st = _line_structure(_along(np.array([1.0, 0.0, 0.0]), 1.0, 1), [], ea_N=1e6, ei_2_Nm2=0.01, ei_3_Nm2=0.01,
                         gj_Nm2=0.01, tension_N=tension_N)
    k = tension_rotation_stiffness(st, beam_operators(st), np.zeros(st.n_dof)).toarray()
    expected = max(tension_N, 0.0) * 4.0 / 30.0
    assert k[_dof(0, 4), _dof(0, 4)] == pytest.approx(expected, rel=1e-6, abs=1e-12)
    assert (np.abs(k).max() == 0.0) == (tension_N < 0.0)


def test_tension_rotation_stiffness_is_the_tensions_energy_on_the_cubic_less_the_chords() -> None:
    """For any cubic ``w(x)`` on an element (end values and slopes), the string's chord stiffness ``N / L``
    plus :func:`beam.tension_rotation_stiffness_local` gives the energy ``N / 2 int_0^L w'(x)^2 dx``, in both
    bending planes (``r3 = dw/dx`` for deflection along e2, ``r2 = -dw/dx`` along e3)."""
    N, L = 18000.0, 0.3
    rng = np.random.default_rng(7)
    k = beam.tension_rotation_stiffness_local(np.array([N]), np.array([L]))[0]
    x, wq = np.polynomial.legendre.leggauss(4)
    x, wq = 0.5 * L * (x + 1.0), 0.5 * L * wq
    s = x / L
    # derivatives of the Hermite shape functions for w_i, theta_i, w_j, theta_j
    dn = np.stack([(6 * s**2 - 6 * s) / L, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / L, 3 * s**2 - 2 * s])
    for idx, sign in (((1, 5, 7, 11), 1.0), ((2, 4, 8, 10), -1.0)):
        w_i, th_i, w_j, th_j = rng.normal(size=4) * np.array([1e-3, 1e-2, 1e-3, 1e-2])
        q = np.zeros(12)
        q[list(idx)] = w_i, sign * th_i, w_j, sign * th_j
        energy = 0.5 * N * np.sum(wq * (np.array([w_i, th_i, w_j, th_j]) @ dn) ** 2)
        chord = 0.5 * N / L * (w_j - w_i) ** 2
        assert chord + 0.5 * q @ k @ q == pytest.approx(energy, rel=1e-12)


# ------------------------------------------------------------------------------------------------------
# Consistency of the kernels the solvers rely on
# ------------------------------------------------------------------------------------------------------
def test_hermite_interpolation_inside_an_element_is_the_exact_cubic(cantilever_x: Structure) -> None:
    """The cantilever's deflection ``P x^2 (3 L - x) / (6 EI)`` is a cubic, which the element's Hermite
    shape functions reproduce exactly between the nodes (both bending planes)."""
    P, L = LOAD_N, LENGTH_M
    f = np.zeros(cantilever_x.n_dof)
    f[_dof(TIP, UY)] = P
    f[_dof(TIP, UZ)] = P
    u = _solve_linear(cantilever_x, f)
    ops = beam_operators(cantilever_x)
    element, h = 5, LENGTH_M / N_EL
    d = u[ops.dofs[element]]
    for xi in (0.1, 0.37, 0.5, 0.9):
        x = (element + xi) * h
        point = beam.point_interpolation(ops.frames[element], h, xi) @ d
        assert point[1] == pytest.approx(P * x**2 * (3 * L - x) / (6 * EI_3_NM2), rel=1e-9)
        assert point[2] == pytest.approx(P * x**2 * (3 * L - x) / (6 * EI_2_NM2), rel=1e-9)


def test_element_frames_are_right_handed_with_e3_up_or_along_x_for_steep_elements() -> None:
    x_i = np.zeros((3, 3))
    x_j = np.array([[0.25, 0.003, -0.001], [0.1, 0.0, 1.0], [0.0, 0.0, 0.8]])  # wire, inclined, dropper
    _, frames = beam.element_frames(x_i, x_j)
    for frame in frames:
        assert frame @ frame.T == pytest.approx(np.eye(3), abs=1e-14)
        assert np.linalg.det(frame) == pytest.approx(1.0, abs=1e-14)
    assert frames[0, 2, 2] > 0.99  # a wire's e3 points up
    # within 25 degrees of vertical the reference is X: for a vertical dropper e3 = X, e2 = e3 x e1 = -Y
    assert frames[2] == pytest.approx(np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]]), abs=1e-15)


def test_tangent_stiffness_is_the_derivative_of_the_element_forces() -> None:
    """``K = -d f / d u`` by central differences at a deformed, pre-tensioned state with springs, the
    check on which Newton's quadratic convergence rests."""
    rng = np.random.default_rng(3)
    pos = np.array([[0.0, 0.0, 5.0], [0.5, 0.02, 5.01], [1.0, 0.0, 5.03], [1.4, -0.1, 5.2]])
    st = _line_structure(pos, [], tension_N=800.0)
    springs = SpringSet(
        node_a=np.array([1, 3]), node_b=np.array([2, -1]),
        stiffness_N_m=np.array([[1e4, 2e4, 3e4], [5e3, 5e3, 5e3]]),
        preload_N=np.array([[0.0, 0.0, 40.0], [1.0, 2.0, 3.0]]),
        slack_z=np.array([True, False]),
    )
    st = Structure(st.positions_m, st.beams, springs, st.point_mass, st.fixed_dofs, st.external_load_N,
                   st.group_names)
    ops = beam_operators(st)
    u = 1e-3 * rng.standard_normal(st.n_dof)
    for slack in (None, np.array([True, False])):
        k = tangent_stiffness(st, ops, u, slack).toarray()
        eps = 1e-7
        fd = np.empty_like(k)
        for col in range(st.n_dof):
            du = np.zeros(st.n_dof)
            du[col] = eps
            fd[:, col] = -(element_forces(st, ops, u + du, slack) - element_forces(st, ops, u - du, slack)) / (2 * eps)
        assert k == pytest.approx(fd, abs=1e-6 * np.abs(k).max())
