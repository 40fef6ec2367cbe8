"""A fixed-step Jacobi master over fmpy handles, its transfers laid out from the coupling table.

Algorithm: fixed communication step ``h``; every FMU steps from ``t_i = t0 + i h`` (never accumulated) with
its inputs taken from the outputs at ``t_i``; after the steps the outputs at ``t_{i+1}`` are transferred.
Inputs are not transferred during initialisation (what libcosim does too): the first transfer follows
fmi2ExitInitializationMode, before the first step.

The transfers (:func:`schedule`) keep Jacobi's values and read every output where it is complete:

1. the components step in table order; right after its own step, a component without direct feedthrough
   (no recorded output depends on an input, by its modelDescription) has its outputs read;
2. then each component with feedthrough has its inputs set and its outputs read, so that an output such as
   the catenary's ``pan1.position`` (the nominal path plus the base's ``dx``) is that of ``t_{i+1}``;
3. then the other components have their inputs set.

Reading outputs right after their FMU's step keeps each FMU's data in the processor's caches. Every value
transferred has one slot in a record row of fmi2Real (the components' recorded outputs in table order), and
each transfer is one FMI call on a run of consecutive slots (:class:`~co_sim_examples.host.fmu.PreparedCall`):
an input set reads the slots of its sources in place, so a component whose sources are consecutive, in the
order of its connections, takes one fmi2SetReal per step. The row is copied into the record once a step.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from co_sim_examples.host.coupling import COMPONENTS, CONNECTIONS, Component, Connection, connections_among


@dataclass(frozen=True)
class Transfer:
    """One FMI call of a communication step.

    Attributes
    ----------
    function : {"fmi2GetReal", "fmi2SetReal", "fmi2GetBoolean"}
    component : str
    names : tuple of str
        The component's variables, in the order of their slots.
    slot : int
        The first slot, in the Real row (the Boolean row for fmi2GetBoolean); the next are consecutive.
    """

    function: str
    component: str
    names: tuple[str, ...]
    slot: int


@dataclass(frozen=True)
class Schedule:
    """Where every transferred value lives and which calls a communication step makes, in order.

    Attributes
    ----------
    order : tuple of str
        The components, in the order they step.
    real_slots, boolean_slots : tuple of (component, output)
        What each slot of the Real and of the Boolean row holds: the recorded outputs, in table order.
    after_step : tuple of tuple of Transfer
        The calls made right after each component's step (``after_step[k]`` after ``order[k]``'s); the
        last also holds the transfers that follow all steps.
    """

    order: tuple[str, ...]
    real_slots: tuple[tuple[str, str], ...]
    boolean_slots: tuple[tuple[str, str], ...]
    after_step: tuple[tuple[Transfer, ...], ...]

    def transfers(self) -> list[Transfer]:
        """Every call of a step, in order (also the transfer before the first step)."""
        return [t for calls in self.after_step for t in calls]


def schedule(components: Iterable[Component], connections: Iterable[Connection],
             feedthrough: Iterable[str] = ()) -> Schedule:
    """The transfers of a Jacobi step of ``components`` coupled by ``connections`` (see module docstring).

    Parameters
    ----------
    components : iterable of Component
        The components there are, in stepping order.
    connections : iterable of Connection
        Those between two of ``components`` are used, in table order.
    feedthrough : iterable of str
        The components whose recorded outputs depend directly on their inputs.

    Raises
    ------
    ValueError
        No component; a connection that starts at an output the components do not record, or a component
        with feedthrough fed by another with feedthrough later in the order (no single pass reads it first).
    """
    components = tuple(components)
    if not components:
        raise ValueError("a co-simulation needs at least one component")
    order = tuple(c.name for c in components)
    feedthrough = set(feedthrough) & set(order)
    real_slots = tuple((c.name, n) for c in components for n in c.recorded)
    boolean_slots = tuple((c.name, n) for c in components for n in c.recorded_boolean)
    slot_of = {s: k for k, s in enumerate(real_slots)}
    used = connections_among(order, connections)

    gets: dict[str, list[Transfer]] = {name: [] for name in order}
    sets: dict[str, list[Transfer]] = {name: [] for name in order}
    for c in components:
        if c.recorded:
            gets[c.name].append(Transfer("fmi2GetReal", c.name, c.recorded, slot_of[(c.name, c.recorded[0])]))
        if c.recorded_boolean:
            first = boolean_slots.index((c.name, c.recorded_boolean[0]))
            gets[c.name].append(Transfer("fmi2GetBoolean", c.name, c.recorded_boolean, first))
        # the sources of its inputs, one call per run of consecutive slots
        runs: list[tuple[int, list[str]]] = []
        for con in (con for con in used if con.end_element == c.name):
            slot = slot_of.get((con.start_element, con.start_connector))
            if slot is None:
                raise ValueError(f"connection {con}: {con.start_connector} is not a recorded output of "
                                 f"{con.start_element}, so the master has no slot to transfer it from")
            if c.name in feedthrough and con.start_element in feedthrough \
                    and order.index(con.start_element) >= order.index(c.name):
                raise ValueError(f"connection {con}: both ends have direct feedthrough and "
                                 f"{con.start_element} is not read before {c.name}")
            if runs and runs[-1][0] + len(runs[-1][1]) == slot:
                runs[-1][1].append(con.end_connector)
            else:
                runs.append((slot, [con.end_connector]))
        sets[c.name] = [Transfer("fmi2SetReal", c.name, tuple(names), first) for first, names in runs]

    after_step = [[] if name in feedthrough else list(gets[name]) for name in order]
    after_step[-1] += [t for name in order if name in feedthrough for t in (*sets[name], *gets[name])]
    after_step[-1] += [t for name in order if name not in feedthrough for t in sets[name]]
    return Schedule(order, real_slots, boolean_slots, tuple(tuple(calls) for calls in after_step))


class _Row:
    """A ctypes array, its numpy view and pointers into it: ``row.at(k)`` points at ``row.array[k]``."""

    def __init__(self, ctype, n: int):
        self.array = (ctype * max(n, 1))()
        self.values = np.ctypeslib.as_array(self.array)[:n]  # a view of the array
        self._address, self._ctype = ctypes.addressof(self.array), ctype

    def at(self, k: int):
        return ctypes.cast(self._address + k * ctypes.sizeof(self._ctype), ctypes.POINTER(self._ctype))


@dataclass(frozen=True)
class MasterRun:
    """Time histories of a fixed-step co-simulation.

    Attributes
    ----------
    time_s : ndarray (n + 1,)
        Communication points ``t0 + i h``.
    channels : dict of ndarray (n + 1,)
        ``<prefix>.<output>`` of every recorded output, in table order (a component's Real outputs, then its
        Boolean ones as 0.0 and 1.0).
    wall_time_s : float
        The stepping loop (with the transfers and the recording), initialisation excluded.
    cpu_time_s : float
        Processor time of the stepping loop (not lengthened while other processes have the processor).
    setup_time_s : float
        Instantiation and initialisation of the FMUs.
    warnings : tuple of str
        What the FMUs logged with fmi2Warning, ``<component>: <message>``, each once, in the order logged (a
        speed near the wave speed, a pantograph past the line's end, ...).
    """

    time_s: np.ndarray
    channels: dict[str, np.ndarray]
    wall_time_s: float
    cpu_time_s: float
    setup_time_s: float
    warnings: tuple[str, ...] = ()


def cosimulate(fmu_dir: str | Path, parameters: Mapping[str, Mapping], *, step_s: float, n_steps: int,
               start_time_s: float = 0.0, components: Iterable[Component] = COMPONENTS,
               connections: Iterable[Connection] = CONNECTIONS) -> MasterRun:
    """Instantiate, initialise and step the FMUs of the components in ``parameters`` (see module docstring).

    Parameters
    ----------
    fmu_dir : path
        Folder with the components' FMU files.
    parameters : mapping
        Component name -> {FMI name: value}: the components to couple (the others of ``components`` are
        left out, with their connections) and the parameters set before initialisation.
    step_s : float
        Communication step ``h``.
    n_steps : int
    start_time_s : float
        ``t0``.

    Raises
    ------
    KeyError
        A name in ``parameters`` that is no component.
    CoSimulationError
        An FMI call of the communication loop that answered worse than fmi2Warning (fmi2Discard from a refused
        step, ...): an ``FMICallException`` that also names the component, the time and the FMU's last error
        or discard message.
    """
    from fmpy.fmi2 import fmi2Boolean, fmi2Real

    from co_sim_examples.host.fmu import Slave

    components = tuple(components)
    unknown = set(parameters) - {c.name for c in components}
    if unknown:
        raise KeyError(f"no component {', '.join(sorted(map(repr, unknown)))} in the coupling "
                       f"(there are {', '.join(c.name for c in components)})")
    present = [c for c in components if c.name in parameters]
    t_setup = time.perf_counter()
    slaves: dict[str, Slave] = {}
    try:
        for c in present:
            slaves[c.name] = Slave(Path(fmu_dir) / c.fmu, c.name)
        for c in present:
            slaves[c.name].enter_initialization(start_time_s, parameters[c.name])
        for s in slaves.values():
            s.fmu.exitInitializationMode()
        setup = time.perf_counter() - t_setup

        feedthrough = [c.name for c in present
                       if any(slaves[c.name].depends_on.get(n) for n in (*c.recorded, *c.recorded_boolean))]
        plan = schedule(present, connections, feedthrough)
        real, boolean = _Row(fmi2Real, len(plan.real_slots)), _Row(fmi2Boolean, len(plan.boolean_slots))

        def prepare(t: Transfer):
            buffer = boolean.at(t.slot) if t.function == "fmi2GetBoolean" else real.at(t.slot)
            return slaves[t.component].prepared_call(t.function, t.names, buffer)

        for t in plan.transfers():
            prepare(t)()
        steps = [(slaves[name].fmu.dll.fmi2DoStep, slaves[name].fmu.component, [prepare(t).call for t in calls])
                 for name, calls in zip(plan.order, plan.after_step)]
        try:
            rec, rec_boolean, wall, cpu = _loop(steps, real.values, boolean.values, start_time_s, step_s, n_steps)
        except _LoopFailure as failure:
            name = plan.order[failure.component]
            raise CoSimulationError(failure.function, failure.status, name, failure.time_s,
                                    slaves[name].last_complaint()) from None
    finally:
        warned = tuple(dict.fromkeys(f"{name}: {text.removeprefix('warning: ')}" for name, s in slaves.items()
                                     for status, _category, text in s.logs if status == 1))
        for s in slaves.values():
            s.free()

    times = start_time_s + step_s * np.arange(n_steps + 1)
    return MasterRun(times, _channels(present, plan, rec, rec_boolean), wall_time_s=wall, cpu_time_s=cpu,
                     setup_time_s=setup, warnings=warned)


def _channels(present, plan, rec: np.ndarray, rec_boolean: np.ndarray) -> dict[str, np.ndarray]:
    """The recorded rows as channels ``<prefix>.<output>`` of every coupled component (Booleans as 0/1)."""
    channels: dict[str, np.ndarray] = {}
    for c in present:
        for name in c.recorded:
            channels[f"{c.prefix}.{name}"] = rec[:, plan.real_slots.index((c.name, name))]
        for name in c.recorded_boolean:
            channels[f"{c.prefix}.{name}"] = rec_boolean[:, plan.boolean_slots.index((c.name, name))].astype(float)
    return channels


class CoSimulationError(FMICallException):
    """An FMI call of the communication loop that failed: which component, when, and what its FMU logged.

    Attributes
    ----------
    function : str
    status : int
        (from ``FMICallException``)
    component : str
        The component whose call failed.
    time_s : float
        The communication point the step started from.
    message : str
        The component's last fmi2Discard, fmi2Error or fmi2Fatal log message ("" if it logged none).
    """

    def __init__(self, function: str, status: int, component: str, time_s: float, message: str):
        super().__init__(function=function, status=status)
        self.component, self.time_s, self.message = component, time_s, message
        self.args = (str(self),)  # what repr and a task's recorded failure (dask) show

    def __reduce__(self):
        # picklable (the benchmark runs its masters in a process pool): rebuilt from its own fields, not from
        # the message that BaseException keeps as its args
        return type(self), (self.function, self.status, self.component, self.time_s, self.message)

    def __str__(self) -> str:
        label = ["ok", "warning", "discard", "error", "fatal", "pending"][self.status] if 0 <= self.status < 6 else \
            "illegal return code"
        said = f": {self.message}" if self.message else " (the FMU logged no reason)"
        return f"{self.component}: {self.function} at t = {self.time_s:.6g} s answered {label}{said}"


class _LoopFailure(Exception):
    """Raised by :func:`_loop`: the index of the failing component in ``steps``, the call, its status, the time."""

    def __init__(self, component: int, function: str, status: int, time_s: float):
        super().__init__(function)
        self.component, self.function, self.status, self.time_s = component, function, status, time_s


def _loop(steps, row: np.ndarray, row_boolean: np.ndarray, start_time_s: float, step_s: float, n_steps: int):
    """Step ``n_steps`` times; the rows after the transfers of each step, from the one before the first.

    ``steps``: per component, its fmi2DoStep, its fmi2Component and the ``PreparedCall.call`` tuples that
    follow its step. Returns the Real and Boolean records (n + 1 rows), the wall and the processor time.
    A call answering worse than fmi2Warning raises :class:`_LoopFailure`.
    """
    from fmpy.fmi2 import fmi2True, fmi2Warning

    rec = np.full((n_steps + 1, len(row)), np.nan)
    rec_boolean = np.zeros((n_steps + 1, len(row_boolean)), bool)
    rec[0], rec_boolean[0] = row, row_boolean
    t_loop, c_loop = time.perf_counter(), time.process_time()
    for i in range(n_steps):
        t = start_time_s + i * step_s
        for k, (do_step, component, transfers) in enumerate(steps):
            status = do_step(component, t, step_s, fmi2True)
            if status > fmi2Warning:
                raise _LoopFailure(k, "fmi2DoStep", status, t)
            for function, args, name in transfers:
                status = function(*args)
                if status > fmi2Warning:
                    raise _LoopFailure(k, name, status, t)
        rec[i + 1], rec_boolean[i + 1] = row, row_boolean
    return rec, rec_boolean, time.perf_counter() - t_loop, time.process_time() - c_loop
