"""FMI machinery shared by catsim's pythonfmu slaves: the slave template, variable specs, the clock, state files.

Written once and packed into every FMU that ``build_fmu.py`` makes (CatenaryPantograph, CarBody,
TunnelAero). It knows nothing of physics: each FMU derives its slave from :class:`CatsimSlave` and supplies
``_initialise`` (build from the parameters, return the internal step), ``_advance`` (run the internal steps up
to an index), ``_save`` / ``_load`` (its state as plain data) and its output getters. The FMUs of one build
carry identical copies, so the first copy a Python host imports serves all of them (pythonfmu imports
resources by module name).

Conventions every slave follows
-------------------------------
- Time has one owner: the internal fixed grid ``t_n = t0 + n dt`` (``dt`` from ``_initialise``, ``t0`` from
  ``fmi2SetupExperiment``), never accumulated. ``fmi2DoStep(t, h)`` runs the internal steps with
  ``t_n <= t + h`` (within ``GRID_TOLERANCE`` steps) using the inputs set before the call (zero-order hold);
  state outputs are those of the last internal step at or before the communication point.
- **No Python exception ever leaves a callback.** pythonfmu 0.7.0 turns one into fmi2Fatal and, in doing so,
  releases the instance's Python objects without forgetting them: any later call on the instance, its
  fmi2FreeInstance included, then works on freed memory and can corrupt the host's heap. So every callback
  catches everything, logs it and answers what pythonfmu lets Python answer: ``fmi2Discard`` from
  ``do_step`` (by returning False), ``fmi2OK`` with a log line of status ``fmi2Error`` elsewhere (pythonfmu
  maps no Python result to fmi2Error). Misuse (calls out of order, a non-positive step, a communication point
  that does not continue the previous step, an input that is not finite or outside its declared range) is
  answered with ``fmi2Discard`` and an error log line; the instance refuses further steps until
  ``fmi2SetFMUstate`` or ``fmi2Reset``. A failed ``fmi2ExitInitializationMode`` returns too (fmi2OK, an
  fmi2Error log line, every later step refused with the reason): raised, it would be fmi2Fatal, and the
  fmi2FreeInstance that follows would release the instance's objects twice. Only ``fmi2Instantiate`` in a
  host without the FMU's requirements raises: then there is no instance to free.
- Log text goes through :func:`escape_log`: pythonfmu hands it to the host as a printf format string.
- States are serialised as a JSON header and raw arrays (:func:`state_to_bytes`), read back without pickle:
  a state file cannot run code in the host.
- The calls a master makes on every communication step (fmi2SetReal, fmi2DoStep, fmi2GetReal,
  fmi2GetBoolean) do no per-variable lookups, no string formatting and no logging unless something is wrong:
  at 1 ms steps their cost adds up to a sizeable part of a fast core step.
"""

from __future__ import annotations

import json
import math
import operator
import struct
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

GRID_TOLERANCE = 1e-6
"""Fraction of an internal step by which ``t + h`` may fall short of a grid point and still reach it (plus the
rounding of ``t + h - t0`` itself, a few units in the last place of ``t``: :meth:`Clock.target_step`)."""

COMM_POINT_TOLERANCE_S = 1e-9
"""Largest mismatch (s) between ``currentCommunicationPoint`` and the end of the previous step, per second of
time up to :data:`COMM_POINT_TOLERANCE_CAP_S` (a master that forms ``t = n h`` differs from the FMU's ``t + h``
by a few units in the last place), and never less than 16 units in the last place of ``t``."""

COMM_POINT_TOLERANCE_CAP_S = 1e-6
"""The relative tolerance's cap (s): at a start time of 1e8 s it would otherwise let a gap of 0.1 s pass as
continuing the previous step."""


def escape_log(text: str) -> str:
    """Log text safe to pass to pythonfmu's FMI 2 logger (every ``%`` doubled)."""
    return str(text).replace("%", "%%")


# ------------------------------------------------------------------------------------------------ variables
@dataclass(frozen=True)
class VarSpec:
    """One FMI variable: name, type, causality, unit and meaning.

    Attributes
    ----------
    name : str
        Structured FMI name, e.g. ``pan1.base.dz``.
    kind : {"Real", "Integer", "Boolean", "String"}
    causality : {"parameter", "input", "output"}
    description : str
        Meaning and unit.
    unit : str
        SI unit of a Real (written as ``unit=`` by the build's post-processing).
    start : float, bool or str
        Start value of parameters and inputs.
    min, max, nominal : float or None
        Declared range (checked at run time for inputs and parameters) and nominal size.
    min_exclusive : bool
        A parameter that must be above ``min``, not at it (a mass, a wavelength that divides): FMI 2 declares
        ``min`` inclusive, so the description says so and the setter refuses ``min`` itself.
    depends_on : tuple of str
        Outputs only: the inputs they depend on directly within a communication step (feedthrough).
    relative : bool
        A Real that is a difference (``relativeQuantity="true"``, e.g. a temperature change).
    """

    name: str
    kind: str
    causality: str
    description: str
    unit: str = ""
    start: float | bool | str | None = None
    min: float | None = None
    max: float | None = None
    nominal: float | None = None
    min_exclusive: bool = False
    depends_on: tuple[str, ...] = ()
    relative: bool = False

    def admits(self, value: float) -> bool:
        """Whether a number is finite and inside the declared range (``min_exclusive`` honoured)."""
        return math.isfinite(value) and (self.min is None or value >= self.min) \
            and not (self.min_exclusive and value == self.min) and (self.max is None or value <= self.max)

    @property
    def attr(self) -> str:
        """Python attribute name holding the value."""
        return "_v_" + self.name.replace(".", "_")

    def range_text(self) -> str:
        """The declared range, e.g. ``[-0.5, 0.5] m``."""
        lo = "-inf" if self.min is None else repr(self.min)
        hi = "inf" if self.max is None else repr(self.max)
        return f"{'(' if self.min_exclusive else '['}{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")


class Phase(Enum):
    """Where an instance is in the FMI 2 co-simulation state machine."""

    INSTANTIATED = "instantiated"
    INITIALISING = "initialisation mode"
    STEPPING = "step mode"
    FAILED = "failed (after a discarded or refused step)"
    TERMINATED = "terminated"


@dataclass
class Clock:
    """Communication time of an instance and the internal grid ``t_n = t0 + n dt``.

    Attributes
    ----------
    start_s : float
        ``t0`` of ``fmi2SetupExperiment``.
    dt_s : float
        Internal step, the model's (set at initialisation).
    comm_time_s : float
        End of the last completed communication step (where the next must start).
    """

    start_s: float
    dt_s: float
    comm_time_s: float

    def check(self, t: float, h: float) -> str | None:
        """Why ``fmi2DoStep(t, h)`` is refused, or None."""
        if not (math.isfinite(t) and math.isfinite(h)):
            return f"fmi2DoStep(currentCommunicationPoint={t!r}, communicationStepSize={h!r}): non-finite time"
        if h <= 0.0:
            return f"fmi2DoStep: communicationStepSize = {h!r} s; it must be positive"
        tolerance = max(min(COMM_POINT_TOLERANCE_S * max(1.0, abs(t)), COMM_POINT_TOLERANCE_CAP_S),
                        16.0 * math.ulp(t))
        if abs(t - self.comm_time_s) > tolerance:
            return (f"fmi2DoStep: currentCommunicationPoint = {t!r} s does not continue the previous step, "
                    f"which ended at {self.comm_time_s!r} s (restore a state with fmi2SetFMUstate to go back)")
        return None

    def target_step(self, t: float, h: float) -> int:
        """Index of the last internal grid point ``t_n <= t + h``."""
        # t + h rounds to the spacing of floats at t: at t = 1e8 s that is 1.5e-8 s, 1.5e-5 of a 1 ms step
        rounding = 4.0 * math.ulp(abs(t) + abs(h)) / self.dt_s
        return math.floor((t + h - self.start_s) / self.dt_s + GRID_TOLERANCE + rounding)

    def time_of(self, n: int) -> float:
        return self.start_s + n * self.dt_s


class StepDiscarded(RuntimeError):
    """Raised by a slave's ``_advance`` when a step cannot be completed; the message is the host's log line.

    ``_advance`` leaves its state at the communication point where the step started.
    """


@dataclass(frozen=True)
class RefusedState:
    """What fmi2DeSerializeFMUstate gives for bytes that are not a state of this FMU; ``why`` says why.

    pythonfmu calls the deserialiser on the class, where no instance can log: the refusal is logged with
    status fmi2Error when the master sets the state, which then leaves the instance as it was.
    """

    why: str


class CatsimSlave(Fmi2Slave):
    """Template of catsim's pythonfmu slaves: the FMI state machine, clock, checks, logging and state files.

    A slave calls :meth:`register_specs` in its ``__init__`` and supplies:

    - ``_initialise() -> float``: build from the parameters at fmi2ExitInitializationMode; returns the
      internal step ``dt`` (s). An exception fails initialisation with its message.
    - ``_advance(n_target)``: run the internal steps up to index ``n_target`` (from ``t0``) with the current
      inputs; raise :class:`StepDiscarded` to discard the step.
    - ``_save() -> dict`` and ``_load(data)``: the slave's own state as plain data (floats, strings, lists,
      tuples, dicts, numpy arrays), for fmi2GetFMUstate / fmi2SetFMUstate; ``_load`` takes what ``_save`` gave.
    - ``DEFAULT_DT_S``: the internal step before initialisation.

    Abstract: pythonfmu picks the class with the longest hierarchy, the FMU's own.

    About 330 lines, longer than the code's 300-line rule for a class: pythonfmu calls every FMI function as a
    method of the slave class (the state machine, the checked value access, the state files' hooks), so they
    are methods here; what is not an FMI entry point (the clock, the checks' tables, the state-file format)
    lives in functions and small classes beside it.
    """

    DEFAULT_DT_S = 1e-3
    STATE_FORMAT = 1
    CHECK_INPUTS_AT_INIT = False
    """Whether fmi2ExitInitializationMode refuses inputs outside their range, as fmi2DoStep does: for a slave
    whose initial state is made from its inputs. Off by default: a master such as libcosim transfers values in
    initialisation mode that are not yet outputs (NaN), which a step overwrites before it uses them."""
    # pythonfmu files each message under its status's category and the others under logAll, and its native
    # library passes those of the categories a master enables: logAll alone shows the information lines only
    # (its own description, "Log all messages.", said otherwise); no categories at all shows every message
    log_categories: ClassVar[dict[str, str]] = {
        "logStatusWarning": "Log messages with fmi2Warning status.",
        "logStatusDiscard": "Log messages with fmi2Discard status.",
        "logStatusError": "Log messages with fmi2Error status.",
        "logStatusFatal": "Log messages with fmi2Fatal status.",
        "logAll": "Log the information messages (fmi2OK status); the others have their status's category "
                  "(enable none to log every message)",
    }

    def __init__(self, **kwargs):
        # cheap and free of side effects: the builder instantiates the class once to read start values
        super().__init__(**kwargs)
        self.phase = Phase.INSTANTIATED
        self.clock = Clock(0.0, self.DEFAULT_DT_S, 0.0)
        self.set_by_master: set[str] = set()  # parameters the master has set (the rest follow the scenario)
        self._model_guid: str | None = None
        self._initialisation_error = ""  # why fmi2ExitInitializationMode failed, repeated by every refused step

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        raise NotImplementedError

    def _advance(self, n_target: int) -> None:
        raise NotImplementedError

    def _save(self) -> dict:
        raise NotImplementedError

    def _load(self, data: dict) -> None:
        raise NotImplementedError

    # ---------------------------------------------------------------------------------------------- variables
    def register_specs(self, specs: tuple[VarSpec, ...], output_getters: dict) -> None:
        """Register ``specs`` and fill the value-reference tables of the per-step calls.

        Parameters and inputs are plain attributes (``spec.attr``) set to their start values; outputs are read
        through ``output_getters[name]`` (callables returning a float or bool), computed on demand so
        feedthrough outputs see the current inputs. pythonfmu's own ``get_real`` / ``set_real`` look every
        reference up in an OrderedDict, check its type and convert through a closure; the methods below use
        per-type dicts and hand anything else to a checked path that logs and never raises.
        """
        self.specs = specs
        self._real_getters: dict = {}
        self._boolean_getters: dict = {}
        self._string_getters: dict = {}
        self._integer_getters: dict = {}
        self._real_inputs: dict = {}
        self._spec_of: dict = {}
        for s in specs:
            if s.causality == "output":
                var_cls = Boolean if s.kind == "Boolean" else Real
                var = var_cls(s.name, causality=Fmi2Causality.output, description=s.description,
                              getter=output_getters[s.name], initial=Fmi2Initial.calculated,
                              variability=(Fmi2Variability.discrete if s.kind == "Boolean"
                                           else Fmi2Variability.continuous))
            else:
                setattr(self, s.attr, s.start)
                causality = Fmi2Causality.parameter if s.causality == "parameter" else Fmi2Causality.input
                variability = Fmi2Variability.fixed if s.causality == "parameter" else (
                    Fmi2Variability.continuous if s.kind == "Real" else Fmi2Variability.discrete)
                var_cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[s.kind]
                description = s.description + (f" (> {s.min:g})" if s.min_exclusive else "")
                var = var_cls(s.name, causality=causality, variability=variability, description=description,
                              getter=_attr_getter(self, s.attr), setter=_attr_setter(self, s))
            self.register_variable(var)
            self._spec_of[var.value_reference] = s
            if s.kind == "Real" and s.causality == "input":
                self._real_inputs[var.value_reference] = s.attr
            getters = {"Real": self._real_getters, "Integer": self._integer_getters,
                       "Boolean": self._boolean_getters, "String": self._string_getters}[s.kind]
            getters[var.value_reference] = var.getter
        inputs = tuple(s for s in specs if s.causality == "input" and s.kind == "Real")
        self._checked_inputs = inputs
        # a tuple of their values, whatever their number (attrgetter of one name gives the value alone)
        self._read_checked: Callable[[Any], tuple[Any, ...]]
        if len(inputs) == 1:
            only = inputs[0].attr
            self._read_checked = lambda slave: (getattr(slave, only),)
        else:
            self._read_checked = operator.attrgetter(*(s.attr for s in inputs)) if inputs else (lambda _s: ())
        self._input_lo = tuple(-math.inf if s.min is None else s.min for s in inputs)
        self._input_hi = tuple(math.inf if s.max is None else s.max for s in inputs)

    def get_real(self, vrs):
        try:
            getters = self._real_getters
            return [getters[vr]() for vr in vrs]
        except Exception:  # noqa: BLE001 - an unknown reference, or a getter that failed: never raise
            return self._get_checked(vrs, "Real", self._real_getters, math.nan)

    def get_boolean(self, vrs):
        try:
            getters = self._boolean_getters
            return [bool(getters[vr]()) for vr in vrs]
        except Exception:  # noqa: BLE001
            return self._get_checked(vrs, "Boolean", self._boolean_getters, False)

    def get_string(self, vrs):
        try:
            getters = self._string_getters
            return [str(getters[vr]()) for vr in vrs]
        except Exception:  # noqa: BLE001
            return self._get_checked(vrs, "String", self._string_getters, "")

    def get_integer(self, vrs):
        try:
            getters = self._integer_getters
            return [int(getters[vr]()) for vr in vrs]
        except Exception:  # noqa: BLE001
            return self._get_checked(vrs, "Integer", self._integer_getters, 0)

    def set_real(self, vrs, values):
        try:
            attrs = [self._real_inputs[vr] for vr in vrs]
        except KeyError:  # a parameter (checked against the phase), or not a Real input
            self._set_checked(vrs, values, "Real")
            return
        # inputs are plain instance attributes: one update sets them all
        vars(self).update(zip(attrs, values))

    def set_boolean(self, vrs, values):
        self._set_checked(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set_checked(vrs, values, "String")

    def set_integer(self, vrs, values):
        self._set_checked(vrs, values, "Integer")

    def _what_is(self, vr) -> str:
        s = self._spec_of.get(vr)
        return (f"value reference {vr!r} is no variable of this FMU" if s is None
                else f"value reference {vr} is the {s.kind} {s.causality} {s.name!r}")

    def _get_checked(self, vrs, kind: str, getters: dict, missing):
        out = []
        for vr in vrs:
            getter = getters.get(vr)
            if getter is None:
                self.log_error(f"fmi2Get{kind}: {self._what_is(vr)}, not a {kind} variable; {missing!r} returned")
                out.append(missing)
                continue
            try:
                out.append(getter())
            except Exception as err:  # noqa: BLE001
                self.log_error(f"fmi2Get{kind}: {self._spec_of[vr].name}: {type(err).__name__}: {err}")
                out.append(missing)
        return out

    def _set_checked(self, vrs, values, kind: str) -> None:
        for vr, value in zip(vrs, values):
            s = self._spec_of.get(vr)
            if s is None or s.kind != kind or s.causality == "output":
                why = ("an output cannot be set" if s is not None and s.causality == "output"
                       else f"not a {kind} variable")
                self.log_error(f"fmi2Set{kind}: {self._what_is(vr)}: {why}; the value {value!r} is ignored")
                continue
            if value is None:  # a NULL fmi2String: it became the text 'None' (a scenario file 'None')
                self.log_error(f"fmi2Set{kind}: {s.name} = NULL: an FMI 2.0 string is never NULL (give \"\" for "
                               "none); ignored")
                continue
            try:
                self.vars[vr].setter(value)
            except Exception as err:  # noqa: BLE001
                self.log_error(f"fmi2Set{kind}: {s.name} = {value!r}: {type(err).__name__}: {err}")

    # ---------------------------------------------------------------------------------------------- logging
    def log_error(self, msg: str) -> None:
        self.log(escape_log(msg), Fmi2Status.error)

    def log_discard(self, msg: str) -> None:
        self.log(escape_log(msg), Fmi2Status.discard)

    def log_info(self, msg: str) -> None:
        self.log(escape_log(msg), Fmi2Status.ok)

    def log_warning(self, msg: str) -> None:
        self.log(escape_log(msg), Fmi2Status.warning)

    # ---------------------------------------------------------------------------------------------- FMI calls
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if self.phase != Phase.INSTANTIATED:
                self.log_error(f"fmi2SetupExperiment called in {self.phase.value}; ignored")
                return
            t0 = float(start_time)
            if not math.isfinite(t0):
                self.log_error(f"fmi2SetupExperiment: startTime = {t0!r} is not finite; 0 s is used")
                t0 = 0.0
            self.clock = Clock(t0, self.clock.dt_s, t0)
        except Exception as err:  # noqa: BLE001
            self.log_error(f"fmi2SetupExperiment failed: {type(err).__name__}: {err}")

    def enter_initialization_mode(self):
        if self.phase != Phase.INSTANTIATED:
            self.log_error(f"fmi2EnterInitializationMode called in {self.phase.value}; ignored")
            return
        self.phase = Phase.INITIALISING

    def exit_initialization_mode(self):
        if self.phase != Phase.INITIALISING:
            self.log_error(f"fmi2ExitInitializationMode called in {self.phase.value}; ignored")
            return
        try:
            # the inputs a master set during initialisation make the initial state (the base's pose, the lift):
            # refused as a step's are, before it is built (a lift of 1e6 N went into the outputs unchecked)
            why = self._inputs_refusal("fmi2ExitInitializationMode") if self.CHECK_INPUTS_AT_INIT else None
            if why is not None:
                raise ValueError(why)
            dt = float(self._initialise())
        except Exception as err:  # noqa: BLE001 - reported to the host, never raised (see the module docstring)
            # An exception would be fmi2Fatal, and pythonfmu's fmi2FreeInstance of the failed instance then
            # releases its Python objects a second time (a segmentation fault in the host's garbage collector,
            # seen with PYTHONMALLOC=debug). So the call returns (fmi2OK, the only other answer pythonfmu has),
            # the log says why with status fmi2Error, and every fmi2DoStep is refused with the same reason.
            self.phase = Phase.FAILED
            self._initialisation_error = (f"initialisation failed: {err}" if isinstance(err, ValueError)
                                          else f"initialisation failed: {type(err).__name__}: {err}")
            self.log_error(self._initialisation_error)
            return
        self.clock = Clock(self.clock.start_s, dt, self.clock.comm_time_s)
        self.phase = Phase.STEPPING

    def do_step(self, current_time, step_size):
        try:
            t, h = float(current_time), float(step_size)
            why = self._refusal(t, h)
            if why is not None:
                if self.phase == Phase.STEPPING:  # before initialisation nothing is spoilt
                    self.phase = Phase.FAILED
                self.log_error(why)
                return False
            self._advance(self.clock.target_step(t, h))
            self.clock.comm_time_s = t + h
            return True
        except StepDiscarded as err:
            self.phase = Phase.FAILED
            self.log_discard(str(err))
            return False
        except Exception as err:  # noqa: BLE001
            self.phase = Phase.FAILED
            self.log_error(f"fmi2DoStep({current_time}, {step_size}) failed: {type(err).__name__}: {err}")
            return False

    def _refusal(self, t: float, h: float) -> str | None:
        """Why ``fmi2DoStep(t, h)`` is refused (phase, time, inputs), or None."""
        if self.phase != Phase.STEPPING:
            if self.phase in (Phase.INSTANTIATED, Phase.INITIALISING):
                return f"fmi2DoStep called in {self.phase.value}; call fmi2ExitInitializationMode first"
            if self._initialisation_error:
                return f"fmi2DoStep refused: {self._initialisation_error}"
            return f"fmi2DoStep called in {self.phase.value}; refused"
        why = self.clock.check(t, h)
        if why is not None:
            return why
        return self._inputs_refusal(f"fmi2DoStep({t}, {h})")

    def _inputs_refusal(self, call: str) -> str | None:
        """Why the Real inputs refuse ``call`` (one not finite, or outside its declared range), or None."""
        values = self._read_checked(self)
        # one pass: NaN fails both comparisons, so this also refuses non-finite inputs
        if all(map(operator.le, self._input_lo, values)) and all(map(operator.le, values, self._input_hi)):
            return None
        for s, v in zip(self._checked_inputs, values):
            if not math.isfinite(v):
                return f"input {s.name} = {v!r} is not finite; {call} refused"
            if not (s.min is None or v >= s.min) or not (s.max is None or v <= s.max):
                return f"input {s.name} = {_with_unit(v, s.unit)} is outside its range {s.range_text()}; {call} refused"
        return None

    def terminate(self):
        self.phase = Phase.TERMINATED

    # ---------------------------------------------------------------------------------------------- state
    def _get_fmu_state(self):
        try:
            return {"format": self.STATE_FORMAT, "slave": type(self).__name__, "guid": self.model_guid(),
                    "phase": self.phase.name, "clock": [self.clock.start_s, self.clock.dt_s,
                                                        self.clock.comm_time_s],
                    "set_by_master": sorted(self.set_by_master),
                    "values": {s.name: getattr(self, s.attr) for s in self.specs if s.causality != "output"},
                    "model": self._save()}
        except Exception as err:  # noqa: BLE001
            self.log_error(f"fmi2GetFMUstate failed: {type(err).__name__}: {err}")
            return RefusedState(f"fmi2GetFMUstate had failed: {type(err).__name__}: {err}")

    def _set_fmu_state(self, state):
        why = self._state_refusal(state)
        if why is not None:
            self.log_error(f"fmi2SetFMUstate: {why}; the instance is left as it was")
            return
        # all or nothing: the parameters, the model built for them and the state are applied one after the
        # other, and any of them may refuse the state (a scenario file gone since, an array of another
        # size, an index outside the model); the instance then gets back every attribute it had. The steps
        # rebind attributes and change no object in place, so a shallow copy of them is the whole instance.
        before = dict(vars(self))
        try:
            self._apply_state(state)
        except Exception as err:  # noqa: BLE001
            vars(self).clear()
            vars(self).update(before)
            self.log_error(f"fmi2SetFMUstate refused: {type(err).__name__}: {err}; the instance is left as it was")

    def _apply_state(self, state) -> None:
        """The steps of :meth:`_set_fmu_state` for a state of this FMU; raises where the state does not fit."""
        values = state["values"]
        for s in self.specs:
            if s.causality != "output" and s.name in values:
                setattr(self, s.attr, _checked_value(s, values[s.name]))
        self.set_by_master = set(state["set_by_master"])
        clock = [float(x) for x in state["clock"]]
        if len(clock) != 3 or not all(map(math.isfinite, clock)) or clock[1] <= 0.0:
            raise ValueError(f"saved clock {state['clock']!r}: three finite times (s) with a positive step needed")
        self._load(state["model"])
        self.clock = Clock(*clock)
        self.phase = Phase[state["phase"]]

    def _state_refusal(self, state) -> str | None:
        if isinstance(state, RefusedState):
            return state.why
        if not isinstance(state, dict) or state.get("format") != self.STATE_FORMAT:
            return "not a catsim FMU state"
        if state.get("slave") != type(self).__name__:
            return f"a state of {state.get('slave')!r}, not of {type(self).__name__}"
        if state.get("guid") != self.model_guid():
            return f"a state of the FMU with GUID {state.get('guid')!r}, not of this one ({self.model_guid()!r})"
        return None

    def model_guid(self) -> str:
        """The GUID of this FMU's modelDescription.xml (read once; empty where it cannot be read)."""
        if self._model_guid is None:
            self._model_guid = ""
            try:
                text = (Path(self.resources).parent / "modelDescription.xml").read_text(encoding="utf-8")
                start = text.index('guid="') + 6
                self._model_guid = text[start:text.index('"', start)]
            except (OSError, ValueError, TypeError):
                pass
        return self._model_guid

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        try:
            return state_to_bytes(state)
        except Exception:  # noqa: BLE001 - pythonfmu calls this on the class: nothing to log to
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data) -> dict | RefusedState:
        try:
            return state_from_bytes(bytes(data))
        except StateFileError as err:
            return RefusedState(str(err))
        except Exception as err:  # noqa: BLE001
            return RefusedState(f"unreadable state: {type(err).__name__}: {err}")


def _checked_value(spec: VarSpec, value):
    """A saved parameter's or input's ``value`` if it is of the variable's kind (a state file is data from
    outside); ValueError naming the variable otherwise."""
    kinds = {"Real": (int, float), "Integer": (int,), "Boolean": (bool,), "String": (str,)}[spec.kind]
    if not isinstance(value, kinds) or (spec.kind in ("Real", "Integer") and isinstance(value, bool)):
        raise ValueError(f"saved {spec.name} = {value!r}: a {spec.kind} value is needed")
    # a parameter passes the setter's range check on the way in; a state file must pass it too (a CarBody
    # wavelength of 0 from a state would divide by zero at the next step)
    if spec.causality == "parameter" and spec.kind in ("Real", "Integer") and not spec.admits(float(value)):
        raise ValueError(f"saved {spec.name} = {_with_unit(value, spec.unit)} is outside its range {spec.range_text()}")
    return float(value) if spec.kind == "Real" else value


def _attr_getter(slave, attr: str):
    return lambda: getattr(slave, attr)


def _attr_setter(slave: CatsimSlave, spec: VarSpec):
    def setter(value):
        # a fixed parameter may be set only before initialisation ends (FMI 2.0, section 2.2.7)
        if spec.causality == "parameter" and slave.phase not in (Phase.INSTANTIATED, Phase.INITIALISING):
            slave.log_error(f"parameter {spec.name} is fixed: it can only be set before "
                            f"fmi2ExitInitializationMode; the new value {value!r} is ignored")
            return
        if spec.causality == "parameter" and spec.kind in ("Real", "Integer"):
            value = float(value) if spec.kind == "Real" else int(value)
            if not spec.admits(value):
                slave.log_error(f"parameter {spec.name} = {_with_unit(value, spec.unit)} is outside its range "
                                f"{spec.range_text()}; the value is ignored (it stays {getattr(slave, spec.attr)!r})")
                return
        setattr(slave, spec.attr, value)
        if spec.causality == "parameter":
            slave.set_by_master.add(spec.name)
    return setter


# ------------------------------------------------------------------------------------------------ state files
STATE_MAGIC = b"catsim FMU state\n"
MAX_HEADER_BYTES = 1 << 24
MAX_STATE_BYTES = 1 << 32
_DTYPES = frozenset({"<f8", "<i8", "|b1", "<f4", "<i4"})


class StateFileError(ValueError):
    """Bytes that fmi2DeSerializeFMUstate refuses."""


def state_to_bytes(state) -> bytes:
    """fmi2SerializeFMUstate: ``state`` (plain data and numpy arrays) as a JSON header plus raw arrays.

    Layout: :data:`STATE_MAGIC`, the header's length (8 bytes, little endian), the header (UTF-8 JSON: the
    data with each array replaced by ``{"a": k}``, tuples by ``{"t": [...]}``, dicts by ``{"m": {...}}`` or,
    with keys other than strings, ``{"k": [[key, value], ...]}``; and the list of arrays as ``[dtype, shape,
    offset]``), then the arrays' bytes. Deterministic: the same state gives the same bytes (pythonfmu asks for
    the size and the bytes in two calls).
    """
    arrays: list[np.ndarray] = []
    tree = _encode(state, arrays)
    table, offset, blobs = [], 0, []
    for a in arrays:
        a = np.ascontiguousarray(a)
        dtype = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
        a = a.astype(dtype, copy=False)
        table.append([a.dtype.str, list(a.shape), offset])
        blob = a.tobytes()
        blobs.append(blob)
        offset += len(blob)
    header = json.dumps({"tree": tree, "arrays": table, "data_bytes": offset}, separators=(",", ":"),
                        sort_keys=True).encode("utf-8")
    return b"".join([STATE_MAGIC, struct.pack("<Q", len(header)), header, *blobs])


def state_from_bytes(data: bytes):
    """fmi2DeSerializeFMUstate: the inverse of :func:`state_to_bytes`; nothing in the bytes is executed.

    Raises
    ------
    StateFileError
        Bytes that are not such a state (magic, sizes, array table), with what is wrong.
    """
    if not data.startswith(STATE_MAGIC):
        raise StateFileError("not a catsim FMU state (the bytes do not start with the catsim state mark)")
    at = len(STATE_MAGIC)
    if len(data) < at + 8:
        raise StateFileError(f"truncated catsim FMU state ({len(data)} bytes)")
    (n_header,) = struct.unpack("<Q", data[at:at + 8])
    at += 8
    if n_header > MAX_HEADER_BYTES or at + n_header > len(data):
        raise StateFileError(f"catsim FMU state with a header of {n_header} bytes in {len(data)} bytes")
    try:
        header = json.loads(data[at:at + n_header].decode("utf-8"))
        table, n_data = header["arrays"], int(header["data_bytes"])
    except (ValueError, KeyError, TypeError) as err:
        raise StateFileError(f"catsim FMU state with an unreadable header: {err}") from None
    body = at + n_header
    if n_data > MAX_STATE_BYTES or body + n_data != len(data):
        raise StateFileError(f"catsim FMU state of {len(data)} bytes; its header announces "
                             f"{body + n_data}")
    arrays = []
    for entry in table:
        try:
            dtype, shape, offset = str(entry[0]), tuple(int(n) for n in entry[1]), int(entry[2])
        except (TypeError, ValueError, IndexError):
            raise StateFileError(f"catsim FMU state with a bad array entry {entry!r}") from None
        if dtype not in _DTYPES or any(n < 0 for n in shape):
            raise StateFileError(f"catsim FMU state with an array of type {dtype} and shape {shape}")
        count = math.prod(shape)
        if offset < 0 or offset + count * np.dtype(dtype).itemsize > n_data:
            raise StateFileError("catsim FMU state with an array beyond its data")
        arrays.append(np.frombuffer(data, dtype=dtype, count=count, offset=body + offset).reshape(shape).copy())
    return _decode(header["tree"], arrays)


def _encode(x, arrays: list):
    if isinstance(x, np.ndarray):
        arrays.append(x)
        return {"a": len(arrays) - 1}
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, tuple):
        return {"t": [_encode(v, arrays) for v in x]}
    if isinstance(x, list):
        return [_encode(v, arrays) for v in x]
    if isinstance(x, dict):
        if all(isinstance(k, str) for k in x):
            return {"m": {k: _encode(v, arrays) for k, v in x.items()}}
        return {"k": [[_encode(k, arrays), _encode(v, arrays)] for k, v in x.items()]}
    if x is None or isinstance(x, bool | int | float | str):
        return x
    raise TypeError(f"an FMU state holds plain data and arrays only, not {type(x).__name__}")


def _decode(x, arrays: list):
    if isinstance(x, list):
        return [_decode(v, arrays) for v in x]
    if isinstance(x, dict):
        if len(x) != 1:
            raise StateFileError("catsim FMU state with an unknown entry in its header")
        (tag, value), = x.items()
        try:
            if tag == "a":
                return arrays[int(value)]
            if tag == "t":
                return tuple(_decode(v, arrays) for v in value)
            if tag == "m":
                return {str(k): _decode(v, arrays) for k, v in value.items()}
            if tag == "k":
                return {_decode(k, arrays): _decode(v, arrays) for k, v in value}
        except (IndexError, TypeError, ValueError, AttributeError):
            raise StateFileError(f"catsim FMU state with a bad {tag!r} entry") from None
        raise StateFileError(f"catsim FMU state with an unknown entry {tag!r} in its header")
    return x


def _with_unit(value, unit: str) -> str:
    """``value`` as Python writes it, and its unit after one space if it has one (no double space without)."""
    return f"{value!r} {unit}" if unit else repr(value)
