"""The one loop that drives a run: :func:`advance`, used by :func:`catsim_core.simulation.simulate` and the FMU.

A stepper (:class:`~catsim_core.solver.linearized.LinearizedStepper` or
:class:`~catsim_core.solver.nonlinear.NonlinearStepper`, chosen by :func:`make_stepper` from the system's
``options.mode``) advances a :class:`~catsim_core.solver.state.State` in place by one step of the system's
fixed ``dt``; time is ``t = n dt``, never accumulated. Every :data:`DIVERGENCE_CHECK_STEPS` steps the loop
checks the line's displacement against :data:`DIVERGED_DISPLACEMENT`: a solution that grows without bound
stays finite for many steps, and would otherwise surface only where it reaches the contact, as a misleading
fault (a dewirement, with the wire "beside" a panhead it is far below).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from catsim_core.solver.blas import OneBlasThread
from catsim_core.solver.errors import StepError
from catsim_core.solver.kernels import LineKernels
from catsim_core.solver.outputs import panhead_heights_m
from catsim_core.solver.state import PantographInputs, State
from catsim_core.solver.system import LineSystem, System

InputsSource = Callable[[int], Sequence[PantographInputs]] | Sequence[PantographInputs]
"""The inputs of the step to ``t = n dt``: a callable of ``n``, or one list for every step."""

DIVERGENCE_CHECK_STEPS = 100
"""Every how many steps :func:`advance` looks for a diverged solution (a maximum over the line's DOFs, 15 us
on the EN 50318 line's 29,336, measured with timeit: 0.15 us a step)."""

DIVERGED_DISPLACEMENT = 1.0
"""A dynamic displacement (m) or rotation (rad) of any line DOF from the static state beyond which the run has
diverged: a passage moves the wires by centimetres and turns them by milliradians, and the linearized
operators hold for small motions only. (Measured: an unstable member, a compressed dropper buckling in the
linearized line, grew to 4.6e7 before the contact noticed.)"""


class Stepper(Protocol):
    """What :func:`advance` needs of a time stepper (linearized and nonlinear)."""

    system: System
    kernels: LineKernels
    blas: OneBlasThread

    def initial_state(self, inputs: list[PantographInputs] | None = None) -> State: ...

    def step(self, state: State, inputs: list[PantographInputs]) -> State: ...


def make_stepper(system: System) -> Stepper:
    """The stepper of the system's ``options.mode``; its kernels are resolved here."""
    if system.options.mode == "nonlinear":
        from catsim_core.solver.nonlinear import NonlinearStepper

        return NonlinearStepper(system)
    from catsim_core.solver.linearized import LinearizedStepper

    return LinearizedStepper(system)


def advance(stepper: Stepper, state: State, inputs: InputsSource, until_step: int, *,
            after_step: Callable[[State], None] | None = None) -> State:
    """Step ``state`` in place until ``state.step == until_step`` and return it.

    Parameters
    ----------
    stepper : Stepper
    state : State
        At a step before ``until_step`` (or at it: then nothing is done).
    inputs : callable(n) -> list of PantographInputs, or a list of PantographInputs
        The inputs of the step to ``t = n dt`` (a list: the same inputs for every step, as an FMU holds its
        inputs over a communication step).
    until_step : int
    after_step : callable(state), optional
        Called after every step (recording, progress).

    Raises
    ------
    StepError
        From the step that could not be solved; ``state`` is left at the step before it.
    """
    fixed = None if callable(inputs) else list(inputs)
    with stepper.blas:
        while state.step < until_step:
            if state.step % DIVERGENCE_CHECK_STEPS == 0:
                # before the step, so that a refused step leaves the state where it was, as every StepError does
                line = stepper.system.line
                unit = (lambda k, line=line: dof_unit(line, k)) if hasattr(line, "dof_component") else None
                check_not_diverged(state, stepper.system.dt, line.describe_dof, unit)
                check_panheads_above_bases(state, stepper.system)
            step_inputs = fixed if fixed is not None else list(inputs(state.step + 1))  # type: ignore[operator]
            stepper.step(state, step_inputs)
            if after_step is not None:
                after_step(state)
    return state


def check_panheads_above_bases(state: State, system: System) -> None:
    """Raise :class:`StepError` if a panhead has come down to its pantograph's base or below.

    A pantograph cannot fold further than onto its base, but the models have no lower stop: pulled down (a
    downward aerodynamic lift beyond the static uplift, a base motion), a panhead that has left the wire falls
    on with nothing to hold it (an FMU run took one below the rail within 3 s, and the wire stayed over the
    strip in plan, so the contact search never lost it). :func:`advance` checks every
    :data:`DIVERGENCE_CHECK_STEPS` steps, with the divergence.
    """
    if not getattr(system, "pantographs", ()):
        return
    for i, (ps, head) in enumerate(zip(system.pantographs, panhead_heights_m(system, state).tolist())):
        base = ps.model.base_height_m
        if not head > base:  # NaN fails too
            raise StepError(f"pantograph {i + 1} at t = {state.step * system.dt:.4f} s: its panhead is at {head:.3f} "
                            f"m, down to its base ({base:.3f} m): pulled down beyond its stroke (a downward "
                            "aerodynamic lift or a base motion larger than the static uplift holds); the "
                            "pantograph models have no lower stop")


def dof_unit(line: LineSystem, k: int) -> str:
    """The unit of the line's reduced DOF ``k``: ``"m"`` for a translation, ``"rad"`` for a rotation."""
    return "m" if int(line.dof_component[k]) < 3 else "rad"


def check_not_diverged(state: State, dt_s: float, describe: Callable[[int], str],
                       unit_of: Callable[[int], str] | None = None) -> None:
    """Raise :class:`StepError` if a line DOF has moved beyond :data:`DIVERGED_DISPLACEMENT` (or is not finite).

    :func:`advance` calls it before the step from every ``DIVERGENCE_CHECK_STEPS``-th step: a diverged state
    refuses the next step and stays as it was (the steps before it were accepted and recorded).

    Parameters
    ----------
    state : State
        At its step ``state.step``.
    dt_s : float
        The step (s), for the time in the message.
    describe : callable(k) -> str
        Reduced DOF ``k`` in words (:meth:`LineSystem.describe_dof`).
    unit_of : callable(k) -> str, optional
        Its unit, ``"m"`` or ``"rad"`` (:func:`dof_unit`); without it the message says "(m or rad)".
    """
    u = state.u
    k = int(np.argmax(np.abs(u)))
    value = float(u[k])
    if not abs(value) <= DIVERGED_DISPLACEMENT:  # NaN fails too
        unit = "(m or rad)" if unit_of is None else unit_of(k)
        raise StepError(f"the run has diverged by t = {state.step * dt_s:.4f} s: {describe(k)} has moved by "
                        f"{value:.3g} {unit} from the static state, beyond the {DIVERGED_DISPLACEMENT:g} m or "
                        "rad of any passage (a numerical divergence, or a load, an uplift, a lift or a base "
                        "motion, that moves the line further than the model of small motions holds)")
