"""Static blow-off of a taut wire in a cross wind, loaded through the library's wind path.

A straight wire along X between pinned ends, tension T, under the drag ``q = rho v^2 C_d d / 2`` per unit
length (:func:`catsim_core.ocl.layout.wind_load`) takes the string's parabola: with ``H`` the X component
of the axial force (constant along the wire, since the load is lateral), ``H y'' = -q`` and the mid-span
blow-off is ``q L^2 / (8 H)``. The nodal (lumped) loads give exactly the parabola's values at the nodes;
bending lowers the whole curve by ``q EI / T^2 (1 - cosh(k (x - L/2)) / cosh(k L / 2))``,
``k = sqrt(T / EI)``, at mid-span a fraction ``8 / (kL)^2``: 5e-5 for the EN 50318 contact wire over 40 m,
so the tolerance is 2e-4. The blow-off lengthens the wire by
``8 y_mid^2 / (3 L)``, which between fixed ends raises the tension by ``EA 8 y_mid^2 / (3 L^2)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from catsim_core import wires
from catsim_core.fem.model import DOF_PER_NODE, BeamSet, SpringSet, Structure, beam_axial_forces, beam_operators
from catsim_core.ocl.layout import wind_load
from catsim_core.scenario import EnvironmentParams
from catsim_core.solver.statics import static_equilibrium

UX, UY, UZ, RX = range(4)
T0_N = 20000.0
LENGTH_M = 40.0
N_EL = 160  # 0.25 m elements, as the layout uses
WIRE = wires.wire_type("EN50318-contact")


def _blown_wire(environment: EnvironmentParams) -> tuple[Structure, np.ndarray]:
    """The wire installed at T0 between pinned ends (ux, uy, uz and torsion held), weightless, in the wind;
    returns the structure and its static displacement."""
    n_nodes = N_EL + 1
    pos = np.zeros((n_nodes, 3))
    pos[:, 0] = np.linspace(0.0, LENGTH_M, n_nodes)
    pos[:, 2] = 5.3
    nodes = np.stack([np.arange(N_EL), np.arange(1, n_nodes)], axis=1)
    ones = np.ones(N_EL)
    beams = BeamSet(nodes, np.diff(pos[:, 0]) / (1.0 + T0_N / WIRE.ea_N), WIRE.ea_N * ones, WIRE.ei_Nm2 * ones,
                    WIRE.ei_Nm2 * ones, WIRE.gj_Nm2 * ones, WIRE.mass_per_length_kg_m * ones,
                    WIRE.polar_radius_sq_m2 * ones, np.zeros(N_EL, int))
    fixed = [DOF_PER_NODE * node + k for node in (0, N_EL) for k in (UX, UY, UZ, RX)]
    load = wind_load(pos, nodes, np.full(N_EL, WIRE.diameter_m), environment)
    st = Structure(pos, beams, SpringSet.empty(), np.zeros((n_nodes, DOF_PER_NODE)), np.array(sorted(fixed)), load,
                   ("contact_wire",))
    return st, static_equilibrium(st, beam_operators(st), tolerance_N=1e-7).u


@pytest.mark.parametrize("wind_m_s", [15.0, 25.0, 40.0])
def test_mid_span_blow_off_is_q_l2_over_8_t(wind_m_s: float) -> None:
    env = EnvironmentParams(cross_wind_speed_m_s=wind_m_s)
    st, u = _blown_wire(env)
    rho, v, Cd, d, L = env.air_density_kg_m3, wind_m_s, env.wire_drag_coefficient, WIRE.diameter_m, LENGTH_M
    q = rho * v**2 * Cd * d / 2
    chord = np.diff(st.positions_m + u.reshape(-1, DOF_PER_NODE)[:, :3], axis=0)
    H = beam_axial_forces(st, u) * chord[:, 0] / np.linalg.norm(chord, axis=1)
    assert H == pytest.approx(H.mean(), rel=1e-6)  # the X component of the tension is constant
    T = H.mean()
    y = u[UY::DOF_PER_NODE]
    assert y[N_EL // 2] == pytest.approx(q * L**2 / (8 * T), rel=2e-4)
    # the whole parabola, q x (L - x) / (2 T), node by node; bending rounds it off by up to q EI / T^2
    # within sqrt(EI / T) = 0.1 m of the ends
    x, EI = st.positions_m[:, 0], WIRE.ei_Nm2
    assert y == pytest.approx(q * x * (L - x) / (2 * T), rel=2e-4, abs=2 * q * EI / T**2)
    # the blow-off stretches the wire: the tension rises by EA 8 y_mid^2 / (3 L^2)
    EA, y_mid = WIRE.ea_N, y[N_EL // 2]
    assert T - T0_N == pytest.approx(EA * 8 * y_mid**2 / (3 * L**2), rel=1e-3)


def test_no_wind_no_load() -> None:
    st, u = _blown_wire(EnvironmentParams())
    assert not st.external_load_N.any()
    assert np.abs(u).max() < 1e-9


def test_the_wind_on_a_wire_at_an_angle_to_x_acts_across_it() -> None:
    """One 10 m element at 30 degrees to X in plan, a 25 m/s wind along +Y: the drag per metre
    ``q = rho v^2 C_d d / 2`` on the length seen by the wind, ``L cos(30)``, acts across the element (the
    cross-flow principle): no part along it, and ``q L cos(30)^3`` along Y. Before, the whole ``q L cos(30)``
    acted along Y, and its along-wire part went into the tension of a wire free along the track."""
    from catsim_core.ocl.layout import wind_load
    from catsim_core.scenario import EnvironmentParams

    env = EnvironmentParams(cross_wind_speed_m_s=25.0)
    theta, length, d = math.radians(30.0), 10.0, 0.012
    e = np.array([math.cos(theta), math.sin(theta), 0.0])
    f = wind_load(np.array([[0.0, 0.0, 5.0], [*(length * e[:2]), 5.0]]), np.array([[0, 1]]), np.array([d]), env)
    total = f.reshape(2, 6)[:, :3].sum(axis=0)
    q = 0.5 * env.air_density_kg_m3 * 25.0**2 * env.wire_drag_coefficient * d
    assert abs(total @ e) < 1e-12 * q * length
    assert total[1] == pytest.approx(q * length * math.cos(theta) ** 3, rel=1e-12)
