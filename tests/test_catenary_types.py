"""Stitched and compound catenaries (issue 12, part 3): their layout, form-finding and elasticity.

Stitched (``en50318_stitched``: the EN 50318 line with an 18 m, 2.8 kN stitch wire at every interior
support). The stitch wire is clamped to the messenger 9 m either side of the support and holds the droppers
5 m from it; free at the support, it hangs as a taut string between its clamps, so at the support it is
``(P (L_s / 2 - a) + w_s L_s^2 / 8) / H_s`` below them (dropper pull P at a = 5 m from the support, stitch
weight w_s per metre, length L_s, tension H_s). Its tension pulls the clamps together: between them the
messenger carries ``H_m - H_s``. The droppers near the support now hang from a 2.8 kN wire instead of the
messenger next to its support, so the support zone softens and the elasticity along the span flattens.

Compound (``shinkansen_compound``: St 180 at 24.5 kN, PH 150 auxiliary messenger at 14.7 kN, PHC 110 at
14.7 kN; droppers every 10 m, hangers every 5 m). The hangers hold the contact wire level at its design
height, each carrying the contact wire's weight over 5 m; the auxiliary messenger hangs between its droppers
under its weight ``w_a`` and the hangers' pull ``P_h``, which at the quarter points of a dropper interval
``L_d`` (where the hangers are) gives a sag ``(3 w_a L_d^2 / 32 + P_h L_d / 4) / H_a``: the hangers are that
much shorter than the design height of 0.15 m. Against the simple catenary of the same wires (the same
scenario without ``[line.auxiliary_wire]``) its elasticity is lower and flatter.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from catsim_core import wires
from catsim_core.elasticity import elasticity_along_span
from catsim_core.fem.model import DOF_PER_NODE, beam_axial_forces
from catsim_core.model import build_model
from catsim_core.ocl import formfinding, layout
from catsim_core.params import ParameterError
from catsim_core.scenario import Scenario, bundled_scenario, load_scenario, load_scenario_table, scenario_table

EN = bundled_scenario("en50318_2002")
STITCHED = bundled_scenario("en50318_stitched")
COMPOUND = bundled_scenario("shinkansen_compound")
SUPPORT = 5  # an interior support inside the evaluated spans of both lines


def _compound_variant(change) -> Scenario:
    """The compound scenario with its tables changed by ``change(table)``."""
    table = scenario_table(COMPOUND)
    change(table)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario_table(table, COMPOUND)


def _elasticity_mm_N(scenario: Scenario) -> np.ndarray:
    """Elasticity of the central span every metre (mm/N)."""
    return 1e3 * elasticity_along_span(build_model(scenario), scenario.main_line)[1]


@pytest.fixture(scope="module")
def stitched():
    scenario = load_scenario(STITCHED)
    return scenario, build_model(scenario)


@pytest.fixture(scope="module")
def compound():
    scenario = load_scenario(COMPOUND)
    return scenario, build_model(scenario)


def _installed(path):
    """The scenario and its model with the design polyline free of bending: its static state is then the
    form-finding's (a straight contact wire's rounding of the corners is tests/test_physics_rest_shape.py's)."""
    scenario = load_scenario(path, ['line.contact_wire_rest_shape="installed"'])
    return scenario, build_model(scenario)


@pytest.fixture(scope="module")
def stitched_installed():
    return _installed(STITCHED)


# ------------------------------------------------------------------------------------------------------
# Form-finding
# ------------------------------------------------------------------------------------------------------
def test_the_force_density_solve_of_one_wire_is_the_discrete_string() -> None:
    """On a single wire between two attachments, sum_e q_e (z_j - z_i) = P_i is the string formula."""
    rng = np.random.default_rng(3)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 0.4, 40))])
    load = rng.uniform(1.0, 80.0, len(s))
    z = formfinding.string_heights(s, load, 6.5, 6.2, 16000.0)
    ends = np.stack([np.arange(len(s) - 1), np.arange(1, len(s))], 1)
    q = 16000.0 / np.diff(s)
    z_net = formfinding.force_density_coordinates(ends, q, load, np.array([0, len(s) - 1]), np.array([6.5, 6.2]))
    assert z_net == pytest.approx(z, abs=1e-12)


def test_both_designs_are_in_balance_and_keep_the_contact_wire_at_its_design_heights(stitched_installed) -> None:
    """The static state under gravity is the design: the compound exactly (to the solver's tolerance, so no
    displacement at all), the stitched line within 3 um (at a stitch wire's clamps the messenger bends in
    plan, and the vector sum of the inner messenger's and the stitch wire's pulls falls short of the outer
    messenger's by H_in H_s (1 - cos d_theta) / H_m, 0.05 N)."""
    stitched, compound = stitched_installed, _installed(COMPOUND)
    for (scenario, model), bound in ((stitched, 3e-6), (compound, 0.0)):
        u = model.static.u.reshape(-1, DOF_PER_NODE)[:, :3]
        assert np.abs(u).max() <= bound, scenario.main_line.name
    # the contact wire at its design heights: the compound's is level at 5.0 m under its hangers, and the
    # stitched line's is the EN 50318 line's (the stitch wire changes what holds the droppers, not the design)
    _, c_model = compound
    ocl = c_model.ocl
    hangers = ocl.dropper_station[ocl.dropper_hangs_from == layout.AUXILIARY_WIRE]
    assert ocl.design_contact_height_m[hangers] == pytest.approx(5.0, abs=1e-12)
    s_ocl = stitched[1].ocl
    en = build_model(load_scenario(EN)).ocl
    assert np.array_equal(s_ocl.station_x_m[s_ocl.dropper_station], en.station_x_m[en.dropper_station])
    assert s_ocl.design_contact_height_m[s_ocl.dropper_station] == pytest.approx(
        en.design_contact_height_m[en.dropper_station], abs=1e-12)


def test_the_stitch_wire_hangs_between_its_clamps_and_the_messenger_carries_the_difference(stitched_installed) -> None:
    """At the support the stitch wire is (P (L_s / 2 - a) + w_s L_s^2 / 8) / H_s = 126 mm below its clamps;
    its clamps pull together, so the messenger carries 16 - 2.8 = 13.2 kN between them; and free at the
    support it runs about straight in plan from clamp to clamp, off the messenger's zigzag."""
    scenario, model = stitched_installed
    line, ocl, st = scenario.line, model.ocl, model.network.structure
    sw = line.stitch_wire
    assert sw is not None
    xyz = st.positions_m + model.static.u.reshape(-1, DOF_PER_NODE)[:, :3]
    x_sup = SUPPORT * line.span_length_m
    half, a = sw.length_m / 2, line.dropper.positions_m[0]
    on_stitch = ocl.dropper_hangs_from == layout.STITCH_WIRE
    near = on_stitch & (np.abs(ocl.station_x_m[ocl.dropper_station] - x_sup) < half)
    pull = ocl.dropper_force_N[near]
    assert len(pull) == 2 and pull[0] == pytest.approx(pull[1], rel=1e-9)
    w_s = wires.wire_type(sw.type).mass_per_length_kg_m * scenario.environment.gravity_m_s2
    sag = (pull[0] * (half - a) + w_s * sw.length_m**2 / 8) / sw.tension_N
    assert sag == pytest.approx(0.126, abs=5e-4)
    clamp = ocl.messenger_nodes[np.isclose(ocl.station_x_m, x_sup - half)][0]
    middle = ocl.stitch_nodes[np.argmin(np.abs(xyz[ocl.stitch_nodes, 0] - x_sup))]
    assert xyz[clamp, 2] - xyz[middle, 2] == pytest.approx(sag, abs=2e-4)
    # in plan: the messenger zigzags to its registration 0.2 m off the track centre, the stitch wire keeps
    # to its clamps' line but for 3.5 mm its leaning droppers pull it out by, and the messenger bends at the
    # clamps by 7 mm off its straight chord (0.14 m off the centre there)
    y_support = xyz[ocl.messenger_nodes[ocl.support_station[SUPPORT]], 1]
    assert abs(y_support) == pytest.approx(0.2, abs=1e-6)
    assert abs(xyz[middle, 1] - xyz[clamp, 1]) == pytest.approx(0.0035, abs=5e-4)
    assert abs(xyz[clamp, 1]) == pytest.approx(0.2 * (1 - 2 * half / line.span_length_m) - 0.007, abs=5e-4)
    # horizontal tensions from the static axial forces: N |c_xy| / |c|
    n_axial = beam_axial_forces(st, model.static.u)
    nodes = st.beams.nodes
    chord = xyz[nodes[:, 1]] - xyz[nodes[:, 0]]
    horizontal = n_axial * np.hypot(chord[:, 0], chord[:, 1]) / np.linalg.norm(chord, axis=1)
    x_mid = 0.5 * (xyz[nodes[:, 0], 0] + xyz[nodes[:, 1], 0])
    messenger = ocl.messenger_beams
    inside = messenger[np.abs(x_mid[messenger] - x_sup) < half]
    outside = messenger[np.abs(x_mid[messenger] - x_sup - 30.0) < 20.0]
    assert horizontal[inside] == pytest.approx(line.messenger.tension_N - sw.tension_N, rel=1e-5)
    assert horizontal[outside] == pytest.approx(line.messenger.tension_N, rel=1e-5)
    assert horizontal[ocl.stitch_beams] == pytest.approx(sw.tension_N, rel=1e-5)


def test_hangers_carry_five_metres_of_contact_wire_and_are_as_much_shorter_as_the_auxiliary_sags(compound) -> None:
    """Each inner hanger carries w_c s_h = 0.99 kg/m x 9.81 x 5 m = 48.6 N (and its own 13 g); at the
    quarter points of a 10 m dropper interval it is (3 w_a L_d^2 / 32 + P_h L_d / 4) / H_a = 16.7 mm shorter
    than the auxiliary messenger's design height of 0.15 m above the contact wire."""
    scenario, model = compound
    line, ocl, g = scenario.line, model.ocl, scenario.environment.gravity_m_s2
    aw = line.auxiliary_wire
    assert aw is not None
    is_hanger = ocl.dropper_hangs_from == layout.AUXILIARY_WIRE
    s_in_span = np.mod(ocl.station_x_m[ocl.dropper_station], line.span_length_m)
    inner = is_hanger & (s_in_span > 5.0) & (s_in_span < 45.0)
    w_c = wires.wire_type(line.contact_wire.type).mass_per_length_kg_m * g
    hanger_weight = wires.wire_type(aw.hanger.type).mass_per_length_kg_m * g * ocl.dropper_length_m[inner]
    # (the staggered wire's chord is 1e-4 longer than its 5 m in plan)
    assert ocl.dropper_force_N[inner] == pytest.approx(w_c * 5.0 + hanger_weight, abs=3e-3)
    assert ocl.dropper_force_N[inner] == pytest.approx(48.7, abs=0.05)
    w_a, l_d = wires.wire_type(aw.type).mass_per_length_kg_m * g, 10.0
    sag = (3 * w_a * l_d**2 / 32 + ocl.dropper_force_N[inner] * l_d / 4) / aw.tension_N
    assert sag == pytest.approx(0.0167, abs=1e-4)
    assert ocl.dropper_length_m[inner] == pytest.approx(aw.height_m - sag, abs=2e-5)
    # the droppers hang the auxiliary messenger from the messenger; every link is a slack clamp of the model
    n_d, n_h = line.n_spans * len(line.dropper.positions_m), line.n_spans * len(aw.hanger.positions_m)
    assert int(is_hanger.sum()) == n_h and len(model.line.clamp_top) == n_d + n_h
    assert set(ocl.dropper_lower_nodes[~is_hanger]) <= set(ocl.auxiliary_nodes)
    assert model.network.structure.springs.slack_z[ocl.dropper_clamps].all()


# ------------------------------------------------------------------------------------------------------
# Elasticity
# ------------------------------------------------------------------------------------------------------
def test_the_stitch_wire_flattens_the_elasticity_along_the_span() -> None:
    """Central span of the EN 50318 line, every metre: largest over smallest elasticity 2.40 without stitch
    wires (0.484 / 0.202 mm/N, the smallest at the first dropper, 5 m from the support), 1.49 with them
    (0.504 / 0.339 mm/N): the support zone softens (0.246 -> 0.409 mm/N at the support), mid-span hardly
    changes."""
    plain, stitched = _elasticity_mm_N(load_scenario(EN)), _elasticity_mm_N(load_scenario(STITCHED))
    assert [plain.max(), plain.min(), plain.max() / plain.min()] == pytest.approx([0.484, 0.202, 2.398], abs=2e-3)
    assert [stitched.max(), stitched.min(), stitched.max() / stitched.min()] == pytest.approx(
        [0.504, 0.339, 1.487], abs=2e-3)
    assert stitched.max() / stitched.min() < plain.max() / plain.min()
    assert [plain[0], stitched[0]] == pytest.approx([0.246, 0.409], abs=2e-3)


def test_the_compound_catenary_is_lower_and_flatter_than_the_simple_one_of_the_same_wires() -> None:
    """Central span every metre, mm/N: compound 0.196-0.341 (ratio 1.74, mean 0.273); the same wires as a
    simple catenary (the droppers holding the contact wire every 10 m) 0.160-0.433 (ratio 2.71, mean 0.321)."""
    comp = _elasticity_mm_N(load_scenario(COMPOUND))
    simple = _elasticity_mm_N(_compound_variant(lambda t: t["line"].pop("auxiliary_wire")))
    assert [comp.min(), comp.max(), comp.max() / comp.min(), comp.mean()] == pytest.approx(
        [0.196, 0.341, 1.744, 0.273], abs=2e-3)
    assert [simple.min(), simple.max(), simple.max() / simple.min(), simple.mean()] == pytest.approx(
        [0.160, 0.433, 2.711, 0.321], abs=2e-3)
    assert comp.max() < simple.max() and comp.mean() < simple.mean()
    assert comp.max() / comp.min() < simple.max() / simple.min()


def test_an_auxiliary_messenger_held_vertically_at_the_supports_makes_the_first_hangers_the_stiffest_spot() -> None:
    """The shipped compound hangs its auxiliary messenger from the droppers across each support. Held there
    by a bracket of 5e4 N/m instead, it is lower still (mean 0.232 mm/N) but no longer flatter than the simple
    catenary: the hangers 2.5 m from a held point reach 0.111 mm/N (ratio 2.87 against 2.71)."""
    e = _elasticity_mm_N(_compound_variant(
        lambda t: t["line"]["auxiliary_wire"]["support"].update(vertical_stiffness_N_m=5.0e4)))
    assert [e.min(), e.max(), e.max() / e.min(), e.mean()] == pytest.approx([0.111, 0.318, 2.875, 0.232], abs=2e-3)
    assert int(np.argmin(e)) in (2, 48)  # the first hangers, 2.5 m from a support, to the nearest metre


# ------------------------------------------------------------------------------------------------------
# Loading and running
# ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("override", "message"), [
    ("line.stitch_wire.length_m=8.0",
     (r"line\.stitch_wire\.length_m = 8\.0 m is not allowed: between 2 x the first dropper's distance from a "
     r"support \(10 m: the stitch wire holds the droppers nearest each support\) and span_length_m = 60 m")),
    ("line.stitch_wire.length_m=21.0", (r"line\.stitch_wire\.length_m = 21\.0 m is not allowed: a length whose "
                                       r"clamps \(length_m / 2 from the support\) are off every dropper position")),
    ("line.stitch_wire.tension_N=16000", (r"line\.stitch_wire\.tension_N = 16000\.0 N is not allowed: < "
                                         r"messenger\.tension_N = 16000 N")),
    ('line.stitch_wire.type="Bz35"', r"line\.stitch_wire\.type = \"Bz35\" is not allowed: one of .*BzII35"),
])
def test_a_bad_stitch_wire_is_refused_naming_the_field_the_value_and_what_is_allowed(override, message) -> None:
    with pytest.raises(ParameterError, match=message):
        load_scenario(STITCHED, [override])


@pytest.mark.parametrize(("override", "message"), [
    ("line.auxiliary_wire.hanger.positions_m=[0.0, 25.0]",
     (r"line\.auxiliary_wire\.hanger\.positions_m = 0\.0 m is not allowed: inside the span, 0 < x < "
     r"span_length_m = 50\.0 m")),
    ("line.auxiliary_wire.height_m=0.8", (r"line\.auxiliary_wire\.height_m = 0\.8 m is not allowed: < "
                                         r"system_height_m / 2 = 0\.75 m")),
    ("line.auxiliary_wire.support.vertical_stiffness_N_m=-1.0",
     r"line\.auxiliary_wire\.support\.vertical_stiffness_N_m = -1\.0 N/m is out of range: must be >= 0 N/m"),
    ('line.stitch_wire={type = "BzII35", tension_N = 2800.0, length_m = 18.0}',
     r"line\.stitch_wire = a table is not allowed: no stitch wire on a compound catenary"),
])
def test_a_bad_auxiliary_wire_is_refused_naming_the_field_the_value_and_what_is_allowed(override, message) -> None:
    with pytest.raises(ParameterError, match=message):
        load_scenario(COMPOUND, [override])


def test_a_hanger_that_would_not_reach_is_refused_naming_the_auxiliary_height() -> None:
    """Droppers every 20 m (at 5, 25 and 45 m): between two of them the auxiliary messenger carries four
    hangers, 2.5 and 7.5 m from either dropper, and sags at the inner two by
    (w_a (7.5 x 10 - 7.5^2 / 2) + P_h (2 x 7.5 - 5)) / H_a = 75 mm, more than a 0.02 m design height."""
    w_a, p_h, t_a = 1.35 * 9.81, 48.7, 14700.0
    sag = (w_a * (7.5 * 10.0 - 7.5**2 / 2) + p_h * (2 * 7.5 - 5.0)) / t_a
    assert sag == pytest.approx(0.0754, abs=1e-4)
    with pytest.raises(ParameterError) as err:
        build_model(load_scenario(COMPOUND, ["line.auxiliary_wire.height_m=0.02",
                                             "line.dropper.positions_m=[5.0, 25.0, 45.0]"]))
    message = str(err.value)
    assert message.startswith("auxiliary_wire.height_m = 0.02 m is not allowed: > about ")
    assert ("on line 'Shinkansen heavy compound catenary', so that every hanger has a positive length: the "
            "auxiliary messenger sags") in message
    assert float(message.split("> about ")[1].split(" m")[0]) == pytest.approx(sag, abs=1e-3)


@pytest.mark.parametrize("path", [STITCHED, COMPOUND])
def test_a_short_passage_runs_on_both_types_and_records_every_link(path) -> None:
    """Three spans, run from the middle of the first to the middle of the third: the dynamic solver takes
    the stitch wire droppers and hangers as it takes droppers (slack clamps, recorded as dropper{k}), and
    over the middle span the mean force is the 120 N uplift (momentum balance) within 5 %."""
    from catsim_core.history import named_channels
    from catsim_core.simulation import simulate

    span = 60.0 if path == STITCHED else 50.0
    scenario = load_scenario(path, ["line.n_spans=3", f"operation.start_m={span / 2}", f"operation.end_m={2.5 * span}",
                                    f"output.statistics_start_m={span}", f"output.statistics_end_m={2 * span}"])
    result = simulate(scenario)
    force = result.history.contact_force_N[:, 0]
    assert np.isfinite(force).all() and force.min() >= 0.0
    assert result.statistics[0].contact_force.max_N < 300.0  # filtered
    assert result.statistics[0].contact_force.mean_N == pytest.approx(120.0, rel=0.05)
    line = scenario.line
    n_links = line.n_spans * (len(line.dropper.positions_m) + (
        len(line.auxiliary_wire.hanger.positions_m) if line.auxiliary_wire is not None else 0))
    links = [n for n in named_channels(result.history).names if n.startswith("dropper") and n.endswith(".force_N")]
    assert len(links) == len(result.static_profile["dropper_x_m"]) == n_links
    # every link pulls in the static state (a taut clamp), the hangers with about 5 m of contact wire each
    assert np.all(np.asarray(result.static_profile["dropper_static_force_N"]) > 30.0)
    assert np.isfinite(result.history.dropper_force_N).all() and result.history.dropper_force_N.min() >= 0.0
