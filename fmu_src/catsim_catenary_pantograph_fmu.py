"""CatenaryPantograph: catsim's overhead contact line and pantographs as an FMI 2.0 co-simulation slave.

A thin facade over catsim_core (see fmu_src/README.md for the variables): it copies the inputs into
:class:`~catsim_core.solver.linearized.PantographInputs`, advances the core's stepper on the model's own grid
and copies the outputs out. It owns no physics; the FMI machinery (state machine, clock, checks, logging,
state files) is :class:`catsim_fmi_common.CatsimSlave`'s.

The variable list depends on the scenario the FMU was built from: ``build_fmu.py --scenario FILE`` writes a
:class:`Layout` (pantographs, OCL names, the scenario's parameter values) and the scenario itself into the
FMU's resources, and :func:`variables` turns the layout into the variables, pantograph 1's first, in the order
of earlier single-pantograph builds, so their value references do not change.

The entry module has a name no other FMU uses, because pythonfmu imports it by name into the host's
interpreter.
"""

from __future__ import annotations

from catsim_pythonfmu_defects import balance_pythonfmu_import, release_pythonfmu_at_exit

release_pythonfmu_at_exit()  # first: an instantiation the host check refuses leaves pythonfmu's state too;
# pythonfmu runs this source again at every fmi2Instantiate, so it is registered (last) each time

from catsim_fmu_requirements import check_host

check_host("CatenaryPantograph")  # before any third-party import: a host without numpy gets the message

import importlib
import json
import math
import re
import sys
import warnings
from dataclasses import dataclass, fields
from operator import attrgetter
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from catsim_fmi_common import CatsimSlave, StepDiscarded, VarSpec

balance_pythonfmu_import(globals(), locals())

LAYOUT_FILE = "catsim_fmu_layout.json"
"""Name of the layout in the FMU's resources folder."""

DEFAULT_SCENARIO_FILE = "catsim_default_scenario.toml"
"""Name of the build-time scenario in the FMU's resources folder (used when ``scenario`` is empty)."""

LAYOUT_FORMAT = 2

# Declared ranges of the inputs: the motion of a car-body roof relative to its nominal path and the lift on a
# pantograph frame stay far inside them; a value outside is a master's error (a unit, a sign, an absolute
# position given as a displacement), refused with a message rather than simulated.
BASE_SHIFT_M = 1.0
BASE_SPEED_M_S = 10.0
BASE_ANGLE_RAD = 0.35
LIFT_LIMIT_N = 1000.0


def line_identifier(name: str) -> str:
    """The FMI name part standing for the OCL ``name``: runs of other characters than letters, digits and
    ``_`` become one ``_`` (``"EN 50318:2002 reference catenary"`` -> ``EN_50318_2002_reference_catenary``),
    so the structured name needs no quotes; ``line`` for a name of none of them, ``ocl_`` before a digit.

    The rule of ``catsim_core.scenario.LineParams.key`` (the core's result names), written out here because
    this module imports catsim_core only once it knows which copy (``import_core_from``);
    ``tests/test_fmu_catenary.py`` checks that the two agree."""
    ident = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or "line"
    return "ocl_" + ident if ident[0].isdigit() else ident


@dataclass(frozen=True)
class Layout:
    """What the variable list of a build depends on: the scenario's pantographs, OCLs and parameter values.

    Attributes
    ----------
    pantographs : tuple of str
        Name of each pantograph, in scenario order (FMI prefixes ``pan1``, ``pan2``, ...).
    lines : tuple of str
        Name of each OCL, in the order of ``model.line_names``.
    source : str
        File name of the scenario the FMU was built from (information only).
    parameter_starts : tuple of (str, float)
        Start value of each Real parameter: the build scenario's value (train speed in m/s, temperature
        change, cross wind, pantograph 1's static uplift), so the FMU starts with the scenario it was built
        from.
    """

    pantographs: tuple[str, ...]
    lines: tuple[str, ...]
    source: str = ""
    parameter_starts: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not self.pantographs:
            raise ValueError("an FMU layout needs at least one pantograph")
        idents = [line_identifier(n) for n in self.lines]
        for k, ident in enumerate(idents):
            if ident in idents[:k]:
                other = self.lines[idents.index(ident)]
                raise ValueError(f"OCL names {other!r} and {self.lines[k]!r} both give the FMI name part "
                                 f"{ident!r}; rename one of them")

    @property
    def line_identifiers(self) -> tuple[str, ...]:
        return tuple(line_identifier(n) for n in self.lines)

    @classmethod
    def of_model(cls, scenario, model, source: str = "") -> Layout:
        """The layout of a built catsim model (``catsim_core.model.build_model``)."""
        # the OCLs' own names (model.line_names holds their result-name keys, which lose characters)
        return cls(model.pantograph_names, model.line_titles, source, tuple(scenario_parameters(scenario).items()))

    def to_json(self) -> str:
        return json.dumps({"format": LAYOUT_FORMAT, "pantographs": list(self.pantographs),
                           "lines": list(self.lines), "line_identifiers": list(self.line_identifiers),
                           "source": self.source, "default_scenario": DEFAULT_SCENARIO_FILE,
                           "parameter_starts": dict(self.parameter_starts)},
                          indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Layout:
        data = json.loads(text)
        if data.get("format") != LAYOUT_FORMAT:
            raise ValueError(f"FMU layout format {data.get('format')!r}; this code reads {LAYOUT_FORMAT}")
        starts = data["parameter_starts"]
        return cls(tuple(data["pantographs"]), tuple(data["lines"]), data.get("source", ""),
                   tuple((name, float(starts[name])) for name in sorted(starts)))

    def mismatch(self, other: Layout) -> str | None:
        """What ``other`` (a scenario given at run time) has differently, or None when it fits."""
        why = []
        if len(other.pantographs) != len(self.pantographs):
            why.append(f"{_count(len(other.pantographs), 'pantograph')} instead of "
                       f"{len(self.pantographs)}")
        if other.lines != self.lines:
            why.append(f"OCLs {_names(other.lines)} instead of {_names(self.lines)}")
        return None if not why else "; ".join(why)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _names(names: tuple[str, ...]) -> str:
    return "(" + ", ".join(repr(n) for n in names) + ")"


def scenario_parameters(scenario) -> dict[str, float]:
    """The values of a loaded scenario that the FMU's Real and Integer parameters stand for (their start values)."""
    return {"train_speed": scenario.operation.speed_m_s,
            "temperature_change": scenario.environment.temperature_change_K,
            "cross_wind_speed": scenario.environment.cross_wind_speed_m_s,
            "static_uplift": scenario.pantographs[0].static_uplift_N,
            "solver_threads": scenario.solver.threads}


def parameter_specs(starts: dict[str, float]) -> tuple[VarSpec, ...]:
    """The parameters, with start values ``starts`` (:func:`scenario_parameters` of the build scenario)."""
    return (
        VarSpec("scenario", "String", "parameter",
                "path of a catsim scenario TOML file; empty: the scenario the FMU was built from (bundled in "
                "its resources); another file must have the same pantograph count and OCL names; the Real and Integer "
                "parameters a master does not set take that file's values", start=""),
        VarSpec("train_speed", "Real", "parameter",
                "train speed (m/s); start: the build scenario's; 0: a standing train (static contact)",
                unit="m/s", start=starts["train_speed"], min=0.0, max=600.0 / 3.6, nominal=83.0),
        VarSpec("temperature_change", "Real", "parameter",
                "wire temperature change from the installation temperature (K); start: the build scenario's",
                unit="K", start=starts["temperature_change"], min=-80.0, max=80.0, relative=True),
        VarSpec("cross_wind_speed", "Real", "parameter",
                "lateral wind speed (m/s, towards +Y); start: the build scenario's", unit="m/s",
                start=starts["cross_wind_speed"], min=0.0, max=60.0),
        VarSpec("static_uplift", "Real", "parameter",
                "static uplift force of pantograph 1 (N); start: the build scenario's", unit="N",
                start=starts["static_uplift"], min=0.0, max=1000.0, nominal=120.0),
    )


def solver_specs(starts: dict[str, float]) -> tuple[VarSpec, ...]:
    """The solver's parameters: last of all variables, so that the others keep their value references."""
    return (
        VarSpec("solver_threads", "Integer", "parameter",
                "threads of the line's banded solve (solver.threads): 1, or 2 to run the two halves of the "
                "two-sided factor on two cores (faster on a quiet machine only); start: the build scenario's",
                start=int(starts["solver_threads"]), min=1, max=2),
    )


OVERRIDE_OF = {"train_speed": "operation.speed_km_h", "temperature_change": "environment.temperature_change_K",
               "cross_wind_speed": "environment.cross_wind_speed_m_s",
               "static_uplift": "pantographs[0].static_uplift_N", "solver_threads": "solver.threads"}
"""The scenario key each Real or Integer parameter replaces (``load_scenario`` override)."""


def _load_with_parameters(load_scenario, path, chosen: dict[str, float]):
    """``load_scenario(path)`` with the parameters the master set (``chosen``, by FMI name); a value the loader
    refuses is named as the master set it (``train_speed = 138.9 m/s``), not as the scenario key it replaces
    in a file the master never wrote (the FMU's packed scenario)."""
    from catsim_core.params import ParameterError

    try:
        return load_scenario(path, values=scenario_values(chosen))
    except ParameterError as err:
        by_key = {OVERRIDE_OF[name]: name for name in chosen}
        name = by_key.get(err.key)
        if name is None:
            raise
        unit = {"train_speed": " m/s", "temperature_change": " K", "cross_wind_speed": " m/s",
                "static_uplift": " N"}.get(name, "")
        reason = str(err).split(" [in ")[0]
        raise ParameterError(f"parameter {name} = {chosen[name]:g}{unit} (it sets the scenario's {err.key}): "
                             f"{reason}", key=name, value=chosen[name]) from None


def scenario_values(values: dict[str, float]) -> dict[str, float]:
    """The scenario values (``load_scenario(..., values=...)``) that the parameter ``values`` (by FMI name) stand
    for, in the scenario's units (the train speed in km/h).

    A direct catsim_core run of the same case loads the scenario with these values.
    """
    return {OVERRIDE_OF[name]: int(value) if name == "solver_threads"
            else float(value) * (3.6 if name == "train_speed" else 1.0) for name, value in values.items()}


# input name suffix -> PantographInputs field
_INPUT_FIELDS = {
    "base.dx": "base_dx_m", "base.dy": "base_dy_m", "base.dz": "base_dz_m", "base.vz": "base_vz_m_s",
    "base.roll": "base_roll_rad", "base.pitch": "base_pitch_rad", "base.yaw": "base_yaw_rad",
    "aero_lift": "lift_N",
}


def _pantograph_inputs(p: str) -> tuple[VarSpec, ...]:
    """Inputs of pantograph ``p`` (``"pan1"``, ...), in the order of _INPUT_FIELDS."""
    return (
        VarSpec(f"{p}.base.dx", "Real", "input",
                "running (X) displacement of the pantograph base point from its nominal path (m)", unit="m",
                start=0.0, min=-BASE_SHIFT_M, max=BASE_SHIFT_M),
        VarSpec(f"{p}.base.dy", "Real", "input",
                "lateral (Y) displacement of the pantograph base point from the track centre line (m)",
                unit="m", start=0.0, min=-BASE_SHIFT_M, max=BASE_SHIFT_M),
        VarSpec(f"{p}.base.dz", "Real", "input",
                "vertical (Z) displacement of the pantograph base point from its nominal height (m)", unit="m",
                start=0.0, min=-BASE_SHIFT_M, max=BASE_SHIFT_M),
        VarSpec(f"{p}.base.vz", "Real", "input",
                "vertical velocity of the pantograph base point (m/s); drives the base damper, give d/dt of "
                f"{p}.base.dz", unit="m/s", start=0.0, min=-BASE_SPEED_M_S, max=BASE_SPEED_M_S),
        VarSpec(f"{p}.base.roll", "Real", "input",
                "rotation of the pantograph base about the running axis X (rad)", unit="rad", start=0.0,
                min=-BASE_ANGLE_RAD, max=BASE_ANGLE_RAD),
        VarSpec(f"{p}.base.pitch", "Real", "input",
                "rotation of the pantograph base about the lateral axis Y (rad)", unit="rad", start=0.0,
                min=-BASE_ANGLE_RAD, max=BASE_ANGLE_RAD),
        VarSpec(f"{p}.base.yaw", "Real", "input",
                "rotation of the pantograph base about the vertical axis Z (rad)", unit="rad", start=0.0,
                min=-BASE_ANGLE_RAD, max=BASE_ANGLE_RAD),
        VarSpec(f"{p}.aero_lift", "Real", "input",
                "aerodynamic lift on the pantograph frame (N), added to the static uplift and the scenario's "
                "lift law", unit="N", start=0.0, min=-LIFT_LIMIT_N, max=LIFT_LIMIT_N),
    )


def _recorded(prefix: str, scope: str, quantity: str, description: str, **options: Any) -> VarSpec:
    """A Real output that is one of the core's recorded channels (``catsim_core.history.CHANNELS``): named
    ``prefix`` and the channel's name stem, in the channel's unit."""
    from catsim_core.history import CHANNELS

    (spec,) = [s for s in CHANNELS if (s.scope, s.quantity) == (scope, quantity)]
    return VarSpec(prefix + spec.quantity, "Real", "output", description, unit=spec.unit, **options)


def _pantograph_totals(p: str) -> tuple[VarSpec, ...]:
    """Outputs of pantograph ``p`` summed over (or taken across) all OCLs and panhead parts."""
    return (
        _recorded(f"{p}.", "pantograph", "contact_force", "contact force between wire and collector strip (N)"),
        # the contact law's state (any pair in contact), not the recorded in_contact (a positive force)
        VarSpec(f"{p}.in_contact", "Boolean", "output",
                "true while the collector strip touches the contact wire"),
        _recorded(f"{p}.", "pantograph", "contact_height",
                  "global Z of the contact point (m; its height above rail on a level track at z = 0); NaN "
                  "when no wire crosses the strip"),
        _recorded(f"{p}.", "pantograph", "panhead_height", "height of the collector strip above rail level (m)"),
        _recorded(f"{p}.", "pantograph", "gap",
                  "wire minus strip along the contact normal at the contact point (m), negative: penetration; "
                  "for a level strip this is the gap at the panhead centre"),
        _recorded(f"{p}.", "pantograph", "position",
                  f"position of the pantograph along the line (m): nominal path plus {p}.base.dx",
                  depends_on=(f"{p}.base.dx",)),
        VarSpec(f"{p}.base_force.z", "Real", "output",
                "downward force of the pantograph on the roof at the base point (N)", unit="N",
                depends_on=(f"{p}.base.dz", f"{p}.base.vz", f"{p}.aero_lift")),
    )


def _pantograph_per_line(p: str, layout: Layout) -> tuple[VarSpec, ...]:
    """Per-OCL outputs and the horn flag of pantograph ``p``."""
    out: list[VarSpec] = []
    for name, ident in zip(layout.lines, layout.line_identifiers):
        out.append(_recorded(f"{p}.{ident}.", "pantograph_line", "contact_force",
                             f"contact force between the contact wire of OCL {name!r} and the panhead, strips "
                             "and horns (N)"))
        out.append(_recorded(f"{p}.{ident}.", "pantograph_line", "contact_height",
                             f"global Z of the contact point on OCL {name!r} (m); NaN when that "
                             "OCL's contact wire does not cross the panhead"))
    out.append(VarSpec(f"{p}.horn_contact", "Boolean", "output",
                       "true while a horn of the panhead carries contact force (any OCL)"))
    return tuple(out)


def variables(layout: Layout) -> tuple[VarSpec, ...]:
    """The FMU's variables for ``layout``, in value-reference order.

    The parameters, then pan1's inputs and totals (the variables, order and value references of the
    single-pantograph FMU), then pan1's per-OCL outputs and horn flag, then pan2, pan3, ... each with inputs,
    totals, per-OCL outputs and horn flag, then the solver's parameters. The list depends on nothing but the
    layout.
    """
    specs = parameter_specs(dict(layout.parameter_starts)) + _pantograph_inputs("pan1") + _pantograph_totals("pan1")
    specs += _pantograph_per_line("pan1", layout)
    for k in range(2, len(layout.pantographs) + 1):
        p = f"pan{k}"
        specs += _pantograph_inputs(p) + _pantograph_totals(p) + _pantograph_per_line(p, layout)
    return specs + solver_specs(dict(layout.parameter_starts))


class CatenaryPantograph(CatsimSlave):
    """Overhead contact line with the scenario's pantographs (catsim_core linearized or nonlinear stepper)."""

    # the initial state is made with the base's pose the inputs give (and the static uplift): an input out of
    # its range there fails initialisation with its name, as a step's does (a roll of 1.5 rad failed it as a
    # dewirement, a lift of 1e6 N went into pan1.base_force.z unchecked)
    CHECK_INPUTS_AT_INIT = True

    author = "catsim"
    description = ("catsim: 3D finite-element overhead contact line and pantographs; inputs are the base "
                   "motion and aerodynamic lift of each pantograph, outputs the contact forces and geometry")
    version = "0.1.0"
    license = "MIT"

    def __init__(self, **kwargs):
        # cheap and free of side effects: the builder instantiates the class once to read start values
        super().__init__(**kwargs)
        self._model = None
        self._stepper = None
        self._state = None
        self._outputs = None  # the current state's outputs, computed on the first read after a change
        self._run = self._outputs_of = None  # catsim_core's advance and outputs (after _build)
        self._scenario = None
        self._built_for: tuple | None = None
        self.layout = Layout.from_json((Path(self.resources) / LAYOUT_FILE).read_text(encoding="utf-8"))
        specs = variables(self.layout)
        self._parameter_specs = tuple(s for s in specs if s.causality == "parameter")
        self._input_specs = tuple(s for s in specs if s.causality == "input")
        # per pantograph: {PantographInputs field: slave attribute}
        attr = {s.name: s.attr for s in self._input_specs}
        self._input_attrs = tuple({field: attr[f"pan{i + 1}.{suffix}"] for suffix, field in _INPUT_FIELDS.items()}
                                  for i in range(len(self.layout.pantographs)))
        # filled by _build: per pantograph, a reader of its inputs in PantographInputs' field order, ...
        self._read_inputs: tuple = ()
        self._pantograph_inputs = None  # ... the PantographInputs class
        self._discarding_errors: tuple = ()  # exceptions of the core that discard a step
        self._base_uplift_N: list[float] = []  # static uplift plus the scenario's lift law, per pantograph
        self._start_m: list[float] = []  # each pantograph's position at t0 (m)
        self._speed_m_s = math.nan
        self._end_m = math.inf  # the scenario's operation.end_m: past it, one warning (_warn_past_the_end)
        self._past_the_end = False
        getters = {}
        for i in range(len(self.layout.pantographs)):
            getters.update(self._output_getters(i))
        self.register_specs(specs, getters)

    def _output_getters(self, i: int) -> dict:
        p = f"pan{i + 1}"
        getters = {
            f"{p}.contact_force": self._state_getter("contact_force_N", i),
            f"{p}.in_contact": lambda: bool(self._state is not None and self._current_outputs().in_contact[i]),
            f"{p}.contact_height": self._state_getter("contact_point_m", i, 2),
            f"{p}.panhead_height": self._state_getter("head_height_m", i),
            f"{p}.gap": self._state_getter("gap_m", i),
            f"{p}.position": lambda: self._position(i),
            f"{p}.base_force.z": lambda: self._base_force(i),
            f"{p}.horn_contact": lambda: self._horn_contact(i),
        }
        for line, ident in enumerate(self.layout.line_identifiers):
            getters[f"{p}.{ident}.contact_force"] = self._state_getter("line_force_N", i, line)
            getters[f"{p}.{ident}.contact_height"] = self._state_getter("line_height_m", i, line)
        return getters

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        self._build()
        self._state = self._stepper.initial_state(self._inputs())
        self._outputs = None
        self._past_the_end = False
        self.log_info(f"model built: {self._model.n} DOFs, internal step {self._model.dt} s, start "
                      f"{self.clock.start_s} s, {self._stepper.kernels.kind} kernels")
        return self._model.dt

    def _advance(self, n_target: int) -> None:
        st = self._state
        if st.step >= n_target:
            return
        inputs = [self._pantograph_inputs(*read(self)) for read in self._read_inputs]
        # a failed internal step leaves the state as it was before that step; with several internal steps per
        # communication step the earlier ones are undone too, so a discarded step leaves the instance at its
        # start (fmi2LastSuccessfulTime) with the outputs of that time
        backup = st.copy() if n_target - st.step > 1 else None
        self._outputs = None
        try:
            self._run(self._stepper, st, inputs, n_target)
        except self._discarding_errors as err:
            failed_at = self.clock.time_of(st.step + 1)
            if backup is not None:
                self._state = backup
            raise StepDiscarded(f"step to t = {failed_at:.6g} s discarded: {err}") from None
        if not self._past_the_end:
            self._warn_past_the_end(st.step)

    def _warn_past_the_end(self, step: int) -> None:
        """One warning when the leading pantograph has run past the scenario's ``operation.end_m``: the line's
        last span and its termination follow, where the wire is anchored and the contact force (kilonewtons
        before the pantograph leaves the line) is no passage's."""
        x = self._leading_position_m(step)
        if x > self._end_m:
            self._past_the_end = True
            self.log_warning(f"warning: the leading pantograph has run past the scenario's operation.end_m = "
                             f"{self._end_m:g} m (at t = {self.clock.time_of(step):.6g} s): the line's last span "
                             "and its termination follow, where the contact force is no longer a passage's")

    def _leading_position_m(self, step: int) -> float:
        """The leading pantograph's position after ``step`` internal steps (m)."""
        return max(self._start_m) + self._speed_m_s * step * self.clock.dt_s

    def _save(self) -> dict:
        st = None if self._state is None else self._state.copy()  # the stepper works on its arrays in place
        return {"stepper_state": None if st is None else st.saved()}

    def _load(self, data: dict) -> None:
        saved = data["stepper_state"]
        if saved is None:
            self._state = None
            return
        self._build()
        reference = self._state if self._state is not None else self._stepper.initial_state(self._inputs())
        self._state = _checked_state(type(reference), saved, reference, self._model.system)
        self._outputs = None
        # a state from before operation.end_m warns again when run past it; one past it keeps the flag as it was
        # (a fresh instance given such a state warns at its next step)
        if self._leading_position_m(self._state.step) <= self._end_m:
            self._past_the_end = False

    # ---------------------------------------------------------------------------------------------- model
    def _parameter_values(self) -> dict[str, float]:
        return {s.name: getattr(self, s.attr) for s in self._parameter_specs if s.kind in ("Real", "Integer")}

    def _build(self) -> None:
        """Load the scenario with the parameters the master set and build model and stepper (once per set).

        Parameters the master did not set take the scenario's values, which they then show. Raises
        :class:`ScenarioMismatch` when the scenario's pantographs or OCLs differ from the layout the
        variables were built for, and the loader's ParameterError for a bad file or value.
        """
        path = str(self._v_scenario).strip() or str(Path(self.resources) / DEFAULT_SCENARIO_FILE)
        chosen = {k: v for k, v in self._parameter_values().items() if k in self.set_by_master}
        key = (path, tuple(sorted(chosen.items())))
        if self._built_for == key:
            return
        import_core_from(self.resources)
        from catsim_core.model import build_model
        from catsim_core.scenario import load_scenario
        from catsim_core.solver.errors import StepError
        from catsim_core.solver.kernel_cache import use_user_cache

        use_user_cache()  # before the compiled kernels are first imported: every extraction shares one cache
        from catsim_core.solver.kernels import compiled_available
        from catsim_core.solver.outputs import outputs
        from catsim_core.solver.state import PantographInputs
        from catsim_core.solver.stepping import advance, make_stepper
        from catsim_core.static_state import evaluate_static_state

        # the loader's and the static state's warnings (speed against the wave speed, working width) go
        # to the host's logger as fmi2Warning lines, not to the host process's stderr
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            scenario = _load_with_parameters(load_scenario, path, chosen)
            model = build_model(scenario)
        messages = [str(w.message) for w in caught]
        static = evaluate_static_state(scenario, model)
        static.check_speed()  # a speed at or above the static wave speed: initialisation fails with the reason
        messages += [m for _category, m in static.warnings() if m not in messages]
        for message in messages:
            self.log_warning(f"warning: {message}")
        why = self.layout.mismatch(Layout.of_model(scenario, model))
        if why is not None:
            raise ScenarioMismatch(
                f"scenario {path} does not fit this FMU: it has {why}. The FMU's variables were built for "
                f"{_count(len(self.layout.pantographs), 'pantograph')} and OCLs {_names(self.layout.lines)} "
                f"(from {self.layout.source or 'its bundled scenario'}); rebuild it with "
                f"build_fmu.py --scenario {path}")
        self._scenario, self._model = scenario, model
        self._stepper = make_stepper(model.system)
        self._run, self._outputs_of = advance, outputs
        if self._stepper.kernels.kind != "compiled" and scenario.solver.kernels == "auto" \
                and not compiled_available():
            self.log_info("numba is not installed in the host's Python: the solver runs on its numpy kernels, "
                          "about half as fast (install numba there for the compiled ones)")
        self._built_for = key
        for name, value in scenario_parameters(scenario).items():
            if name not in self.set_by_master:  # parameters the master left show the values in use
                setattr(self, f"_v_{name}", value)
        # a step that cannot be solved (a pantograph off the wires, states that do not settle, a diverged
        # run) is discarded with fmi2Discard and a log line; the host keeps what it has
        self._pantograph_inputs, self._discarding_errors = PantographInputs, (StepError,)
        order = [f.name for f in fields(PantographInputs)]
        self._read_inputs = tuple(attrgetter(*(attrs[name] for name in order)) for attrs in self._input_attrs)
        self._base_uplift_N = [p.lift_N for p in model.system.pantographs]
        self._start_m = [model.plan.pantograph_position_m(i, 0) for i in range(len(model.pantographs))]
        self._speed_m_s = model.speed_m_s
        self._end_m = scenario.operation.end_m

    def _inputs(self) -> list:
        """Inputs of every pantograph, from the FMU inputs ``pan1.*``, ``pan2.*``, ... (after _build)."""
        return [self._pantograph_inputs(*read(self)) for read in self._read_inputs]

    def _input(self, i: int, field: str) -> float:
        """The FMU input of pantograph ``i`` (0-based) standing for PantographInputs field ``field``."""
        return float(getattr(self, self._input_attrs[i][field]))

    # ---------------------------------------------------------------------------------------------- outputs
    def _current_outputs(self):
        """The outputs of the current state (computed once per state, on the first read), None before
        initialisation."""
        if self._state is None:
            return None
        if self._outputs is None:
            self._outputs = self._outputs_of(self._model.system, self._state)
        return self._outputs

    def _state_getter(self, name: str, *index: int):
        """A getter of element ``index`` of the outputs' array ``name`` (NaN before initialisation)."""
        def get() -> float:
            out = self._current_outputs()
            return math.nan if out is None else float(getattr(out, name)[index])
        return get

    def _horn_contact(self, i: int) -> bool:
        out = self._current_outputs()
        return bool(out is not None and (out.part_force_N[i, :, 1] > 0.0).any())

    def _position(self, i: int) -> float:
        """Start plus ``v (t - t0)`` at the communication point, plus the base's running displacement."""
        if self._state is None:
            return math.nan
        clock = self.clock
        return self._start_m[i] + self._speed_m_s * (clock.comm_time_s - clock.start_s) \
            + self._input(i, "base_dx_m")

    def _base_force(self, i: int) -> float:
        st = self._state
        if st is None:
            return math.nan
        uplift = self._base_uplift_N[i] + self._input(i, "lift_N")
        return self._model.pantographs[i].base_force_N(st.q[i], st.qd[i], uplift, self._input(i, "base_dz_m"),
                                                        self._input(i, "base_vz_m_s"))


def import_core_from(resources: str) -> None:
    """Make ``catsim_core`` import from this instance's ``resources`` when the copy the host imported before is
    gone.

    pythonfmu imports an FMU's modules by name, so a host's first instance of the FMU fixes where
    ``catsim_core`` comes from: its extraction. A master that extracts the FMU for each run and deletes the
    folder afterwards (``fmpy.simulate_fmu`` does) leaves the package in ``sys.modules`` with its files gone,
    and the next instance's model then fails to read the package's own data (the pantograph catalogue, the
    bundled scenarios a ``base`` names). Then the stale modules are dropped and imported again from this
    extraction. A copy whose files are still there (another live extraction, or a developer's install
    imported first) is kept: the FMU runs the code the host already has, as before (fmu_src/README.md).
    """
    origin = getattr(sys.modules.get("catsim_core"), "__file__", None)
    if origin is None or Path(origin).is_file():  # not imported yet, or its files are there
        return
    for name in [n for n in sys.modules if n == "catsim_core" or n.startswith("catsim_core.")]:
        del sys.modules[name]
    if resources not in sys.path:
        sys.path.insert(0, resources)
    importlib.invalidate_caches()


def _checked_state(cls, saved: dict, reference, system):
    """A ``cls`` (the solver's State) from its saved fields, each of the reference state's kind and shape, its
    indices inside ``system`` (the model's :class:`~catsim_core.solver.system.System`).

    A state file is checked field by field against the model it is restored into: an array of another shape or
    type, or a contact pair's element outside the model's wires, would otherwise reach the solver's compiled
    kernels, which do not check their indices (an element index of 10**12 ended the host with a segmentation
    fault at the next fmi2GetReal).
    """
    names = list(cls.SAVED)
    if sorted(saved) != sorted(names):
        raise ValueError(f"the saved state has the fields {sorted(saved)}, this model's {sorted(names)}")
    expected = reference.saved()
    for name in names:
        _check_like(name, saved[name], expected[name])
    _check_indices(saved, system)
    return cls.from_saved(saved)


def _check_indices(saved: dict, system) -> None:
    """The step, counters, poses and contact pairs of a saved state are of their kinds and inside ``system``."""
    _index("step", saved["step"], 2**62)
    counters = saved["counters"]
    if not isinstance(counters, dict) or not all(isinstance(k, str) for k in counters):
        _refuse(f"saved counters {counters!r}: names and integers needed")
    for k, v in counters.items():
        _index(f"counters[{k!r}]", v, 2**62)
    # a NaN position would reach the compiled search's grid as an index
    for name in ("u", "v", "a", "ks_u", "ks_v", "ks_a", "head_reference_m", "q", "qd", "qdd"):
        arrays = saved[name] if isinstance(saved[name], list) else [saved[name]]
        if not all(np.isfinite(x).all() for x in arrays):
            _refuse(f"saved {name} is not finite")
    _check_poses(saved["poses"], len(system.pantographs))
    if not isinstance(saved["pairs"], dict):
        _refuse("saved pairs: a map of contact pairs needed")
    for key, value in saved["pairs"].items():
        _check_pair(key, value, system)


def _check_poses(poses, n_pantographs: int) -> None:
    """Saved base poses: one of five finite numbers per pantograph."""
    if not isinstance(poses, (list, tuple)) or len(poses) != n_pantographs:
        _refuse(f"saved poses: {n_pantographs} needed, one per pantograph")
    for i, pose in enumerate(poses):
        if not isinstance(pose, (list, tuple)) or len(pose) != 5:
            _refuse(f"saved poses[{i}] = {pose!r}: five numbers needed")
        for k, x in enumerate(pose):
            _real(f"poses[{i}][{k}]", x)


def _check_pair(key, value, system) -> None:
    """A saved contact pair ``key: value`` (``State.saved``'s form) names a pantograph, OCL, panhead part and
    wire element of ``system``, and its numbers are finite and in range."""
    pans, line = system.pantographs, system.line
    if not isinstance(key, (list, tuple)) or len(key) != 3:
        _refuse(f"saved pair {key!r}: (pantograph, OCL, panhead part) needed")
    i, w, part = key
    _index(f"pair {key!r} pantograph", i, len(pans))
    _index(f"pair {key!r} OCL", w, len(line.line_names))
    _index(f"pair {key!r} panhead part", part, len(pans[i].part_kind))
    if not isinstance(value, (list, tuple)) or len(value) != 8:
        _refuse(f"saved pair {key!r}: eight fields needed")
    in_contact, penetrating, force, gap, element, s, normal, local = value
    if not isinstance(in_contact, bool) or not isinstance(penetrating, bool):
        _refuse(f"saved pair {key!r}: its contact flags must be true or false")
    # what reaches the kernels as an index is checked against the model, the numbers for being finite only: the
    # solver leaves a pair out of contact with a force of a few 1e-14 N either side of zero (the crossing's
    # side line, 42 of 7200 steps), a state the FMU must take back
    _real(f"pair {key!r} force_N", force)
    _real(f"pair {key!r} gap_m", gap)
    _index(f"pair {key!r} element", element, len(line.wire_dofs))
    if int(line.wire_line[element]) != w:
        _refuse(f"saved pair {key!r}: element {element} is not on OCL {w}")
    _real(f"pair {key!r} s", s, -1e-9, 1.0 + 1e-9)
    _real(f"pair {key!r} local_m_N", local)
    if not isinstance(normal, np.ndarray) or normal.shape != (3,) or normal.dtype != float \
            or not np.isfinite(normal).all():
        _refuse(f"saved pair {key!r}: its normal must be three finite numbers")


def _real(name: str, x, low: float = -math.inf, high: float = math.inf) -> None:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not low <= x <= high:
        _refuse(f"saved {name} = {x!r}: a finite number in [{low}, {high}] is needed")


def _index(name: str, x, n: int) -> None:
    if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x < n:
        _refuse(f"saved {name} = {x!r}: an integer from 0 to {n - 1} is needed")


def _refuse(text: str) -> NoReturn:
    """A saved state that does not fit the model: ValueError (``fmi2SetFMUstate`` logs it and refuses)."""
    raise ValueError(text)


def _check_like(name: str, value, ref) -> None:
    if isinstance(ref, np.ndarray):
        if not isinstance(value, np.ndarray) or value.shape != ref.shape or value.dtype != ref.dtype:
            shape = getattr(value, "shape", None)
            raise ValueError(f"saved {name}: {type(value).__name__} of shape {shape}, this model has "
                             f"{ref.dtype} of shape {ref.shape}")
    elif isinstance(ref, list) and ref and isinstance(ref[0], np.ndarray):
        if not isinstance(value, list) or len(value) != len(ref):
            raise ValueError(f"saved {name}: {len(value) if isinstance(value, list) else value!r} entries, "
                             f"this model has {len(ref)}")
        for k, (v, r) in enumerate(zip(value, ref)):
            _check_like(f"{name}[{k}]", v, r)
    elif isinstance(ref, int) and not isinstance(value, int):
        raise ValueError(f"saved {name} = {value!r}, an integer is needed")


class ScenarioMismatch(ValueError):
    """A scenario given at run time has other pantographs or OCLs than the one the FMU was built from."""
