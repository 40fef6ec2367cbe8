"""The paper's crossing section (Koyama et al. 2021, section 4.2, Figs. 7-10; validation.md 4.2).

A Shinkansen-type 3D pantograph runs from the turnout route onto the main track at 30 km/h. The paper
shows: only the side-track wire at first; the horn touches the main-track wire on entering the crossing;
both wires in contact at the same time; afterwards only the main-track wire; forces within about
0-200 N and heights about 5000-5100 mm.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from catsim_core.alignment import Alignment
from catsim_core.model import build_model
from catsim_core.ocl.layout import build_line
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.simulation import simulate


@pytest.fixture(scope="module")
def crossing():
    return simulate(load_scenario(bundled_scenario("koyama2021_crossing")))


def test_contact_sequence_is_side_then_horn_on_main_then_both_then_main_only(crossing) -> None:
    c = crossing.contacts
    side = [x for x in c if x["wire"] == "side"]
    main = [x for x in c if x["wire"] == "main"]
    # only the side wire at first
    assert c[0]["wire"] == "side" and c[0]["part"] == "strip" and c[0]["start_s"] == 0.0
    # the first touch of the main wire is by a horn
    assert main[0]["part"] == "horn"
    # both wires in contact at the same time
    side_end = max(x["end_s"] for x in side)
    assert main[0]["start_s"] < side_end
    # afterwards only the main wire, on the strips, to the end of the run
    assert main[-1]["part"] == "strip" and main[-1]["end_s"] == pytest.approx(crossing.history.t_s[-1])
    assert all(x["start_s"] < side_end for x in side)


def test_forces_and_heights_stay_in_the_papers_ranges(crossing) -> None:
    h = crossing.history
    assert h.lines == ("main", "side")
    for line in range(2):
        f = h.line_contact_force_N[:, 0, line]
        assert f.min() >= 0.0 and f.max() < 200.0
        z = h.line_contact_height_m[:, 0, line]
        z = z[np.isfinite(z) & (f > 0.0)]
        assert 4.99 < z.min() and z.max() < 5.10


def test_crossing_clamp_joins_the_wires_where_they_cross_with_the_side_wire_60_mm_above() -> None:
    sc = load_scenario(bundled_scenario("koyama2021_crossing"))
    model = build_model(sc)
    net = model.network
    (k,) = net.crossing_springs
    st = net.structure
    a, b = st.springs.node_a[k], st.springs.node_b[k]
    pa, pb = st.positions_m[a], st.positions_m[b]
    assert np.hypot(*(pa[:2] - pb[:2])) < 1e-6  # both wires have a node at the plan crossing point
    assert pa[0] == pytest.approx(120.0, abs=1.0)  # about 120 m from the start of the main track
    # side wire: 5.00 m at its third support, 5.15 m at the anchor; the crossing is 2/5 along that span
    assert pb[2] - pa[2] == pytest.approx(0.4 * 0.15, abs=2e-3)


def test_contact_wire_on_a_curve_runs_in_chords_offset_by_the_versine() -> None:
    """With zero stagger the contact wire's mid-span point lies L^2 / (8 R) inside the curve (sagitta
    R - sqrt(R^2 - L^2 / 4) of the chord between registration points)."""
    sc = load_scenario(bundled_scenario("koyama2021_crossing"))
    line = replace(sc.lines[1], stagger_at_supports_m=(0.0, 0.0, 0.0, 0.0), height_at_supports_m=())
    track = Alignment.from_params(sc.tracks[1])
    side = build_line(line, sc.environment, 0.25, track)
    st = side.structure
    mid = side.contact_nodes[np.argmin(np.abs(side.station_x_m - 25.0))]
    _s, offset = track.project(st.positions_m[mid, :2])
    R, L = 930.0, 50.0
    assert offset == pytest.approx(R - np.sqrt(R**2 - (L / 2) ** 2), rel=2e-3)


def test_pantograph_bases_evaluated_by_blocks_equal_the_single_evaluations_bit_for_bit() -> None:
    # On the curved turnout route the stepper evaluates the bases of 256 steps at once; the numbers must
    # be those of PanheadKinematics.base_point at each step, across block boundaries and in any order of calls.
    from catsim_core.solver.panhead import BASE_BLOCK, PanheadKinematics

    model = build_model(load_scenario(bundled_scenario("koyama2021_crossing")))
    kinematics = PanheadKinematics(model.system)
    steps = [BASE_BLOCK + 3, 0, 5, BASE_BLOCK - 1, BASE_BLOCK, 2 * BASE_BLOCK + 17, 7]  # jumps back and forth
    for n in steps:
        x = model.pantograph_x_m(n)[0]
        point, frame = kinematics.base(0, x)
        ref_point, ref_frame = PanheadKinematics(model.system).base_point(0, x)
        np.testing.assert_array_equal(point, ref_point)
        np.testing.assert_array_equal(frame, ref_frame)


@pytest.mark.parametrize(("override", "message"), [
    ('crossings[0].line_b="main"', (r"^crossings\[0\]\.line_b = \"main\" is not allowed: another OCL than line_a "
                                   r"\(one of side\)")),
    ("crossings[0].near_m=-50", (r"^crossings\[0\]\.near_m = -50(\.0)? m is not allowed: within \[0, 200\] m, along "
                                r"the track of line_a \('main'\)")),
    ("lines[1].stagger_at_supports_m=[0.2, -0.2, 0.2, 2.2]",
     r"^crossings\[0\] \('main' and 'side'\): the two contact wires do not cross in plan"),
])
def test_a_crossing_that_cannot_be_is_refused_by_its_key(override: str, message: str) -> None:
    """A crossing of a line with itself (it joined the support node to itself and left the real crossing
    unclamped, silently), a near_m off the track (the track's own message named only s) and two wires that do
    not cross (the message named no crossing): each one message naming the crossing."""
    from catsim_core.params import ParameterError

    with pytest.raises(ParameterError, match=message):
        build_model(load_scenario(bundled_scenario("koyama2021_crossing"), [override]))
