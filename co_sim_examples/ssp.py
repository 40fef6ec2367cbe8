"""The coupling of :mod:`co_sim_examples.run_cosim` as an SSP 1.0 archive, for masters other than the fmpy loop.

``python co_sim_examples/ssp.py [--out co_sim_examples/cosim.ssp]`` writes ``cosim.ssp``: a zip with
``SystemStructure.ssd`` and the three FMUs under ``resources/`` (``CatenaryPantograph.fmu``, ``CarBody.fmu``,
``TunnelAero.fmu``, taken from ``dist/``; ``python build_fmu.py`` first). The SSD holds

- the components ``catenary``, ``car_body`` and ``tunnel_aero`` (the instance names of run_cosim.py), with a
  connector for every coupled variable and for the recorded outputs, typed and with the units of the FMUs'
  modelDescription.xml;
- the connections of run_cosim.py::

      car_body.pan_base.{dx,dy,dz,vz,roll,pitch,yaw} -> catenary.pan1.base.{...}
      tunnel_aero.lift                               -> catenary.pan1.aero_lift
      catenary.pan1.position                         -> tunnel_aero.position

- the parameter values run_cosim.run sets (``scenario``, ``train_speed`` on all three, the car body's and
  tunnel's extra parameters) as an inline ``ssv:ParameterSet`` per component;
- a ``DefaultExperiment`` (start 0, stop) with the OSP annotation ``osp:FixedStepAlgorithm`` of the 1 ms
  communication step (``baseStepSize`` in s), which libcosim reads; other tools ignore it.

It validates against the SSP 1.0 schemas (those fmpy ships; a test checks it). The archive is deterministic:
fixed entry order and dates, floats written with ``repr`` (exact round trip), so the same inputs give a
byte-identical file. A ``scenario`` is written as an absolute path (the FMU reads it from the file system,
not from the archive); without one the FMU uses its bundled EN 50318 line.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from co_sim_examples.coupling import BASE, CATSIM_OUT, DIST, ROOT, scenario_facts

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
ZIP_DATE = (2020, 1, 1, 0, 0, 0)

# component name -> FMU file (the instance names of run_cosim.py)
COMPONENTS = {"catenary": "CatenaryPantograph.fmu", "car_body": "CarBody.fmu", "tunnel_aero": "TunnelAero.fmu"}

# (start element, start connector, end element, end connector), in run_cosim.py's order
CONNECTIONS: tuple[tuple[str, str, str, str], ...] = (
    *(("car_body", f"pan_base.{b}", "catenary", f"pan1.base.{b}") for b in BASE),
    ("tunnel_aero", "lift", "catenary", "pan1.aero_lift"),
    ("catenary", "pan1.position", "tunnel_aero", "position"),
)

# connectors beyond the connected ones: the outputs a master records
RECORDED = {"catenary": (*CATSIM_OUT, "pan1.in_contact"), "car_body": ("body.z",), "tunnel_aero": ()}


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


def system_parameters(scenario: str | Path | None = None, *, speed_m_s: float = 300.0 / 3.6,
                      car_parameters: dict | None = None, aero_parameters: dict | None = None) -> dict[str, dict]:
    """The parameter values run_cosim.run sets, per component (the same dictionaries)."""
    return {
        "catenary": {"scenario": str(Path(scenario).resolve()) if scenario else "", "train_speed": speed_m_s},
        "car_body": {"train_speed": speed_m_s, **(car_parameters or {})},
        "tunnel_aero": {"train_speed": speed_m_s, **(aero_parameters or {})},
    }


def system_structure(fmu_dir: str | Path = DIST, parameters: dict[str, dict] | None = None, *,
                     start_time_s: float = 0.0, stop_time_s: float | None = None, step_s: float = 1e-3,
                     name: str = "catsim_cosim") -> bytes:
    """``SystemStructure.ssd`` (UTF-8 XML) of the coupling; ``parameters`` as from :func:`system_parameters`."""
    fmu_dir = Path(fmu_dir)
    parameters = system_parameters() if parameters is None else parameters
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    info = {c: _model_variables(fmu_dir / f) for c, f in COMPONENTS.items()}

    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {
        "name": name, "description": "CatenaryPantograph coupled to the CarBody and TunnelAero example FMUs "
                                     "(co_sim_examples/run_cosim.py)"})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for comp, fmu in COMPONENTS.items():
        variables = info[comp][0]
        el = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": comp, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{fmu}",
            "implementation": "CoSimulation"})
        names = [c[1] for c in CONNECTIONS if c[0] == comp] + [c[3] for c in CONNECTIONS if c[2] == comp]
        names += [n for n in RECORDED[comp] if n not in names]
        connectors = ET.SubElement(el, _q("ssd", "Connectors"))
        for n in names:
            var = variables.get(n)
            if var is None:
                raise KeyError(f"{fmu} has no variable {n!r}")
            kind = var["causality"]
            if kind not in ("input", "output", "parameter"):
                raise ValueError(f"{fmu}: {n} has causality {kind!r}, not a connector kind")
            con = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": n, "kind": kind})
            attrs = {"unit": var["unit"]} if var["type"] == "Real" and var["unit"] else {}
            used_units.update(attrs.values())
            ET.SubElement(con, _q("ssc", var["type"]), attrs)
        values = parameters.get(comp) or {}
        if values:
            bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            pvalues = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(pvalues, _q("ssv", "ParameterSet"), {"version": "1.0", "name": "initialValues"})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in values.items():
                var = variables.get(pname)
                if var is None or var["causality"] != "parameter":
                    raise KeyError(f"{fmu} has no parameter {pname!r}")
                p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
                if var["type"] == "Real":
                    attrs = {"value": _num(value)}
                    if var["unit"]:
                        attrs["unit"] = var["unit"]
                        used_units.add(var["unit"])
                    ET.SubElement(p, _q("ssv", "Real"), attrs)
                elif var["type"] == "String":
                    ET.SubElement(p, _q("ssv", "String"), {"value": str(value)})
                elif var["type"] == "Boolean":
                    ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
                else:
                    ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in CONNECTIONS:
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})

    unit_defs = {}
    for comp in COMPONENTS:
        unit_defs.update(info[comp][1])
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


def write_ssp(dest: str | Path, fmu_dir: str | Path = DIST, scenario: str | Path | None = None, *,
              speed_m_s: float | None = None, car_parameters: dict | None = None,
              aero_parameters: dict | None = None, start_time_s: float = 0.0, stop_time_s: float | None = None,
              step_s: float = 1e-3) -> Path:
    """Write the SSP archive of run_cosim.run's coupling with these arguments; returns ``dest``.

    ``stop_time_s`` only goes into the DefaultExperiment (default: the whole passage of the scenario).
    """
    fmu_dir, dest = Path(fmu_dir), Path(dest)
    facts = scenario_facts(scenario)
    speed_m_s = facts["speed_m_s"] if speed_m_s is None else speed_m_s
    if stop_time_s is None:
        stop_time_s = (facts["end_m"] - facts["start_m"]) / speed_m_s
    car_parameters = {"pantograph_start_position": facts["start_m"], **(car_parameters or {})}
    params = system_parameters(scenario, speed_m_s=speed_m_s, car_parameters=car_parameters,
                               aero_parameters=aero_parameters)
    ssd = system_structure(fmu_dir, params, start_time_s=start_time_s, stop_time_s=stop_time_s, step_s=step_s)
    dest.parent.mkdir(parents=True, exist_ok=True)
    entries = [("SystemStructure.ssd", ssd)]
    entries += [(f"resources/{f}", (fmu_dir / f).read_bytes()) for f in sorted(COMPONENTS.values())]
    with zipfile.ZipFile(dest, "w") as zf:
        for arcname, data in entries:
            zi = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
            zi.external_attr = 0o644 << 16
            # the FMUs are zips already: store them
            zi.compress_type = zipfile.ZIP_DEFLATED if arcname.endswith(".ssd") else zipfile.ZIP_STORED
            zf.writestr(zi, data)
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="write the SSP of the catsim three-FMU co-simulation")
    parser.add_argument("--out", default=str(ROOT / "co_sim_examples" / "cosim.ssp"))
    parser.add_argument("--fmu-dir", default=str(DIST))
    parser.add_argument("--scenario", help="scenario TOML (default: the FMU's bundled EN 50318 line)")
    parser.add_argument("--stop-time", type=float, help="DefaultExperiment stop time (s); default: the passage")
    args = parser.parse_args(argv)
    print(f"wrote {write_ssp(args.out, args.fmu_dir, args.scenario, stop_time_s=args.stop_time)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
