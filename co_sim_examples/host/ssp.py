"""The coupling table as an SSP 1.0 archive, for masters other than the fmpy loop (libcosim reads it).

``python -m co_sim_examples.host.ssp [--out co_sim_examples/cosim.ssp]`` writes ``cosim.ssp``: a zip with
``SystemStructure.ssd`` and the three FMUs under ``resources/`` (``CatenaryPantograph.fmu``, ``CarBody.fmu``,
``TunnelAero.fmu``, taken from ``dist/``; ``python build_fmu.py`` first). The SSD holds

- the components of :data:`~co_sim_examples.host.coupling.COMPONENTS` (``catenary``, ``car_body`` and
  ``tunnel_aero``, the instance names of run_cosim.py), with a connector for every coupled variable and for
  the recorded and exposed outputs, typed and with the units of the FMUs' modelDescription.xml;
- the connections of :data:`~co_sim_examples.host.coupling.CONNECTIONS`::

      car_body.pan_base.{dx,dy,dz,vz,roll,pitch,yaw} -> catenary.pan1.base.{...}
      tunnel_aero.lift                               -> catenary.pan1.aero_lift
      catenary.pan1.position                         -> tunnel_aero.position

- for a scenario of several pantographs, a car body and a tunnel instance for each further one
  (``car_body_2``, ``tunnel_aero_2``, ... of the same two FMUs; :func:`~co_sim_examples.host.coupling.coupling`),
  coupled to its ``pan<k>``;
- the parameter values the fmpy master sets (:func:`~co_sim_examples.host.coupling.component_parameters`:
  ``scenario``, ``train_speed`` on all three, the car body's and tunnel's extra parameters) as an inline
  ``ssv:ParameterSet`` per component;
- a ``DefaultExperiment`` (start 0, stop) with the OSP annotation ``osp:FixedStepAlgorithm`` of the 1 ms
  communication step (``baseStepSize`` in s), which libcosim reads; other tools ignore it.

It validates against the SSP 1.0 schemas (those fmpy ships; a test checks it). The archive is deterministic:
fixed entry order and dates, floats written with ``repr`` (exact round trip), so the same inputs give a
byte-identical file. A ``scenario`` is written as an absolute path (the FMU reads it from the file system,
not from the archive); without one the FMU uses the scenario it was built from.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.etree import ElementTree as ET

from co_sim_examples.host.coupling import (
    COMPONENTS,
    CONNECTIONS,
    DIST,
    ROOT,
    Component,
    Connection,
    ScenarioError,
    component_parameters,
    pantographs_of,
    scenario_facts,
)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
ZIP_DATE = (2020, 1, 1, 0, 0, 0)

def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _num(value: float) -> str:
    """A float as the shortest text that reads back to the same double."""
    return repr(float(value))


def _model_variables(fmu: Path) -> tuple[dict[str, dict], dict[str, dict[str, int]]]:
    """Variables (type, causality, unit) and unit definitions (SI base-unit exponents) of an FMU."""
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    units = {}
    for u in root.iterfind("UnitDefinitions/Unit"):
        base = u.find("BaseUnit")
        units[u.get("name", "")] = {} if base is None else {k: int(v) for k, v in base.attrib.items()
                                                         if k not in ("factor", "offset")}
    variables = {}
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        typ = next(iter(sv))
        variables[sv.get("name", "")] = {"type": typ.tag, "causality": sv.get("causality", "local"),
                                         "unit": typ.get("unit")}
    return variables, units


def connectors(comp: Component, connections: Iterable[Connection] = CONNECTIONS) -> list[str]:
    """The SSD connectors of ``comp``: the starts of its connections, their ends, then its recorded and exposed
    outputs not among them."""
    connections = tuple(connections)
    names = [c.start_connector for c in connections if c.start_element == comp.name]
    names += [c.end_connector for c in connections if c.end_element == comp.name]
    return names + [n for n in (*comp.recorded, *comp.recorded_boolean, *comp.exposed) if n not in names]


def system_structure(fmu_dir: str | Path = DIST, parameters: Mapping[str, Mapping] | None = None, *,
                     start_time_s: float = 0.0, stop_time_s: float | None = None, step_s: float = 1e-3,
                     name: str = "catsim_cosim", components: Iterable[Component] = COMPONENTS,
                     connections: Iterable[Connection] = CONNECTIONS) -> bytes:
    """``SystemStructure.ssd`` (UTF-8 XML) of the coupling.

    Parameters
    ----------
    fmu_dir : path
        Folder with the components' FMUs (their modelDescription.xml gives the connectors' types and units).
    parameters : mapping, optional
        Component name -> {FMI name: value}, as from
        :func:`~co_sim_examples.host.coupling.component_parameters`; none if omitted.
    start_time_s, stop_time_s, step_s : float
        The DefaultExperiment and its fixed communication step.

    Raises
    ------
    KeyError
        A connector or parameter the FMU does not have.
    ValueError
        A connector that is neither an input, an output nor a parameter of the FMU.
    """
    fmu_dir, components, connections = Path(fmu_dir), tuple(components), tuple(connections)
    parameters = parameters or {}
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    info = {c.name: _model_variables(fmu_dir / c.fmu) for c in components}

    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {
        "name": name, "description": "CatenaryPantograph coupled to the CarBody and TunnelAero example FMUs "
                                     "(co_sim_examples/run_cosim.py)"})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for comp in components:
        el = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": comp.name, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{comp.fmu}",
            "implementation": "CoSimulation"})
        variables = info[comp.name][0]
        used_units |= _connectors(el, comp, connectors(comp, connections), variables)
        values = parameters.get(comp.name) or {}
        if values:
            used_units |= _parameter_set(el, comp, values, variables)
    connections_el = ET.SubElement(system, _q("ssd", "Connections"))
    for c in connections:
        ET.SubElement(connections_el, _q("ssd", "Connection"), {
            "startElement": c.start_element, "startConnector": c.start_connector, "endElement": c.end_element,
            "endConnector": c.end_connector})

    unit_defs: dict[str, dict[str, int]] = {}
    for comp in components:
        unit_defs.update(info[comp.name][1])
    units = ET.SubElement(root, _q("ssd", "Units"))
    for u in sorted(used_units):
        unit = ET.SubElement(units, _q("ssc", "Unit"), {"name": u})
        ET.SubElement(unit, _q("ssc", "BaseUnit"), {k: str(v) for k, v in unit_defs.get(u, {}).items()})

    exp = {"startTime": _num(start_time_s)}
    if stop_time_s is not None:
        exp["stopTime"] = _num(stop_time_s)
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), exp)
    annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": "com.opensimulationplatform"})
    algorithm = ET.SubElement(annotation, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": _num(step_s)})

    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _connectors(el: ET.Element, comp: Component, names: list[str], variables: dict[str, dict]) -> set[str]:
    """The component's ``Connectors``, typed as in its FMU; returns the units they use."""
    used: set[str] = set()
    connectors_el = ET.SubElement(el, _q("ssd", "Connectors"))
    for n in names:
        var = variables.get(n)
        if var is None:
            raise KeyError(f"{comp.fmu} has no variable {n!r}")
        kind = var["causality"]
        if kind not in ("input", "output", "parameter"):
            raise ValueError(f"{comp.fmu}: {n} has causality {kind!r}, not a connector kind")
        con = ET.SubElement(connectors_el, _q("ssd", "Connector"), {"name": n, "kind": kind})
        attrs = {"unit": var["unit"]} if var["type"] == "Real" and var["unit"] else {}
        used.update(attrs.values())
        ET.SubElement(con, _q("ssc", var["type"]), attrs)
    return used


def _parameter_set(el: ET.Element, comp: Component, values: Mapping, variables: dict[str, dict]) -> set[str]:
    """The component's inline ``ssv:ParameterSet`` of ``values``; returns the units it uses."""
    used: set[str] = set()
    bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
    binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
    pvalues = ET.SubElement(binding, _q("ssd", "ParameterValues"))
    pset = ET.SubElement(pvalues, _q("ssv", "ParameterSet"), {"version": "1.0", "name": "initialValues"})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for pname, value in values.items():
        var = variables.get(pname)
        if var is None or var["causality"] != "parameter":
            raise KeyError(f"{comp.fmu} has no parameter {pname!r}")
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        if var["type"] == "Real":
            attrs = {"value": _num(value)}
            if var["unit"]:
                attrs["unit"] = var["unit"]
                used.add(var["unit"])
            ET.SubElement(p, _q("ssv", "Real"), attrs)
        elif var["type"] == "String":
            ET.SubElement(p, _q("ssv", "String"), {"value": str(value)})
        elif var["type"] == "Boolean":
            ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
        else:
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
    return used


def write_ssp(dest: str | Path, fmu_dir: str | Path = DIST, scenario: str | Path | None = None, *,
              speed_m_s: float | None = None, car_parameters: Mapping | None = None,
              aero_parameters: Mapping | None = None, start_time_s: float = 0.0, stop_time_s: float | None = None,
              step_s: float = 1e-3) -> Path:
    """Write the SSP archive of the coupling with the parameters run_cosim.run sets for these arguments.

    Parameters
    ----------
    dest : path
        The archive to write (its folder is made).
    fmu_dir : path
        Folder with the three FMUs, copied into the archive.
    scenario : path, optional
        The catenary's scenario; default: the one the catenary FMU was built from.
    speed_m_s : float, optional
        Default: the scenario's.
    car_parameters, aero_parameters : mapping, optional
        Further parameters of the car body and of the tunnel.
    stop_time_s : float, optional
        Only for the DefaultExperiment; default: the whole passage of the scenario.
    step_s : float
        The fixed communication step.

    Returns
    -------
    Path
        ``dest``.
    """
    fmu_dir, dest = Path(fmu_dir), Path(dest)
    facts = scenario_facts(scenario, fmu_dir)
    speed = facts.speed_m_s if speed_m_s is None else float(speed_m_s)
    if stop_time_s is None:
        stop_time_s = facts.passage_time_s(speed)
    catenary_vars = _model_variables(fmu_dir / "CatenaryPantograph.fmu")[0]
    built_for = pantographs_of(catenary_vars)
    if built_for != facts.pantographs:
        raise ScenarioError(f"the scenario has {facts.pantographs} pantograph(s) but {fmu_dir / 'CatenaryPantograph.fmu'} "
                            f"was built for {built_for}; rebuild it with build_fmu.py --scenario FILE")
    components, connections = facts.coupling()  # a car body and a tunnel per pantograph
    params = component_parameters(facts, scenario, speed_m_s=speed, car_parameters=car_parameters,
                                  aero_parameters=aero_parameters, components=[c.name for c in components])
    ssd = system_structure(fmu_dir, params, start_time_s=start_time_s, stop_time_s=stop_time_s, step_s=step_s,
                           components=components, connections=connections)
    dest.parent.mkdir(parents=True, exist_ok=True)
    entries = [("SystemStructure.ssd", ssd)]
    # one copy of each FMU, whatever the instances of it
    entries += [(f"resources/{f}", (fmu_dir / f).read_bytes()) for f in sorted({c.fmu for c in components})]
    with zipfile.ZipFile(dest, "w") as zf:
        for arcname, data in entries:
            zi = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
            zi.external_attr = 0o644 << 16
            # the FMUs are zips already: store them
            zi.compress_type = zipfile.ZIP_DEFLATED if arcname.endswith(".ssd") else zipfile.ZIP_STORED
            zf.writestr(zi, data)
    return dest


def main(argv: list[str] | None = None) -> int:
    from co_sim_examples.host.coupling import missing_fmus
    from co_sim_examples.run_cosim import stop_time_argument

    parser = argparse.ArgumentParser(description="write the SSP of the catsim three-FMU co-simulation")
    parser.add_argument("--out", default=str(ROOT / "co_sim_examples" / "cosim.ssp"),
                        help="the archive to write (default: co_sim_examples/cosim.ssp)")
    parser.add_argument("--fmu-dir", default=str(DIST), help="folder with the three FMUs (default: dist/)")
    parser.add_argument("--scenario", help="scenario TOML (default: the one the catenary FMU was built from; "
                                           "the bundled EN 50318 line for a default build)")
    parser.add_argument("--stop-time", type=stop_time_argument,
                        help="DefaultExperiment stop time (s); default: the passage")
    args = parser.parse_args(argv)
    # before the archive: each would end in a traceback from deep in the writer
    missing = missing_fmus(args.fmu_dir)
    if missing:
        parser.error(f"not found: {', '.join(missing)} (build the FMUs with build_fmu.py, or give --fmu-dir)")
    if Path(args.out).is_dir():
        parser.error(f"--out {args.out}: is a folder; give the archive's file name (e.g. {Path(args.out) / 'cosim.ssp'})")
    if args.scenario and not Path(args.scenario).is_file():
        parser.error(f"--scenario {args.scenario}: no such file")
    try:
        print(f"wrote {write_ssp(args.out, args.fmu_dir, args.scenario, stop_time_s=args.stop_time)}")
    except ScenarioError as err:  # the loader's message, or a scenario that does not fit the FMU
        print(f"ssp: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
