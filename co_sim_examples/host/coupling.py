"""The coupling table of the example co-simulation, shared by the fmpy master, the SSP writer and libcosim.

Three components, named as in the SSP and the masters' results::

    car_body.pan_base.{dx,dy,dz,vz,roll,pitch,yaw} -> catenary.pan1.base.{...}
    tunnel_aero.lift                               -> catenary.pan1.aero_lift
    catenary.pan1.position                         -> tunnel_aero.position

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
CATSIM_OUT = ("pan1.contact_force", "pan1.contact_height", "pan1.panhead_height", "pan1.gap", "pan1.position",
              "pan1.base_force.z")
"""The catenary's Real outputs the masters record."""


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


COMPONENTS: tuple[Component, ...] = (
    Component("catenary", "CatenaryPantograph.fmu", "catsim", CATSIM_OUT, ("pan1.in_contact",)),
    Component("car_body", "CarBody.fmu", "car", tuple(f"pan_base.{b}" for b in BASE), exposed=("body.z",)),
    Component("tunnel_aero", "TunnelAero.fmu", "aero", ("lift",)),
)
"""The components in the order the fmpy master steps and records them."""

CONNECTIONS: tuple[Connection, ...] = (
    *(Connection("car_body", f"pan_base.{b}", "catenary", f"pan1.base.{b}") for b in BASE),
    Connection("tunnel_aero", "lift", "catenary", "pan1.aero_lift"),
    Connection("catenary", "pan1.position", "tunnel_aero", "position"),
)
"""Every transfer of a communication step; an input without a connection keeps its start value."""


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
    last_offset_m : float
        How far the last pantograph runs behind the first (m).
    """

    speed_m_s: float
    start_m: float
    end_m: float
    statistics_start_m: float
    statistics_end_m: float
    filter_cutoff_Hz: float
    time_step_s: float
    pantographs: int
    last_offset_m: float = 0.0

    def pan1_only(self) -> str | None:
        """The masters' note for a scenario of several pantographs (their coupling table has one car body and
        one tunnel lift, on pan1), or None."""
        if self.pantographs < 2:
            return None
        return (f"the scenario has {self.pantographs} pantographs: this master couples the car body's base motion "
                "and the tunnel's lift to pan1 only (the others run with their base at rest and no aerodynamic "
                "lift) and records pan1's outputs and statistics")

    def passage_time_s(self, speed_m_s: float | None = None) -> float:
        """Time (s) from ``start_m`` to ``end_m`` at ``speed_m_s`` (default: the scenario's speed)."""
        return (self.end_m - self.start_m) / (self.speed_m_s if speed_m_s is None else speed_m_s)


_FACTS_CODE = """
import json, sys
from catsim_core.scenario import load_scenario
sc = load_scenario(sys.argv[1])
op, out = sc.operation, sc.output
print(json.dumps({"speed_m_s": op.speed_m_s, "start_m": op.start_m, "end_m": op.end_m,
                  "statistics_start_m": out.statistics_start_m, "statistics_end_m": out.statistics_end_m,
                  "filter_cutoff_Hz": out.filter_cutoff_Hz, "time_step_s": sc.solver.time_step_s,
                  "pantographs": len(sc.pantographs), "last_offset_m": max(p.offset_m for p in sc.pantographs)}))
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
    return ScenarioFacts(**json.loads(run.stdout))


def component_parameters(facts: ScenarioFacts, scenario: str | Path | None = None, *,
                         speed_m_s: float | None = None, car_parameters: Mapping | None = None,
                         aero_parameters: Mapping | None = None,
                         components: Iterable[str] = ("catenary", "car_body", "tunnel_aero"),
                         ) -> dict[str, dict]:
    """The parameter values a master sets, per component (the fmpy master's and the SSP's parameter sets).

    All three get the train speed; the catenary the scenario (an absolute path: the FMU reads it from the
    file system; empty: the scenario it was built from, :func:`master_scenario`); the car body the pantograph's
    start position.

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
        The components there are.

    Returns
    -------
    dict
        Component name -> {FMI name: value}, in the order of ``components``.
    """
    speed = facts.speed_m_s if speed_m_s is None else float(speed_m_s)
    every = {
        "catenary": {"scenario": str(Path(scenario).resolve()) if scenario else "", "train_speed": speed},
        "car_body": {"train_speed": speed, "pantograph_start_position": facts.start_m, **(car_parameters or {})},
        "tunnel_aero": {"train_speed": speed, **(aero_parameters or {})},
    }
    return {name: every[name] for name in components}
