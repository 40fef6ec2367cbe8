"""Whole-run behaviour: a trailing pantograph, base motion, the loader's checks on bad input."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from catsim_core.model import build_model
from catsim_core.params import ParameterError
from catsim_core.scenario import SpeedWarning, bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.solver.outputs import outputs
from catsim_core.solver.state import PantographInputs
from catsim_core.solver.stepping import make_stepper

EN = bundled_scenario("en50318_2002")


def _with_trailing(offset_m: float) -> str:
    """The EN 50318 scenario with a second, identical pantograph ``offset_m`` behind the first."""
    text = EN.read_text()
    block = text[text.index("[[pantographs]]"):text.index("[operation]")]
    trailing = block.replace('name = "EN 50318 two-mass"', f'name = "trailing"\noffset_m = {offset_m}')
    return text.replace("[operation]", trailing + "\n[operation]")


@pytest.fixture(scope="module")
def two_pantographs(tmp_path_factory):
    path = tmp_path_factory.mktemp("trail") / "two.toml"
    path.write_text(_with_trailing(200.0))
    # long enough for the trailing pantograph to cross the evaluation window as well
    return simulate(load_scenario(path, ["operation.start_m=230", "operation.end_m=490",
                                         "output.statistics_start_m=240", "output.statistics_end_m=285"]))


def test_trailing_pantograph_runs_200_m_behind(two_pantographs) -> None:
    h = two_pantographs.history
    np.testing.assert_allclose(h.position_m[:, 0] - h.position_m[:, 1], 200.0)
    for k in (0, 1):
        force = h.contact_force_N[:, k]
        assert np.all(np.isfinite(force))
        # momentum balance over the run: mean force close to the 120 N static uplift
        assert abs(force.mean() - 120.0) < 0.05 * 120.0


def test_scalar_pantograph_position_is_the_array_one(two_pantographs) -> None:
    """Model.pantograph_position_m (what the FMU reads every step) gives pantograph_x_m's numbers, bit for bit."""
    model = build_model(two_pantographs.scenario)
    for step in (0, 1, 777, 10**6 + 3):
        assert [model.plan.pantograph_position_m(i, step) for i in range(2)] == model.pantograph_x_m(step).tolist()


def test_both_pantographs_get_statistics_over_the_same_stretch_of_line(two_pantographs) -> None:
    stats = two_pantographs.statistics
    assert [s.pantograph for s in stats] == ["EN 50318 two-mass", "trailing"]
    for s in stats:
        assert (s.window_start_m, s.window_end_m) == (240.0, 285.0)
        # 45 m at 300 km/h, sampled every 1 ms
        assert s.contact_force.n_samples == pytest.approx(45.0 / (300.0 / 3.6) / 1e-3, abs=2)
    # the trailing pantograph runs on a line the leading one has set swinging: its force differs
    assert stats[1].contact_force.std_N != pytest.approx(stats[0].contact_force.std_N, rel=1e-3)


def test_base_heave_moves_the_pantograph_and_changes_the_force() -> None:
    """A 5 mm step of the base through the 50 N/m frame spring adds 0.25 N of static force: over a run the
    mean contact force rises by k2 * dz."""
    sc = load_scenario(EN, ["operation.start_m=30", "operation.end_m=110", "output.statistics_start_m=40",
                            "output.statistics_end_m=100"])
    model = build_model(sc)
    means = []
    for dz in (0.0, 0.005):
        stepper = make_stepper(model.system)
        st = stepper.initial_state()
        forces = []
        for _ in range(600):
            stepper.step(st, [PantographInputs(base_dz_m=dz)])
            forces.append(outputs(model.system, st).contact_force_N[0])
        means.append(np.mean(forces[300:]))
    assert means[1] - means[0] == pytest.approx(50.0 * 0.005, rel=0.5)


def test_initial_state_takes_the_initial_base_roll() -> None:
    """A base rolled by phi tilts the strip and moves it sideways by the lever; the initial state is set up
    with that pose, so the run starts in static contact (force F0, gap -F0/alpha) and stays in contact."""
    sc = load_scenario(EN, ["operation.start_m=30", "operation.end_m=110", "output.statistics_start_m=40",
                            "output.statistics_end_m=100"])
    model = build_model(sc)
    stepper = make_stepper(model.system)
    roll = [PantographInputs(base_roll_rad=0.01)]
    st = stepper.initial_state(roll)
    assert outputs(model.system, st).contact_force_N[0] == pytest.approx(120.0)
    # the strip found with the rolled pose sits F0 (1/alpha + in-element kink) inside the wire's chord
    lever = st.head_reference_m[0] - sc.pantographs[0].base_height_m
    q0 = st.q[0]
    search = stepper.search  # type: ignore[attr-defined]  # the linearized stepper's contact search
    (pair,) = search.pairs(0, model.pantograph_x_m(0)[0], st.u, q0, lever, roll[0].pose())
    kink = model.line.contact_local_compliance(pair.element, pair.s)
    assert -pair.gap_m == pytest.approx(120.0 * (1.0 / 5.0e4 + kink), rel=1e-6)
    (level,) = search.pairs(0, model.pantograph_x_m(0)[0], st.u, q0, lever, PantographInputs().pose())
    # the rolled strip is moved sideways by lever * sin(phi) (lever: base point to head), so the wire crosses
    # it that much further along: Y = -width/2 + r width
    shift = (pair.r - level.r) * sc.pantographs[0].collector_width_m
    assert shift == pytest.approx(lever * math.sin(0.01), rel=2e-3)
    for _ in range(50):
        stepper.step(st, roll)
    assert 60.0 < outputs(model.system, st).contact_force_N[0] < 180.0


@pytest.mark.parametrize(
    ("override", "named", "allowed"),
    [
        ("line.contact_wire.tension_N=-20000", "tension_N", "> 0"),
        ("line.spans=3", "line.spans", "allowed keys"),
        ("operation.speed_km_h=450", "operation.speed_km_h", "wave speed"),
        ("line.dropper.positions_m=[5.0, 10.5, 61.0]", "dropper.positions_m", "inside the span"),
        ("solver.mode=explicit", "solver.mode", "linearized"),
        ("operation.end_m=700", "operation.end_m", "line length"),
    ],
)
def test_bad_input_names_key_value_and_what_is_allowed(override: str, named: str, allowed: str) -> None:
    with pytest.raises(ParameterError) as err:
        load_scenario(EN, [override])
    message = str(err.value)
    assert named in message
    assert allowed in message
    assert "Traceback" not in message


def test_missing_scenario_file(tmp_path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(ParameterError, match="nope.toml"):
        load_scenario(missing)


def test_speed_warning_above_70_percent_of_wave_speed() -> None:
    c_km_h = math.sqrt(20000.0 / 1.35) * 3.6
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_scenario(EN, [f"operation.speed_km_h={0.75 * c_km_h:.1f}"])
    assert any(issubclass(w.category, SpeedWarning) for w in caught)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_scenario(EN, [f"operation.speed_km_h={0.65 * c_km_h:.1f}"])
    assert not any(issubclass(w.category, SpeedWarning) for w in caught)


def test_condensed_step_solves_the_full_system() -> None:
    """The linearized step solves ``S u = r + B nu`` through windows of ``U^-T w``, dropping tails below
    ``influence_tolerance``; the state carries ``K_s u``, ``K_s v`` computed from that equation without a
    sparse product. Both are checked against direct products after a stretch with contact, slack droppers
    and support passages: agreement to 1e-7 of the largest entry means the condensed solution satisfies
    the full equation and the carried products have not drifted."""
    sc = load_scenario(EN, ["operation.start_m=50", "operation.end_m=150", "output.statistics_start_m=60",
                            "output.statistics_end_m=140"])
    model = build_model(sc)
    stepper = make_stepper(model.system)
    st = stepper.initial_state()
    for _ in range(400):
        stepper.step(st, [PantographInputs()])
    assert st.counters["dropper_retries"] > 0  # droppers went slack on the way
    for carried, vector in ((st.ks_u, st.u), (st.ks_v, st.v)):
        direct = model.k_struct @ vector
        assert np.max(np.abs(carried - direct)) <= 1e-7 * np.max(np.abs(direct))


def test_a_diverging_line_stops_the_run_within_a_hundred_steps_with_the_reason() -> None:
    """A solution that grows without bound stays finite for many steps (an unstable member grew to 4.6e7 before
    the contact noticed it and the run stopped with a misleading dewirement); :func:`advance` checks the line
    every ``DIVERGENCE_CHECK_STEPS`` steps against ``DIVERGED_DISPLACEMENT`` and names the time and the DOF.
    A stepper whose line grows by 10 % a step from 1 mm passes 1 m after ``ln(1000) / ln(1.1)`` = 72.5 steps:
    the step from 100 is refused and the state stays at step 100, as a refused step leaves it (the FMU's
    fmi2Discard rests on that); a NaN state is refused before its first step."""
    import contextlib
    from types import SimpleNamespace

    from catsim_core.solver.errors import StepError
    from catsim_core.solver.stepping import DIVERGED_DISPLACEMENT, DIVERGENCE_CHECK_STEPS, advance

    def grow(state, _inputs):
        state.step += 1
        state.u *= 1.1

    line = SimpleNamespace(describe_dof=lambda k: f"line DOF {k} (reduced numbering)")
    stepper = SimpleNamespace(system=SimpleNamespace(dt=1e-3, line=line), blas=contextlib.nullcontext(), step=grow)
    state = SimpleNamespace(step=0, u=np.zeros(50))
    state.u[17] = 1e-3 * DIVERGED_DISPLACEMENT
    with pytest.raises(StepError, match=r"diverged by t = 0\.1000 s: line DOF 17 \(reduced numbering\) has moved "
                                        rf"by {1e-3 * 1.1**100:.3g} \(m or rad\)"):
        advance(stepper, state, [], 10 * DIVERGENCE_CHECK_STEPS)
    assert state.step == DIVERGENCE_CHECK_STEPS and math.log(1e3) / math.log(1.1) < DIVERGENCE_CHECK_STEPS
    state = SimpleNamespace(step=0, u=np.full(50, np.nan))
    with pytest.raises(StepError, match=r"diverged by t = 0\.0000 s: line DOF 0 .* has moved by nan"):
        advance(stepper, state, [], 10 * DIVERGENCE_CHECK_STEPS)  # checked before the first step too
    assert state.step == 0


def test_a_line_dof_is_described_by_its_component_and_its_nodes_position(tmp_path) -> None:
    """What the divergence message names: the contact wire's vertical DOF at the first support of the short
    line (30 m along, 5.3 m up, stagger 0.2 m), found back from its reduced index."""
    from fmu_support import short_scenario_text

    path = tmp_path / "short.toml"
    path.write_text(short_scenario_text())
    line = build_model(load_scenario(path)).system.line
    k = int(line.support_uz[1])
    x, y, z = line.dof_node_m[k]
    assert line.dof_component[k] == 2 and z == pytest.approx(5.3, abs=1e-9)
    assert line.describe_dof(k) == f"line DOF {k} (uz of the node at x = {x:.2f} m, y = {y:+.3f} m, z = 5.300 m)"


def test_a_dewirement_names_the_collector_reach_on_the_wire_s_side() -> None:
    """The crossing's 3D panhead moved sideways by its base (0 to -0.44 m over 44 ms) loses the side line's wire at
    +0.801 m. Its contact elements reach 0.799 m on that side and 0.802 m on the other: before, the message gave the
    larger, 'beyond the end of its collector (half width 0.802 m)' for a wire 0.801 m out. The reach it names is
    now the wire's side's, and the wire is beyond it."""
    import re

    from catsim_core.model import build_model
    from catsim_core.solver.errors import DewirementError
    from catsim_core.solver.state import PantographInputs
    from catsim_core.solver.stepping import advance, make_stepper

    model = build_model(load_scenario(bundled_scenario("koyama2021_crossing")))
    stepper = make_stepper(model.system)
    state = stepper.initial_state()
    with pytest.raises(DewirementError) as caught:
        advance(stepper, state, lambda n: [PantographInputs(base_dy_m=-min(0.95, 10.0 * n * 1e-3))], 100)
    found = re.search(r"is ([-+]\d\.\d{4}) m from the panhead's centre, beyond the end of its collector \(half "
                      r"width (\d\.\d{4}) m on that side\)", str(caught.value))
    assert found, str(caught.value)
    assert abs(float(found[1])) > float(found[2])


def test_a_trailing_pantograph_that_would_not_cross_the_whole_window_is_refused(tmp_path) -> None:
    """Statistics are over the window along each pantograph's own position: 100 m behind, a run to 420 m takes
    the second pantograph to 320 m only, and its statistics would cover 80 of the window's 120 m."""
    from catsim_core.params import ParameterError

    path = tmp_path / "two.toml"
    path.write_text(_with_trailing(100.0))
    with pytest.raises(ParameterError) as err:
        load_scenario(path, ["operation.start_m=130", "operation.end_m=420"])
    assert str(err.value).startswith("output.statistics_end_m = 360.0 m is not allowed: <= operation.end_m - the last "
                                     "pantograph's offset = 320 m (pantograph 2, pantographs[1].offset_m = 100 m, "
                                     "runs 30 .. 320 m)"), str(err.value)
    assert "operation.end_m >= 460 m" in str(err.value)
    assert load_scenario(path, ["operation.start_m=130", "operation.end_m=460"]).operation.end_m == 460.0


def test_pantograph_names_frame_files_and_the_first_lines_start_are_checked_at_load(tmp_path) -> None:
    """Found by running several pantographs: two of one name (results, contact intervals and a traffic's
    pantograph go by name) were taken; a missing 3D pantograph file was found when the model was built, naming
    no key; a trailing pantograph before where the line starts stopped the run at t = 0."""
    from catsim_core.params import ParameterError

    path = tmp_path / "two.toml"
    path.write_text(_with_trailing(100.0).replace('name = "trailing"', 'name = "EN 50318 two-mass"'))
    with pytest.raises(ParameterError, match=r"pantographs\[\]\.name = .* is not allowed: distinct names \('EN 50318 "
                                             r"two-mass' is given twice\)"):
        load_scenario(path, ["operation.start_m=130", "operation.end_m=470"])
    with pytest.raises(ParameterError, match=r'pantographs\[0\]\.frame3d = "/nowhere/p\.toml" is not allowed: a bundled '
                                             r"3D pantograph name \(shinkansen, single_arm_conventional\) or an "
                                             r"existing TOML file"):
        load_scenario(EN, ["pantographs[0].model=frame3d", "pantographs[0].masses_kg=[]",
                           "pantographs[0].frame3d=/nowhere/p.toml"])
    with pytest.raises(ParameterError, match=r'pantographs\[0\]\.frame3d = "shinkansenn" is not allowed'):
        load_scenario(EN, ["pantographs[0].model=frame3d", "pantographs[0].masses_kg=[]",
                           "pantographs[0].frame3d=shinkansenn"])
    path.write_text(_with_trailing(100.0))
    with pytest.raises(ParameterError, match=r"operation.start_m = 130.0 m is not allowed: >= where the earliest OCL on the "
                                             r"run's track starts, 50 m, plus the last pantograph's offset 100 m = "
                                             r"150 m"):
        load_scenario(path, ["line.start_m=50", "operation.start_m=130", "operation.end_m=470"])


def test_the_statistics_look_at_the_supports_of_the_lines_on_the_run_track() -> None:
    """Support positions are along each OCL's own track: the crossing's pantograph runs on the side track, and
    the main line's supports stand at positions along the main track (its X = 100 m support is not under the
    pantograph), so only the side line's count; the overlap's two lines share the track."""
    assert load_scenario(bundled_scenario("koyama2021_crossing")).run_track_lines == (1,)
    assert load_scenario(bundled_scenario("overlap_section")).run_track_lines == (0, 1)
    assert load_scenario(EN).run_track_lines == (0,)


def test_a_panhead_thrown_up_through_the_wire_is_said_to_have_left_it_vertically() -> None:
    """A lift of 30000 V^2 N (pantographs[0].aero_lift_coefficients) throws the EN 50318 panhead up through the wire
    within 0.1 s. The wire is then within the collector's lateral reach but crosses none of its elements, and the
    message called that a lateral dewirement ('stagger, wind or lateral motion'); it now says the wire is below
    the panhead's contact line (by more than VERTICAL_LOSS_M) and that the panhead left it vertically."""
    import re

    from catsim_core.solver.errors import DewirementError
    from catsim_core.solver.search import VERTICAL_LOSS_M

    text = _stopped_by_a_lift(30000.0, DewirementError)
    found = re.search(r"is (\d+\.\d{3}) m below the panhead's contact line, [-+]\d\.\d{3} m from its centre: the "
                      r"panhead has left the wire vertically", text)
    assert found, text
    assert float(found[1]) > VERTICAL_LOSS_M and "stagger, wind" not in text


def _stopped_by_a_lift(coefficient: float, error: type) -> str:
    """The message of ``error`` that stops an EN 50318 run (to 380 m) under a lift of ``coefficient`` V^2 N."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(bundled_scenario("en50318_2002"),
                           ["operation.end_m=380", f"pantographs[0].aero_lift_coefficients=[{coefficient}, 0, 0]"])
    with pytest.raises(error) as caught:
        simulate(sc)
    return str(caught.value)


@pytest.mark.parametrize(("component", "unit"), [("uz", "m"), ("ry", "rad")])
def test_a_diverged_dof_is_reported_in_its_own_unit(component: str, unit: str) -> None:
    """The divergence check named a translation's move as '1.06 (m or rad)'; given the DOF's unit
    (``stepping.dof_unit``, which advance passes) it says it, and that a load beyond what the linearized line
    holds (a 1000 N uplift moved a node by 1.06 m) stops a run the same way."""
    from types import SimpleNamespace

    from catsim_core.solver.errors import StepError
    from catsim_core.solver.stepping import check_not_diverged

    state = SimpleNamespace(u=np.array([0.0, 0.3, -1.06]), step=700)
    with pytest.raises(StepError) as caught:
        check_not_diverged(state, 1e-3, lambda k: f"line DOF {k} ({component} of the node at x = 1.00 m)",
                           lambda k: unit)
    text = str(caught.value)
    assert f"line DOF 2 ({component} of the node at x = 1.00 m) has moved by -1.06 {unit} from the static state" in text
    assert "t = 0.7000 s" in text and "a load, an uplift, a lift or a base motion" in text


def test_the_line_gives_each_dofs_unit_for_the_divergence_message() -> None:
    """``stepping.dof_unit``: metres for the translations, radians for the rotations, by the DOF's component."""
    from catsim_core.solver.stepping import dof_unit

    line = build_model(load_scenario(bundled_scenario("en50318_2002"))).system.line
    units = {int(c): dof_unit(line, k) for k, c in enumerate(line.dof_component[:60])}
    assert units == {0: "m", 1: "m", 2: "m", 3: "rad", 4: "rad", 5: "rad"}


def test_a_panhead_pulled_down_to_its_base_stops_the_run_with_the_reason() -> None:
    """A downward lift of 30000 V^2 N pulls the EN 50318 panhead off the wire and down: the models have no lower
    stop, and the panhead fell on (in the FMU below the rail within 3 s, with the wire still over the strip in
    plan, so no contact-search error came). The run now stops at the first check after the panhead reaches its
    base (base_height_m 3.9 m), naming the pantograph, the time and both heights."""
    import re

    from catsim_core.solver.errors import StepError

    text = _stopped_by_a_lift(-30000.0, StepError)
    found = re.search(r"^pantograph 1 at t = (\d\.\d{4}) s: its panhead is at (-?\d+\.\d{3}) m, down to its base "
                      r"\(3\.900 m\): pulled down beyond its stroke", text)
    assert found, text
    assert float(found[2]) <= 3.9 and float(found[1]) <= 0.2
