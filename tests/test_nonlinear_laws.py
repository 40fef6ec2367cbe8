"""The laws hold at every accepted step: the check of a solved step, the linearized solve, the nonlinear
mode's iterations to consistent states and its sub-steps."""

from __future__ import annotations

import numpy as np
import pytest

from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver import consistency
from catsim_core.solver.consistency import TOLERANCE_M, TOLERANCE_N, contact_force_bounds, law_violation
from catsim_core.solver.linearized import LinearizedStepper
from catsim_core.solver.nonlinear import NewtonConvergenceError, NonlinearStepper
from catsim_core.solver.outputs import outputs
from catsim_core.solver.state import PantographInputs

ALPHA, BETA, DT = 5.0e4, 1.0e4, 1e-3
SHORT = ["operation.start_m=240", "operation.end_m=262", "output.statistics_start_m=245",
         "output.statistics_end_m=260"]


def test_force_bounds_are_the_penalty_law() -> None:
    """F = alpha d + beta max(d / dt + e, 0) pressed, 0 with the gap open, 0 .. beta max(e, 0) touching."""
    delta = np.array([2e-4, 2e-4, -1e-4, 0.0, 0.0])
    e = np.array([0.05, -0.5, 0.3, 0.02, -0.02])
    lo, hi = contact_force_bounds(delta, e, np.full(5, ALPHA), np.full(5, BETA), DT)
    pressed = ALPHA * 2e-4 + BETA * max(2e-4 / DT + 0.05, 0.0)
    np.testing.assert_allclose(lo, [pressed, ALPHA * 2e-4, 0.0, 0.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(hi, [pressed, ALPHA * 2e-4, 0.0, BETA * 0.02, 0.0], rtol=1e-15)


class _Problem:
    def __init__(self, n_c: int, rate_const: float):
        self.contacts = [None] * n_c
        self.rate_const = np.full(n_c, rate_const)
        self.alpha = np.full(n_c, ALPHA)
        self.beta = np.full(n_c, BETA)


class _Solution:
    def __init__(self, delta: float, force: float):
        self.delta = np.array([delta])
        self.nu = np.array([force])
        self.slack = self.new_slack = np.zeros(0, bool)
        self.u = np.zeros(0)


@pytest.mark.parametrize(("delta", "force", "broken"), [
    (0.65e-3, 0.0, True),  # zero force with the strip 0.65 mm inside the wire (the frozen nonlinear mode's)
    (-0.65e-3, 277.0, True),  # force with the gap 0.65 mm open
    (0.65e-3, ALPHA * 0.65e-3, False),  # the law (receding: no damping)
    (0.5 * TOLERANCE_M, 0.0, False),  # within the penetration tolerance of the gap
    (-1e-3, 0.5 * TOLERANCE_N, False),  # within the force tolerance
])
def test_a_step_breaking_the_contact_law_is_found(delta: float, force: float, broken: bool) -> None:
    assert law_violation(_Problem(1, -1.0), _Solution(delta, force), None, DT) is broken  # type: ignore[arg-type]


def test_every_linearized_step_satisfies_the_laws(monkeypatch) -> None:
    """The linearized solve iterates the states to consistency: no step of a stretch with contact, slack
    droppers and a support passage breaks a law."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT))
    stepper = LinearizedStepper(model.system)
    broken = []
    solve = stepper.condensation.solve

    def checked(prob, rhs, *args, **kwargs):
        sol = solve(prob, rhs, *args, **kwargs)
        broken.append(consistency.law_violation(prob, sol, stepper.condensation, model.dt))
        return sol

    monkeypatch.setattr(stepper.condensation, "solve", checked)
    st = stepper.initial_state()
    for _ in range(250):
        stepper.step(st, [PantographInputs()])
    assert len(broken) == 250 and not any(broken)
    assert st.counters["dropper_retries"] > 0  # droppers changed state on the way


def test_nonlinear_steps_count_violations_and_substeps() -> None:
    """A short nonlinear stretch: no step breaks a law, and the counters are reported."""
    from catsim_core.simulation import simulate

    result = simulate(load_scenario(bundled_scenario("en50318_2002"), SHORT + ["solver.mode=nonlinear"]))
    assert result.counters["contact_law_violations"] == 0
    assert result.counters["substeps"] >= 0
    assert result.counters["newton_iterations"] >= result.steps


def _contact_forces(overrides: list[str], steps: int) -> tuple[np.ndarray, float]:
    """The contact force of ``steps`` nonlinear steps of the EN 50318 stretch, and the solves per step."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT + ["solver.mode=nonlinear",
                                                                                 *overrides]))
    stepper = NonlinearStepper(model.system)
    st = stepper.initial_state()
    forces = []
    for _ in range(steps):
        stepper.step(st, [PantographInputs()])
        forces.append(outputs(model.system, st).contact_force_N[0])
    return np.array(forces), st.counters["newton_iterations"] / steps


def test_the_weighted_convergence_test_pins_the_contact_force_with_fewer_solves() -> None:
    """The default test (out-of-balance over the iteration matrix's diagonal at most 2e-9 m) against iterating
    to 1e-15 m, about 1e-9 N on the contact wire: the contact force within 0.02 N (measured over whole EN
    passages: 0.0004-0.010 N), in fewer solves."""
    default, solves = _contact_forces([], 400)
    tight, tight_solves = _contact_forces(["solver.newton_tolerance_m=1e-15", "solver.max_newton_iterations=40"],
                                          400)
    assert np.max(np.abs(default - tight)) <= 0.02
    assert default.max() > 100.0  # in contact, over a stretch with droppers and a support
    assert solves < tight_solves - 2


def test_a_cut_step_is_two_steps_of_half_the_step() -> None:
    """A step cut in halves gives, bit for bit, the state of two steps of a stepper built with dt / 2 from the
    same state on its finer grid; the state is back on the step's grid after it."""
    from dataclasses import replace

    from catsim_core.solver.newmark import NewmarkConstants

    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT + ["solver.mode=nonlinear"]))
    stepper = NonlinearStepper(model.system)
    st = stepper.initial_state()
    inputs = [PantographInputs()]
    for _ in range(20):
        stepper.step(st, inputs)
    plan = model.plan
    half_plan = replace(plan, newmark=NewmarkConstants(plan.dt / 2, plan.newmark.beta, plan.newmark.gamma),
                        n_steps=2 * plan.n_steps)
    half = NonlinearStepper(replace(model.system, plan=half_plan))
    fine = st.copy()
    fine.step *= 2
    for _ in range(2):
        half.step(fine, inputs)
    stepper._cut(st, inputs)
    assert st.step == 21 and fine.step == 42
    np.testing.assert_array_equal(st.u, fine.u)
    np.testing.assert_array_equal(outputs(model.system, st).contact_force_N,
                                  outputs(half.system, fine).contact_force_N)
    assert st.counters["substeps"] == 2


def test_a_step_that_never_converges_is_cut_to_a_sixteenth_then_refused() -> None:
    """With one Newton iteration allowed and a tolerance no first iterate meets, every sub-step fails too:
    the step is cut down to dt / 16 and then refused with the error, and the state is left as it was."""
    model = build_model(load_scenario(bundled_scenario("en50318_2002"),
                                      SHORT + ["solver.mode=nonlinear", "solver.max_newton_iterations=1",
                                               "solver.newton_tolerance_m=1e-20"]))
    stepper = NonlinearStepper(model.system)
    st = stepper.initial_state()
    before = st.copy()
    # the message says the step was cut (it spoke of 'step 1, dt = 6.25e-05 s' as if the run's step were that)
    with pytest.raises(NewtonConvergenceError, match=r"at sub-step 1 \(the run's step of 0\.001 s cut to 6\.25e-05 "
                                                     r"s, the shortest sub-step dt/16\) \(t = 0\.000063 s, "
                                                     r"dt = 6\.25e-05 s\)"):
        stepper.step(st, [PantographInputs()])
    assert st.step == 0
    np.testing.assert_array_equal(st.u, before.u)


def test_a_sub_step_that_fails_otherwise_leaves_the_state_at_the_step_before(monkeypatch) -> None:
    """A cut step whose second half raises another StepError (here: no wire over the panhead) puts the state
    back on the step's grid as it was before the step, and the error reaches the caller (an FMU discards the
    step and keeps its state)."""
    from catsim_core.solver.errors import ContactSearchError, StepError

    model = build_model(load_scenario(bundled_scenario("en50318_2002"), SHORT + ["solver.mode=nonlinear"]))
    stepper = NonlinearStepper(model.system)
    inputs = [PantographInputs()]
    st = stepper.initial_state()
    for _ in range(20):
        stepper.step(st, inputs)
    before = st.copy()

    def not_converging(*_args, **_kwargs):
        raise NewtonConvergenceError("forced")

    monkeypatch.setattr(stepper, "_newton", not_converging)
    stepper.step(st.copy(), inputs)  # a cut that succeeds builds the half-step stepper
    half = stepper._half
    assert half is not None
    calls = {"n": 0}
    problem = half.frozen.problem

    def second_half_fails(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise ContactSearchError("forced: no wire over the panhead in the second half")
        return problem(*args, **kwargs)

    monkeypatch.setattr(half.frozen, "problem", second_half_fails)
    with pytest.raises(StepError, match="second half"):
        stepper.step(st, inputs)
    assert st.step == before.step == 20
    np.testing.assert_array_equal(st.u, before.u)
    assert all(np.array_equal(a, b) for a, b in zip(st.q, before.q))


def test_pairs_that_keep_flipping_beside_a_touching_one_are_not_settled() -> None:
    """The active-set laws: three pairs whose states the touching branch cannot settle (the 45,088th problem of
    a random search, seed 0; none occurred in the shipped runs) are reported NOT_SETTLED, not SETTLED with a
    pair left off its law (it was: penetrating and approaching at 0.83 m/s with zero force)."""
    from catsim_core.solver import active_set

    rng = np.random.default_rng(0)
    for _trial in range(45088):
        n_c = rng.integers(2, 4)
        a = rng.normal(size=(n_c, n_c)) * 1e-3
        h = a @ a.T + np.diag(rng.uniform(1e-6, 1e-4, n_c))
        delta_star = rng.normal(size=n_c) * 1e-3
        rate_const = rng.normal(size=n_c) * 0.5
        in_c = rng.random(n_c) < 0.5
        pen = in_c & (rng.random(n_c) < 0.5)
    none = np.zeros(0)
    out = active_set.solve_laws(h, delta_star, rate_const, np.full(n_c, 5e4), np.full(n_c, 100.0), 1e-3, none, none,
                                none, none, in_c, pen, np.zeros(0, bool), False)
    assert n_c == 3 and out[-1] == active_set.NOT_SETTLED
