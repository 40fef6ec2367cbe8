"""CatenaryPantograph: catsim's overhead contact line and pantographs as an FMI 2.0 co-simulation slave.

A thin facade over catsim_core (see fmu_src/README.md for the variables): it copies the inputs into
:class:`~catsim_core.solver.linearized.PantographInputs`, advances the core's stepper on its fixed grid and
copies the outputs out. It owns no physics. The FMI conventions (time grid, checks, logging) are those of
:mod:`catsim_fmi_common`.

The variable list depends on the scenario the FMU was built from: ``build_fmu.py --scenario FILE`` writes a
:class:`Layout` (pantographs, OCL names, the scenario itself as the default) into the FMU's resources, and
:func:`variables` turns it into the variables, pantograph 1's first, in the order of earlier single-pantograph
builds, so their value references do not change.

The entry module has a name no other FMU uses, because pythonfmu imports it by name into the host's
interpreter.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, fields
from operator import attrgetter
from pathlib import Path

from catsim_fmi_common import (
    CatsimSlave,
    Clock,
    Phase,
    VarSpec,
    all_finite,
    escape_log,
    first_non_finite,
    real_inputs,
    register_specs,
    state_from_bytes,
    state_to_bytes,
)
from pythonfmu.enums import Fmi2Status

SPEED_300_KM_H = 300.0 / 3.6

LAYOUT_FILE = "catsim_fmu_layout.json"
"""Name of the layout in the FMU's resources folder."""

DEFAULT_SCENARIO_FILE = "catsim_default_scenario.toml"
"""Name of the build-time scenario in the FMU's resources folder (used when ``scenario`` is empty)."""

LAYOUT_FORMAT = 1


def line_identifier(name: str) -> str:
    """The FMI name part standing for the OCL ``name``: runs of other characters than letters, digits and
    ``_`` become one ``_`` (``"EN 50318:2002 reference catenary"`` -> ``EN_50318_2002_reference_catenary``),
    so the structured name needs no quotes."""
    ident = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_")
    return ident if ident and not ident[0].isdigit() else "ocl_" + ident


@dataclass(frozen=True)
class Layout:
    """What the variable list of a build depends on: the scenario's pantographs and OCLs.

    Attributes
    ----------
    pantographs : tuple of str
        Name of each pantograph, in scenario order (FMI prefixes ``pan1``, ``pan2``, ...).
    lines : tuple of str
        Name of each OCL, in the order of ``model.line_names``.
    source : str
        File name of the scenario the FMU was built from (information only).
    """

    pantographs: tuple[str, ...]
    lines: tuple[str, ...]
    source: str = ""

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
    def of_model(cls, model, source: str = "") -> Layout:
        """The layout of a built catsim model (``catsim_core.model.build_model``)."""
        # the OCLs' own names (model.line_names holds their result-name keys, which lose characters)
        return cls(tuple(p.name for p in model.pantographs), tuple(ln.name for ln in model.scenario.ocls), source)

    def to_json(self) -> str:
        return json.dumps({"format": LAYOUT_FORMAT, "pantographs": list(self.pantographs),
                           "lines": list(self.lines), "line_identifiers": list(self.line_identifiers),
                           "source": self.source, "default_scenario": DEFAULT_SCENARIO_FILE},
                          indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Layout:
        data = json.loads(text)
        if data.get("format") != LAYOUT_FORMAT:
            raise ValueError(f"FMU layout format {data.get('format')!r}; this code reads {LAYOUT_FORMAT}")
        return cls(tuple(data["pantographs"]), tuple(data["lines"]), data.get("source", ""))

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


PARAMETERS: tuple[VarSpec, ...] = (
    VarSpec("scenario", "String", "parameter",
            "path of a catsim scenario TOML file; empty: the scenario the FMU was built from (bundled in its "
            "resources); another file must have the same pantograph count and OCL names", start=""),
    VarSpec("train_speed", "Real", "parameter", "train speed (m/s); replaces the scenario's speed",
            unit="m/s", start=SPEED_300_KM_H, min=0.0, max=600.0 / 3.6, nominal=SPEED_300_KM_H),
    VarSpec("temperature_change", "Real", "parameter",
            "wire temperature change from the installation temperature (K); replaces the scenario's value",
            unit="K", start=0.0, min=-80.0, max=80.0),
    VarSpec("cross_wind_speed", "Real", "parameter",
            "lateral wind speed (m/s, towards +Y); replaces the scenario's value", unit="m/s", start=0.0,
            min=0.0, max=60.0),
    VarSpec("static_uplift", "Real", "parameter",
            "static uplift force of pantograph 1 (N); 0 keeps the scenario's value", unit="N", start=0.0,
            min=0.0, max=1000.0, nominal=120.0),
)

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
                start=0.0),
        VarSpec(f"{p}.base.dy", "Real", "input",
                "lateral (Y) displacement of the pantograph base point from the track centre line (m)",
                unit="m", start=0.0),
        VarSpec(f"{p}.base.dz", "Real", "input",
                "vertical (Z) displacement of the pantograph base point from its nominal height (m)", unit="m",
                start=0.0),
        VarSpec(f"{p}.base.vz", "Real", "input",
                "vertical velocity of the pantograph base point (m/s); drives the base damper, give d/dt of "
                f"{p}.base.dz", unit="m/s", start=0.0),
        VarSpec(f"{p}.base.roll", "Real", "input",
                "rotation of the pantograph base about the running axis X (rad)", unit="rad", start=0.0),
        VarSpec(f"{p}.base.pitch", "Real", "input",
                "rotation of the pantograph base about the lateral axis Y (rad)", unit="rad", start=0.0),
        VarSpec(f"{p}.base.yaw", "Real", "input",
                "rotation of the pantograph base about the vertical axis Z (rad)", unit="rad", start=0.0),
        VarSpec(f"{p}.aero_lift", "Real", "input",
                "aerodynamic lift on the pantograph frame (N), added to the static uplift and the scenario's "
                "lift law", unit="N", start=0.0),
    )


def _pantograph_totals(p: str) -> tuple[VarSpec, ...]:
    """Outputs of pantograph ``p`` summed over (or taken across) all OCLs and panhead parts."""
    return (
        VarSpec(f"{p}.contact_force", "Real", "output", "contact force between wire and collector strip (N)",
                unit="N"),
        VarSpec(f"{p}.in_contact", "Boolean", "output",
                "true while the collector strip touches the contact wire"),
        VarSpec(f"{p}.contact_height", "Real", "output",
                "height of the contact point above rail level (m); NaN when no wire crosses the strip",
                unit="m"),
        VarSpec(f"{p}.panhead_height", "Real", "output", "height of the collector strip above rail level (m)",
                unit="m"),
        VarSpec(f"{p}.gap", "Real", "output",
                "wire minus strip along the contact normal at the contact point (m), negative: penetration; "
                "for a level strip this is the gap at the panhead centre", unit="m"),
        VarSpec(f"{p}.position", "Real", "output",
                f"position of the pantograph along the line (m): nominal path plus {p}.base.dx", unit="m",
                depends_on=(f"{p}.base.dx",)),
        VarSpec(f"{p}.base_force.z", "Real", "output",
                "downward force of the pantograph on the roof at the base point (N)", unit="N",
                depends_on=(f"{p}.base.dz", f"{p}.base.vz", f"{p}.aero_lift")),
    )


def _pantograph_per_line(p: str, layout: Layout) -> tuple[VarSpec, ...]:
    """Per-OCL outputs and the horn flag of pantograph ``p``."""
    out: list[VarSpec] = []
    for name, ident in zip(layout.lines, layout.line_identifiers):
        out.append(VarSpec(f"{p}.{ident}.contact_force", "Real", "output",
                           f"contact force between the contact wire of OCL {name!r} and the panhead, strips "
                           "and horns (N)", unit="N"))
        out.append(VarSpec(f"{p}.{ident}.contact_height", "Real", "output",
                           f"height above rail level of the contact point on OCL {name!r} (m); NaN when that "
                           "OCL's contact wire does not cross the panhead", unit="m"))
    out.append(VarSpec(f"{p}.horn_contact", "Boolean", "output",
                       "true while a horn of the panhead carries contact force (any OCL)"))
    return tuple(out)


def variables(layout: Layout) -> tuple[VarSpec, ...]:
    """The FMU's variables for ``layout``, in value-reference order.

    The parameters, then pan1's inputs and totals (the variables, order and value references of the
    single-pantograph FMU), then pan1's per-OCL outputs and horn flag, then pan2, pan3, ... each with inputs,
    totals, per-OCL outputs and horn flag. The list depends on nothing but the layout.
    """
    specs = PARAMETERS + _pantograph_inputs("pan1") + _pantograph_totals("pan1")
    specs += _pantograph_per_line("pan1", layout)
    for k in range(2, len(layout.pantographs) + 1):
        p = f"pan{k}"
        specs += _pantograph_inputs(p) + _pantograph_totals(p) + _pantograph_per_line(p, layout)
    return specs


@dataclass(frozen=True)
class _Snapshot:
    """A complete FMU state (what fmi2GetFMUstate returns and fmi2SerializeFMUstate pickles)."""

    parameters: tuple
    phase: Phase
    clock: Clock
    inputs: tuple[float, ...]
    stepper_state: object


class CatenaryPantograph(CatsimSlave):
    """Overhead contact line with the scenario's pantographs (catsim_core linearized or nonlinear stepper)."""

    author = "catsim"
    description = ("catsim: 3D finite-element overhead contact line and lumped pantographs; inputs are the base "
                   "motion and aerodynamic lift of each pantograph, outputs the contact forces and geometry")
    version = "0.1.0"
    license = "MIT"

    def __init__(self, **kwargs):
        # cheap and free of side effects: the builder instantiates the class once to read start values
        super().__init__(**kwargs)
        self.phase = Phase.INSTANTIATED
        self.clock = Clock(0.0, 1e-3, 0.0)
        self._model = None
        self._stepper = None
        self._state = None
        self._scenario = None
        self._built_for: tuple | None = None
        self.layout = Layout.from_json((Path(self.resources) / LAYOUT_FILE).read_text(encoding="utf-8"))
        self.specs = variables(self.layout)
        self._parameter_specs = tuple(s for s in self.specs if s.causality == "parameter")
        self._input_specs = tuple(s for s in self.specs if s.causality == "input")
        self._real_input_specs = real_inputs(self.specs)
        # per pantograph: {PantographInputs field: slave attribute}
        attr = {s.name: s.attr for s in self._input_specs}
        self._input_attrs = tuple({field: attr[f"pan{i + 1}.{suffix}"] for suffix, field in _INPUT_FIELDS.items()}
                                  for i in range(len(self.layout.pantographs)))
        # filled by _build: per pantograph, a reader of its inputs in PantographInputs' field order, ...
        self._read_inputs: tuple = ()
        self._pantograph_inputs = None  # ... the PantographInputs class
        self._discarding_errors: tuple = ()  # exceptions of the core that discard a step
        self._base_uplift_N: list[float] = []  # static uplift plus the scenario's lift law, per pantograph
        getters = {}
        for i in range(len(self.layout.pantographs)):
            getters.update(self._output_getters(i))
        register_specs(self, self.specs, getters)

    def _output_getters(self, i: int) -> dict:
        p = f"pan{i + 1}"
        getters = {
            f"{p}.contact_force": self._state_getter("contact_force_N", i),
            f"{p}.in_contact": lambda: bool(self._state is not None and self._state.in_contact[i]),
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
        if self.phase != Phase.INSTANTIATED:
            self.log_error(f"fmi2SetupExperiment called in {self.phase.value}; ignored")
            return
        self.clock = Clock(float(start_time), self.clock.dt_s, float(start_time))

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
            self._build()
            self._state = self._stepper.initial_state(self._inputs())
        except Exception as err:  # noqa: BLE001 - every failure is reported to the host, none escapes raw
            self.phase = Phase.FAILED
            msg = f"initialisation failed: {type(err).__name__}: {err}"
            self.log_error(msg)
            # pythonfmu turns an exception into fmi2Fatal; its text reaches the host's logger as a format
            raise _InitialisationError(escape_log(msg)) from None
        self.phase = Phase.STEPPING
        self.log_info(f"model built: {self._model.n} DOFs, internal step {self._model.dt} s, start "
                      f"{self.clock.start_s} s")

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(float(current_time), float(step_size))
        except Exception as err:  # noqa: BLE001
            self.phase = Phase.FAILED
            self.log_error(f"fmi2DoStep({current_time}, {step_size}) failed: {type(err).__name__}: {err}")
            return False

    def terminate(self):
        self.phase = Phase.TERMINATED

    # state: the default of pythonfmu keeps only scalar variables; this keeps everything
    def _get_fmu_state(self):
        return _Snapshot(
            parameters=self._parameters(), phase=self.phase, clock=Clock(**vars(self.clock)),
            inputs=tuple(getattr(self, s.attr) for s in self._input_specs),
            stepper_state=None if self._state is None else self._state.copy(),
        )

    def _set_fmu_state(self, state):
        try:
            for s, value in zip(self._parameter_specs, state.parameters):
                setattr(self, s.attr, value)
            for s, value in zip(self._input_specs, state.inputs):
                setattr(self, s.attr, value)
            if state.stepper_state is not None:
                self._build()
            self._state = None if state.stepper_state is None else state.stepper_state.copy()
            self.clock = Clock(**vars(state.clock))
            self.phase = state.phase
        except Exception as err:  # noqa: BLE001
            self.phase = Phase.FAILED
            self.log_error(f"fmi2SetFMUstate failed: {type(err).__name__}: {err}")

    _fmu_state_to_bytes = staticmethod(state_to_bytes)
    _fmu_state_from_bytes = staticmethod(state_from_bytes)

    # ---------------------------------------------------------------------------------------------- work
    def _do_step(self, t: float, h: float) -> bool:
        if self.phase != Phase.STEPPING:
            self.log_error(f"fmi2DoStep called in {self.phase.value}; call fmi2ExitInitializationMode first"
                           if self.phase in (Phase.INSTANTIATED, Phase.INITIALISING)
                           else f"fmi2DoStep called in {self.phase.value}; refused")
            return False
        why = self.clock.check(t, h)
        values = [read(self) for read in self._read_inputs]
        if why is None and not all(map(all_finite, values)):
            bad = first_non_finite(self, self._real_input_specs)
            why = None if bad is None else f"input {bad} is not finite; fmi2DoStep({t}, {h}) refused"
        if why is not None:
            self.phase = Phase.FAILED
            self.log_error(why)
            return False
        n_target = self.clock.target_step(t, h)
        inputs = [self._pantograph_inputs(*v) for v in values]
        st = self._state
        try:
            while st.step < n_target:
                self._stepper.step(st, inputs)
        except self._discarding_errors as err:
            self.phase = Phase.FAILED
            self.log_discard(f"step to t = {self.clock.time_of(st.step + 1)} s discarded: {err}")
            return False
        self.clock.comm_time_s = t + h
        return True

    def _parameters(self) -> tuple:
        return tuple(getattr(self, s.attr) for s in self._parameter_specs)

    def _build(self) -> None:
        """Load the scenario with the parameters applied and build model and stepper (once per parameter set).

        Raises :class:`ScenarioMismatch` when the scenario's pantographs or OCLs differ from the layout the
        variables were built for.
        """
        params = self._parameters()
        if self._built_for == params:
            return
        from catsim_core.model import build_model
        from catsim_core.scenario import load_scenario
        from catsim_core.simulation import make_stepper
        from catsim_core.static_state import evaluate_static_state

        path = str(self._v_scenario).strip() or str(Path(self.resources) / DEFAULT_SCENARIO_FILE)
        # the loader's and the static state's warnings (speed against the wave speed, working width) go
        # to the host's logger as fmi2Warning lines, not to the host process's stderr
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            scenario = load_scenario(path, overrides=scenario_overrides(
                self._v_train_speed, self._v_temperature_change, self._v_cross_wind_speed, self._v_static_uplift))
            model = build_model(scenario)
        messages = [str(w.message) for w in caught]
        messages += [m for _category, m in evaluate_static_state(model).warnings() if m not in messages]
        for message in messages:
            self.log_warning(f"warning: {message}")
        why = self.layout.mismatch(Layout.of_model(model))
        if why is not None:
            raise ScenarioMismatch(
                f"scenario {path} does not fit this FMU: it has {why}. The FMU's variables were built for "
                f"{_count(len(self.layout.pantographs), 'pantograph')} and OCLs {_names(self.layout.lines)} "
                f"(from {self.layout.source or 'its bundled scenario'}); rebuild it with "
                f"build_fmu.py --scenario {path}")
        self._scenario, self._model = scenario, model
        self._stepper = make_stepper(model)
        self._built_for = params
        from catsim_core.solver.linearized import PantographInputs, StepError

        # a step that cannot be solved (a pantograph off the wires, states that do not settle, a diverged
        # run) is discarded with fmi2Discard and a log line; the host keeps what it has
        self._pantograph_inputs, self._discarding_errors = PantographInputs, (StepError,)
        order = [f.name for f in fields(PantographInputs)]
        self._read_inputs = tuple(attrgetter(*(attrs[name] for name in order)) for attrs in self._input_attrs)
        self._base_uplift_N = [pan.static_uplift_N + sc.aero_lift_N(scenario.operation.speed_km_h)
                               for pan, sc in zip(model.pantographs, scenario.pantographs)]

    def _inputs(self) -> list:
        """Inputs of every pantograph, from the FMU inputs ``pan1.*``, ``pan2.*``, ... (after _build)."""
        return [self._pantograph_inputs(*read(self)) for read in self._read_inputs]

    def _input(self, i: int, field: str) -> float:
        """The FMU input of pantograph ``i`` (0-based) standing for PantographInputs field ``field``."""
        return float(getattr(self, self._input_attrs[i][field]))

    # ---------------------------------------------------------------------------------------------- outputs
    def _state_getter(self, name: str, *index: int):
        """A getter of element ``index`` of the stepper state's array ``name`` (NaN before initialisation)."""
        def get() -> float:
            st = self._state
            return math.nan if st is None else float(getattr(st, name)[index])
        return get

    def _horn_contact(self, i: int) -> bool:
        st = self._state
        return bool(st is not None and (st.part_force_N[i, :, 1] > 0.0).any())

    def _position(self, i: int) -> float:
        st = self._state
        if st is None:
            return math.nan
        return self._model.pantograph_position_m(i, st.step) + self._input(i, "base_dx_m")

    def _base_force(self, i: int) -> float:
        st = self._state
        if st is None:
            return math.nan
        uplift = self._base_uplift_N[i] + self._input(i, "lift_N")
        return self._model.pantographs[i].base_force_N(st.q[i], st.qd[i], uplift, self._input(i, "base_dz_m"),
                                                        self._input(i, "base_vz_m_s"))


class ScenarioMismatch(ValueError):
    """A scenario given at run time has other pantographs or OCLs than the one the FMU was built from."""


class _InitialisationError(RuntimeError):
    """Raised from fmi2ExitInitializationMode (pythonfmu reports it as fmi2Fatal)."""


def scenario_overrides(train_speed_m_s: float, temperature_change_K: float, cross_wind_speed_m_s: float,
                       static_uplift_N: float) -> list[str]:
    """The ``load_scenario`` overrides that the FMU's parameters stand for.

    ``static_uplift_N = 0`` keeps the scenario's static uplift. A direct catsim_core run of the same case
    loads the scenario with these overrides.
    """
    out = [f"operation.speed_km_h={float(train_speed_m_s) * 3.6!r}",
           f"environment.temperature_change_K={float(temperature_change_K)!r}",
           f"environment.cross_wind_speed_m_s={float(cross_wind_speed_m_s)!r}"]
    if static_uplift_N > 0.0:
        out.append(f"pantographs[0].static_uplift_N={float(static_uplift_N)!r}")
    return out
