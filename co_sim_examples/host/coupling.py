"""The coupling table of the example co-simulation, shared by the fmpy master, the SSP writer and libcosim.

Three components, named as in the SSP and the masters' results::

    car_body.pan_base.{dx,dy,dz,vz,roll,pitch,yaw} -> catenary.pan1.base.{...}
    tunnel_aero.lift                               -> catenary.pan1.aero_lift
    catenary.pan1.position                         -> tunnel_aero.position

A scenario of several pantographs gets a car body and a tunnel for each (:func:`coupling`): pantograph ``k``
from 2 on has ``car_body_k`` (its car, started ``offset_m`` behind the first one's, so it meets the same
track later) and ``tunnel_aero_k`` (the same tunnel, at its own position), with the channel prefixes
``car<k>`` and ``aero<k>``, coupled to ``pan<k>`` as pan1's are.

The table also says which outputs a master records (the channels ``catsim.<output>``, ``car.<output>``,
``aero.<output>``), which parameters it sets (:func:`component_parameters`) and what it needs of the scenario
(:func:`scenario_facts`, read by catsim_core's loader in a separate interpreter). No FMI library is imported
here.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DIST = ROOT / "dist"
"""Where ``python build_fmu.py`` writes the FMUs."""
BUNDLED = ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml"
"""The scenario of ``python build_fmu.py`` without ``--scenario``: a default build uses it when its ``scenario``
parameter is empty (a build from another scenario packs that one, :func:`master_scenario`)."""

PACKED_SCENARIO = "resources/catsim_default_scenario.toml"
"""Where CatenaryPantograph.fmu keeps its build scenario (the one it runs with ``scenario`` empty); the data
files it names (a measured line's ``catsim_measured_*.csv``) lie beside it."""


class ScenarioError(ValueError):
    """A scenario a master cannot use (the loader's message, or a check of the master's own): one line."""

BASE = ("dx", "dy", "dz", "vz", "roll", "pitch", "yaw")
"""The base-motion channels the car body hands to the catenary (``pan_base.<b>`` -> ``pan1.base.<b>``)."""
PANTOGRAPH_OUT = ("contact_force", "contact_height", "panhead_height", "gap", "position", "base_force.z")
"""The catenary's Real outputs of each pantograph the masters record (``pan<k>.<output>``)."""
CATSIM_OUT = tuple(f"pan1.{n}" for n in PANTOGRAPH_OUT)
"""The catenary's Real outputs the masters record with one pantograph."""


@dataclass(frozen=True)
class Component:
    """One FMU instance of the coupling.

    Attributes
    ----------
    name : str
        Instance name, also the SSP element's name (``catenary``).
    fmu : str
        File name of the FMU in the FMU folder (``CatenaryPantograph.fmu``).
    prefix : str
        Prefix of its channels in the masters' results (``catsim``: ``catsim.pan1.contact_force``).
    recorded : tuple of str
        Real outputs the masters record, in the order of the results; every connection's start is one.
    recorded_boolean : tuple of str
        Boolean outputs the fmpy master records (as 0.0 and 1.0).
    exposed : tuple of str
        Further outputs the SSP declares as connectors, for another master's observers.
    """

    name: str
    fmu: str
    prefix: str
    recorded: tuple[str, ...]
    recorded_boolean: tuple[str, ...] = ()
    exposed: tuple[str, ...] = ()


@dataclass(frozen=True)
class Connection:
    """An output of one component feeding an input of another (the SSP's ``Connection``)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


def car_body_name(k: int) -> str:
    """The car body component of pantograph ``k`` (1, 2, ...): ``car_body``, ``car_body_2``, ..."""
    return "car_body" if k == 1 else f"car_body_{k}"


def tunnel_name(k: int) -> str:
    """The tunnel component of pantograph ``k``: ``tunnel_aero``, ``tunnel_aero_2``, ..."""
    return "tunnel_aero" if k == 1 else f"tunnel_aero_{k}"


def pantographs_of(variable_names) -> int:
    """How many pantographs a CatenaryPantograph FMU with these variables was built for: its ``pan1``, ``pan2``,
    ... numbered in turn, each with a ``pan<k>.contact_force``."""
    names = set(variable_names)
    k = 0
    while f"pan{k + 1}.contact_force" in names:
        k += 1
    return k


def channel_prefixes(k: int) -> tuple[str, str]:
    """The channel prefixes of pantograph ``k``'s car body and tunnel in the masters' results: ``car``, ``aero``
    for the first, ``car<k>``, ``aero<k>`` for the others."""
    suffix = "" if k == 1 else str(k)
    return f"car{suffix}", f"aero{suffix}"


def coupling(pantographs: int = 1) -> tuple[tuple[Component, ...], tuple[Connection, ...]]:
    """The components, in the order the fmpy master steps and records them, and the connections of a scenario
    of ``pantographs`` pantographs: the catenary with every pantograph's outputs, then for each pantograph its
    car body and its tunnel (see module docstring).

    Raises
    ------
    ValueError
        ``pantographs`` is not a whole number of at least 1.
    """
    if not isinstance(pantographs, int) or isinstance(pantographs, bool) or pantographs < 1:
        raise ValueError(f"pantographs = {pantographs!r}: a whole number of at least 1")
    ks = range(1, pantographs + 1)
    components = [Component("catenary", "CatenaryPantograph.fmu", "catsim",
                            tuple(f"pan{k}.{n}" for k in ks for n in PANTOGRAPH_OUT),
                            tuple(f"pan{k}.in_contact" for k in ks))]
    connections: list[Connection] = []
    for k in ks:
        car, tunnel = car_body_name(k), tunnel_name(k)
        car_prefix, aero_prefix = channel_prefixes(k)
        components += [Component(car, "CarBody.fmu", car_prefix, tuple(f"pan_base.{b}" for b in BASE),
                                 exposed=("body.z",)),
                       Component(tunnel, "TunnelAero.fmu", aero_prefix, ("lift",))]
        connections += [*(Connection(car, f"pan_base.{b}", "catenary", f"pan{k}.base.{b}") for b in BASE),
                        Connection(tunnel, "lift", "catenary", f"pan{k}.aero_lift"),
                        Connection("catenary", f"pan{k}.position", tunnel, "position")]
    return tuple(components), tuple(connections)


COMPONENTS, CONNECTIONS = coupling(1)
"""The coupling of a scenario with one pantograph: the components in the order the fmpy master steps and
records them, and every transfer of a communication step (an input without a connection keeps its start
value)."""


def missing_fmus(fmu_dir: str | Path, components: Iterable[Component] = COMPONENTS) -> list[str]:
    """The components' FMU files that are not in ``fmu_dir`` (paths), for a master to refuse before it starts."""
    return [str(Path(fmu_dir) / c.fmu) for c in components if not (Path(fmu_dir) / c.fmu).is_file()]


def component(name: str, components: Iterable[Component] = COMPONENTS) -> Component:
    """The component called ``name``.

    Raises
    ------
    KeyError
        No component of that name; the message lists those there are.
    """
    components = tuple(components)
    for c in components:
        if c.name == name:
            return c
    raise KeyError(f"no component {name!r} in the coupling (there are {', '.join(c.name for c in components)})")


def real_channels(components: Iterable[Component] = COMPONENTS) -> dict[str, tuple[str, str]]:
    """Channel name -> (component, output) of every recorded Real output, in the order of the results."""
    return {f"{c.prefix}.{n}": (c.name, n) for c in components for n in c.recorded}


def connections_among(names: Iterable[str], connections: Iterable[Connection] = CONNECTIONS) -> list[Connection]:
    """The connections whose two ends are both among the components ``names``, in table order."""
    present = set(names)
    return [c for c in connections if c.start_element in present and c.end_element in present]


@dataclass(frozen=True)
class ScenarioFacts:
    """What a master needs of a scenario, in SI units.

    Attributes
    ----------
    speed_m_s : float
        Train speed.
    start_m, end_m : float
        Position of the leading pantograph at the start and the end of the run.
    statistics_start_m, statistics_end_m : float
        The window of the contact-force statistics.
    filter_cutoff_Hz : float
        Low-pass cut-off of the statistics.
    time_step_s : float
        The core's time step.
    pantographs : int
    offsets_m : tuple of float
        How far each pantograph runs behind the first (m; 0 for the first).
    """

    speed_m_s: float
    start_m: float
    end_m: float
    statistics_start_m: float
    statistics_end_m: float
    filter_cutoff_Hz: float
    time_step_s: float
    pantographs: int
    offsets_m: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        if len(self.offsets_m) != self.pantographs:
            raise ValueError(f"ScenarioFacts: {len(self.offsets_m)} offsets_m for {self.pantographs} pantographs")

    @property
    def last_offset_m(self) -> float:
        """How far the last pantograph runs behind the first (m)."""
        return max(self.offsets_m)

    def coupling(self) -> tuple[tuple[Component, ...], tuple[Connection, ...]]:
        """The components and connections of this scenario's pantographs (:func:`coupling`)."""
        return coupling(self.pantographs)

    def passage_time_s(self, speed_m_s: float | None = None) -> float:
        """Time (s) from ``start_m`` to ``end_m`` at ``speed_m_s`` (default: the scenario's speed).

        Raises
        ------
        ScenarioError
            At a speed of 0 (a standing train, which the FMU runs): the passage has no end, and a master needs
            a stop time of its own.
        """
        speed = self.speed_m_s if speed_m_s is None else speed_m_s
        if not speed > 0.0:
            raise ScenarioError(f"a train speed of {speed:g} m/s (a standing train): the passage from "
                                f"{self.start_m:g} to {self.end_m:g} m has no end; give a stop time "
                                "(--stop-time S)")
        return (self.end_m - self.start_m) / speed


_FACTS_CODE = """
import json, sys
from catsim_core.scenario import load_scenario
sc = load_scenario(sys.argv[1])
op, out = sc.operation, sc.output
print(json.dumps({"speed_m_s": op.speed_m_s, "start_m": op.start_m, "end_m": op.end_m,
                  "statistics_start_m": out.statistics_start_m, "statistics_end_m": out.statistics_end_m,
                  "filter_cutoff_Hz": out.filter_cutoff_Hz, "time_step_s": sc.solver.time_step_s,
                  "pantographs": len(sc.pantographs),
                  "offsets_m": [p.offset_m for p in sc.pantographs]}))
"""


@contextlib.contextmanager
def master_scenario(scenario: str | Path | None, fmu_dir: str | Path | None) -> Iterator[Path]:
    """The scenario file a master reads its facts from: ``scenario`` if given; else the one the catenary FMU in
    ``fmu_dir`` was built from and runs with its ``scenario`` parameter empty (copied out of the archive into a
    temporary folder while the block runs); else :data:`BUNDLED`.

    Without this, a master given no scenario read the EN 50318 line while an FMU built from another scenario
    ran its own: the run, the window and the speed of one line against the other."""
    if scenario:
        yield Path(scenario)
        return
    fmu = Path(fmu_dir) / "CatenaryPantograph.fmu" if fmu_dir is not None else None
    if fmu is None or not fmu.is_file():
        yield BUNDLED
        return
    with zipfile.ZipFile(fmu) as archive, tempfile.TemporaryDirectory(prefix="catsim_master_") as tmp:
        if PACKED_SCENARIO not in archive.namelist():
            raise ScenarioError(f"{fmu} has no {PACKED_SCENARIO}: it is no CatenaryPantograph FMU of this catsim "
                                "(python build_fmu.py builds one)")
        # the scenario and the data files beside it (it names them by their bare names), as the FMU finds them
        folder = str(Path(PACKED_SCENARIO).parent) + "/"
        for name in archive.namelist():
            rest = name[len(folder):]
            if name.startswith(folder + "catsim_") and "/" not in rest and not rest.endswith((".py", ".json")):
                (Path(tmp) / rest).write_bytes(archive.read(name))
        yield Path(tmp) / Path(PACKED_SCENARIO).name


def scenario_facts(scenario: str | Path | None = None, fmu_dir: str | Path | None = None) -> ScenarioFacts:
    """Speed, run, evaluation window and step of a scenario, read by catsim_core's loader.

    The loader runs in a separate interpreter: the master's own process must not import catsim_core before
    the FMUs are loaded, or they would run that copy instead of the one packed in them (pythonfmu imports by
    module name). So a scenario that starts from another (``base = ...``) is read exactly as ``catsim run``
    reads it, and a bad one gives the loader's one-line message.

    Parameters
    ----------
    scenario : path, optional
        Scenario TOML; default: the build scenario of the catenary FMU in ``fmu_dir``, else :data:`BUNDLED`
        (:func:`master_scenario`).
    fmu_dir : path, optional

    Raises
    ------
    ValueError
        The loader's message for a file it refuses.
    """
    with master_scenario(scenario, fmu_dir) as path:
        run = subprocess.run([sys.executable, "-c", _FACTS_CODE, str(path)], capture_output=True, text=True,
                             check=False)
    if run.returncode != 0:
        lines = [ln for ln in run.stderr.strip().splitlines() if ln.strip()]
        where = "" if scenario else f"the scenario packed in {Path(fmu_dir or '') / 'CatenaryPantograph.fmu'}: "
        raise ScenarioError(where + (lines[-1] if lines else f"cannot read scenario {path}"))
    facts = json.loads(run.stdout)
    return ScenarioFacts(**{**facts, "offsets_m": tuple(facts["offsets_m"])})


def component_parameters(facts: ScenarioFacts, scenario: str | Path | None = None, *,
                         speed_m_s: float | None = None, car_parameters: Mapping | None = None,
                         aero_parameters: Mapping | None = None,
                         components: Iterable[str] = ("catenary", "car_body", "tunnel_aero"),
                         ) -> dict[str, dict]:
    """The parameter values a master sets, per component (the fmpy master's and the SSP's parameter sets).

    All get the train speed; the catenary the scenario (an absolute path: the FMU reads it from the
    file system; empty: the scenario it was built from, :func:`master_scenario`); each car body its pantograph's
    start position (``operation.start_m`` less the pantograph's ``offset_m``); every car body the same
    ``car_parameters`` and every tunnel the same ``aero_parameters``.

    Parameters
    ----------
    facts : ScenarioFacts
        Of ``scenario``.
    scenario : path, optional
    speed_m_s : float, optional
        Default: the scenario's.
    car_parameters, aero_parameters : mapping, optional
        Further parameters of the car body and of the tunnel, by FMI name; they override the above.
    components : iterable of str
        The components there are (of :func:`coupling` for the scenario's pantographs).

    Returns
    -------
    dict
        Component name -> {FMI name: value}, in the order of ``components``.

    Raises
    ------
    KeyError
        A component that is not in the scenario's coupling (a car body of a pantograph it does not have).
    """
    speed = facts.speed_m_s if speed_m_s is None else float(speed_m_s)
    every = {"catenary": {"scenario": str(Path(scenario).resolve()) if scenario else "", "train_speed": speed}}
    for k, offset in enumerate(facts.offsets_m, start=1):
        every[car_body_name(k)] = {"train_speed": speed, "pantograph_start_position": facts.start_m - offset,
                                   **(car_parameters or {})}
        every[tunnel_name(k)] = {"train_speed": speed, **(aero_parameters or {})}
    unknown = [name for name in components if name not in every]
    if unknown:
        raise KeyError(f"no component {', '.join(map(repr, unknown))} in the coupling of {facts.pantographs} "
                       f"pantograph(s) (there are {', '.join(every)})")
    return {name: every[name] for name in components}
