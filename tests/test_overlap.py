"""The uninsulated three-span overlap (catsim_core/scenarios/overlap_section.toml).

Two EN 50318 reference catenaries (60 m spans) side by side over the overlap supports O1..O4: the
outgoing wire runs in the contact zone to O3 and is raised by DELTA at O4 on its way to its anchor; the
incoming wire comes down from its anchor, DELTA above the running wire at O1, into the contact zone at O2.
In the middle span O2-O3 both are at the contact wire height, GAP apart, symmetric about the track centre.
The EN 50318 two-mass pantograph at 250 km/h must ride on the outgoing wire alone, then on both at the
same time, then on the incoming wire alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core import wires
from catsim_core.model import build_model
from catsim_core.params import ParameterError
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.statistics import lowpass_zero_phase

DELTA_M = 0.3  # design raise of the out-of-running wire at the outer overlap supports
GAP_M = 0.2  # design lateral distance of the two contact wires in the middle span (uninsulated)
HEIGHT_M = 5.3  # contact wire height in running
SPAN_M = 60.0
O1, O2, O3, O4 = 120.0, 180.0, 240.0, 300.0  # the overlap supports along the track
F_MAX_N = 350.0  # largest (20 Hz filtered) contact force allowed at singular points of AC lines [U]

SCENARIO = bundled_scenario("overlap_section")


@pytest.fixture(scope="module")
def run():
    return simulate(load_scenario(SCENARIO))


def _support_xyz(model, line: int, x_m: float) -> np.ndarray:
    """Static position of a line's contact wire at its support at ``x_m`` (m), (3,)."""
    ln = model.network.lines[line]
    k = int(np.argmin(np.abs(ln.station_x_m[ln.support_station] - x_m)))
    assert ln.station_x_m[ln.support_station[k]] == pytest.approx(x_m)
    node = ln.contact_nodes[ln.support_station[k]]
    st = model.network.structure
    return st.positions_m[node] + model.static.u.reshape(-1, 6)[node, :3]


@pytest.mark.parametrize("temperature_change_K", [0.0, -40.0, 40.0])
def test_lifted_wires_stand_the_design_raise_above_the_running_wire(temperature_change_K: float) -> None:
    """At O4 the outgoing wire, at O1 the incoming one, stands DELTA above the other (static); at O2 and O3
    both are at the contact wire height, GAP apart and inside the collector strip.

    The design state is the static equilibrium at the installation temperature. A temperature change
    lengthens both wires at constant tension (balance weights at the anchors), so the sag, and the raise
    with it, stays: the tolerance is 1 % of the sag the contact wire would have between supports without
    droppers, w L^2 / (8 T), the scale on which any change of the hanging shape would show.
    """
    sc = load_scenario(SCENARIO, [f"environment.temperature_change_K={temperature_change_K}"])
    model = build_model(sc)
    cw = sc.lines[0].contact_wire
    sag = cw.resolved().mass_per_length_kg_m * sc.environment.gravity_m_s2 * SPAN_M**2 / (8 * cw.tension_N)
    tol = 0.01 * sag
    out, inc = 0, 1
    assert _support_xyz(model, out, O4)[2] - _support_xyz(model, inc, O4)[2] == pytest.approx(DELTA_M, abs=tol)
    assert _support_xyz(model, inc, O1)[2] - _support_xyz(model, out, O1)[2] == pytest.approx(DELTA_M, abs=tol)
    half_strip = 0.5 * sc.pantographs[0].collector_width_m
    for x in (O2, O3):
        a, b = _support_xyz(model, out, x), _support_xyz(model, inc, x)
        assert a[2] == pytest.approx(HEIGHT_M, abs=tol) and b[2] == pytest.approx(HEIGHT_M, abs=tol)
        assert a[1] - b[1] == pytest.approx(GAP_M, abs=1e-3)
        assert max(abs(a[1]), abs(b[1])) < half_strip
    for ln in model.network.lines:
        assert ln.dropper_length_m.min() > 0.0


def test_contact_sequence_is_outgoing_then_both_then_incoming(run) -> None:
    """From the contact intervals: the outgoing wire alone from the start, the incoming wire picked up in
    the span where it comes down (O1-O2), both wires in contact together for most of the middle span, the
    outgoing wire left behind in the span where it rises (O3-O4), the incoming wire alone to the end."""
    c = run.contacts
    t = run.history.t_s
    x = run.history.position_m[:, 0]
    out = [i for i in c if i["wire"] == "out"]
    inc = [i for i in c if i["wire"] == "in"]
    assert {i["part"] for i in c} == {"strip"}  # the lumped pantograph has one strip and no horns
    t_in_first = min(i["start_s"] for i in inc)
    t_out_last = max(i["end_s"] for i in out)
    # first only the outgoing wire
    assert out[0]["start_s"] == 0.0 and t_in_first > 0.0
    assert O1 < np.interp(t_in_first, t, x) < O2
    # then only the incoming wire, to the end of the run
    assert O3 < np.interp(t_out_last, t, x) < O4
    assert max(i["end_s"] for i in inc) == pytest.approx(t[-1])

    # in between both at the same time: over the middle span, for most of it
    def on(intervals: list[dict]) -> np.ndarray:
        flag = np.zeros(len(t), bool)
        for i in intervals:
            flag[(t >= i["start_s"] - 1e-9) & (t <= i["end_s"] + 1e-9)] = True
        return flag

    both = on(out) & on(inc)
    middle = (x >= O2) & (x < O3)
    assert both[middle].mean() > 0.5


def test_incoming_wire_is_picked_up_where_its_raise_meets_the_running_wire_uplift(run) -> None:
    """Between O1 and O2 both wires hang alike (same droppers, tension and pre-sag) and the incoming one
    stands DELTA (1 - s / L) above the outgoing one, s from O1. It is at rest until it is first touched, so
    the first touch is where the outgoing wire's uplift under the head has come up to that raise.

    Tolerance: what the wire closes on the strip in one step, DELTA / L * V * dt, plus 1 mm for the two
    wires' hanging shapes between droppers (their chords differ in plan).
    """
    h = run.history
    x = h.position_m[:, 0]
    i = int(np.argmax(h.line_contact_force_N[:, 0, h.lines.index("in")] > 0.0))
    sp = run.static_profile  # static contact wire of the main line, "out"
    uplift = h.panhead_height_m[i, 0] - np.interp(x[i], sp["station_x_m"], sp["contact_wire_height_m"])
    sc = run.scenario
    tol = DELTA_M / SPAN_M * sc.operation.speed_m_s * sc.solver.time_step_s + 1e-3
    assert uplift == pytest.approx(DELTA_M * (1.0 - (x[i] - O1) / SPAN_M), abs=tol)


def test_forces_are_compressive_bounded_and_share_the_uplift(run) -> None:
    """No tensile force on either wire; the 20 Hz filtered force (EN 50317) below F_MAX_N; over the overlap
    the mean of the two wires' forces together is the static uplift F0 (momentum balance, validation.md 6),
    not twice it.

    Momentum balance of the two-mass chain: mean(F_c) = F0 - k2 mean(q2) - c2 (q2(b) - q2(a)) / T -
    (p(b) - p(a)) / T, with q2 the frame's travel, at most the head's travel plus the suspension's
    (range of F_c) / k1, and p the chain's momentum, at most (m1 + m2) max|v_head| in size (quasi-static
    frame). The tolerance is the sum of these bounds.
    """
    h = run.history
    sc = run.scenario
    p = sc.pantographs[0]
    f_out, f_in = (h.line_contact_force_N[:, 0, h.lines.index(line)] for line in ("out", "in"))
    total = h.contact_force_N[:, 0]
    assert f_out.min() >= 0.0 and f_in.min() >= 0.0
    assert np.abs(f_out + f_in - total).max() < 1e-3  # the per-wire forces make up the total
    assert lowpass_zero_phase(total, sc.solver.time_step_s, sc.output.filter_cutoff_Hz).max() < F_MAX_N

    x = h.position_m[:, 0]
    window = (x >= O1) & (x <= O4)
    z_head = h.panhead_height_m[:, 0]
    duration = (O4 - O1) / sc.operation.speed_m_s
    (m1, m2), (k1, k2), (_c1, c2) = p.masses_kg, p.stiffnesses_N_m, p.dampings_Ns_m
    # over the whole run, which starts from the static position q = 0, so |q2| is within it too
    frame_travel = np.ptp(z_head) + np.ptp(total) / k1
    v_head = np.abs(np.gradient(z_head, sc.solver.time_step_s))[window].max()
    tol = k2 * frame_travel + c2 * frame_travel / duration + 2 * (m1 + m2) * v_head / duration
    assert (f_out + f_in)[window].mean() == pytest.approx(p.static_uplift_N, abs=tol)


def test_run_may_end_on_the_incoming_line_beyond_the_main_one() -> None:
    """Without [[tracks]] the straight track runs to where the last OCL ends (the incoming line, 60 m +
    6 x 60 m = 420 m), not to the end of the first one (360 m)."""
    end = 60.0 + 6 * SPAN_M
    sc = load_scenario(SCENARIO, [f"operation.end_m={end - 10.0}"])
    assert sc.operation.end_m > sc.lines[0].start_m + sc.lines[0].length_m
    with pytest.raises(ParameterError) as err:
        load_scenario(SCENARIO, [f"operation.end_m={end + 10.0}"])
    assert "operation.end_m" in str(err.value) and f"{end:g} m" in str(err.value)


def test_dropper_without_positive_length_is_refused_naming_the_system_height() -> None:
    """A dropper's length moves one for one with the system height (the messenger hangs system_height_m
    above the contact wire at every support), but for the dropper weight the messenger carries: the
    smallest system height named is the design's minus its shortest dropper, to within the sag that
    weight change gives a messenger span, at most n_d w_d dh L / (4 T_m) (all of it at mid-span)."""
    sc = load_scenario(SCENARIO)
    nominal = build_model(sc)
    ln = sc.lines[1]
    needed = ln.system_height_m - nominal.network.lines[1].dropper_length_m.min()
    low = round(needed - 0.05, 3)
    with pytest.raises(ParameterError) as err:
        build_model(load_scenario(SCENARIO, [f"lines[1].system_height_m={low}"]))
    message = str(err.value)
    assert f"system_height_m = {low} m" in message and "'in'" in message
    allowed = float(message.split("> about ")[1].split(" m")[0])
    w_d = wires.wire_type(ln.dropper.type).mass_per_length_kg_m * sc.environment.gravity_m_s2
    dh = ln.system_height_m - low
    tol = len(ln.dropper.positions_m) * w_d * dh * SPAN_M / (4 * ln.messenger.tension_N)
    assert allowed == pytest.approx(needed, abs=tol)


def test_the_statistics_do_not_depend_on_the_order_of_the_lines():
    """The same overlap with its two [[lines]] tables swapped: the uplift at the supports and the raw force
    before them are taken over every OCL's supports (they were the first table's only: 32.4 against 22.5 mm
    with the tables swapped, QA on two pantographs), so both orders give the same figures; the supports of
    the second line are recorded as `<line>.support<k>`."""
    from catsim_core.params import load_toml
    from catsim_core.scenario import load_scenario_table

    path = bundled_scenario("overlap_section")
    table = load_toml(path)
    swapped = dict(table, lines=list(reversed(table["lines"])))
    short = ["operation.start_m=150", "operation.end_m=250", "output.statistics_start_m=165",
             "output.statistics_end_m=245"]
    a = simulate(load_scenario_table(table, path, short))
    b = simulate(load_scenario_table(swapped, path, short))
    sa, sb = a.statistics[0], b.statistics[0]
    assert sa.max_uplift_at_support_mm == pytest.approx(sb.max_uplift_at_support_mm, rel=1e-9)
    assert sa.support_zones.raw_std_N == pytest.approx(sb.support_zones.raw_std_N, rel=1e-9)
    assert sa.contact_force.mean_N == pytest.approx(sb.contact_force.mean_N, rel=1e-9)
    from catsim_core.history import named_channels

    names = named_channels(a.history).names
    assert sorted(set(a.history.support_line.tolist())) == [0, 1]
    assert f"{a.history.lines[1]}.support0.uplift_m" in names and "support0.uplift_m" in names
