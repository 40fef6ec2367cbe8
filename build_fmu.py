"""Build catsim's FMUs: ``python build_fmu.py [--dest dist] [--scenario FILE]``.

Writes ``dist/CatenaryPantograph.fmu`` (catsim_core packed inside) and the two example FMUs of
``co_sim_examples/``, ``dist/CarBody.fmu`` and ``dist/TunnelAero.fmu``.

CatenaryPantograph's variables follow a scenario (``--scenario``, default the bundled EN 50318:2002 line):
its pantographs (``pan1``, ``pan2``, ...) and OCLs (``pan1.<OCL>.contact_force`` ...). The build loads the
scenario, builds its model and packs the layout (``catsim_fmu_layout.json``) and the scenario file itself
(``catsim_default_scenario.toml``, the default of the ``scenario`` parameter) into the FMU's resources.

pythonfmu packs the sources; a post-build step then makes each modelDescription.xml honest (pythonfmu writes
none of this):

- a deterministic GUID, the hash of the packaged sources, and no generationDateAndTime;
- UnitDefinitions and ``unit`` (plus min, max, nominal where given) on every Real;
- ModelStructure: Outputs with their direct input dependencies, InitialUnknowns for the calculated outputs;
- a DefaultExperiment fitting the build's scenario: start 0, stop = the time the leading pantograph needs
  from ``start_m`` to ``end_m`` at the default speed (300 km/h), step = the scenario's time step.

The zip entries are written in sorted order with a fixed date, so a rebuild of unchanged sources gives an
identical file. The pythonfmu binary never reads modelDescription.xml, so the rewrite is safe.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import shutil
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
FMU_SRC = ROOT / "fmu_src"
EXAMPLES = ROOT / "co_sim_examples"
COMMON = FMU_SRC / "catsim_fmi_common.py"
REQUIREMENTS = FMU_SRC / "catsim_fmu_requirements.py"
DEFECTS = FMU_SRC / "catsim_pythonfmu_defects.py"
SHARED = (DEFECTS, REQUIREMENTS, COMMON)
"""Packed into every FMU: what each entry module does first (pythonfmu's defects, the host check), and the
slave template."""

# SI base-unit exponents of every unit the FMUs use (FMI 2.0 BaseUnit attributes)
UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "s": {"s": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.s2/m2": {"kg": 1, "m": -1},
    "K": {"K": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "1": {},
}

ZIP_DATE = (2020, 1, 1, 0, 0, 0)


CATENARY = FMU_SRC / "catsim_catenary_pantograph_fmu.py"


def default_scenario() -> Path:
    """The bundled EN 50318:2002 scenario, the default of ``--scenario``."""
    return ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml"


def default_experiment(scenario: Path) -> dict[str, str]:
    """Start, stop and step of the scenario's passage at its own speed (a standing train: 10 s)."""
    _core_on_path()
    from catsim_core.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # said once, by scenario_layout
        sc = load_scenario(scenario)
    speed = sc.operation.speed_m_s
    stop = (sc.operation.end_m - sc.operation.start_m) / speed if speed > 0 else STANDING_STOP_TIME_S
    return {"startTime": "0.0", "stopTime": repr(round(stop, 9)), "stepSize": repr(sc.solver.time_step_s)}


STANDING_STOP_TIME_S = 10.0


def _core_on_path() -> None:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))


def _entry_module(entry: Path):
    """An entry module (the builder has imported it already)."""
    for folder in (FMU_SRC, entry.parent):
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    return importlib.import_module(entry.stem)


def _load_specs(entry: Path, layout=None):
    """The variables of an entry module: ``variables(layout)`` of CatenaryPantograph, else ``VARIABLES``."""
    module = _entry_module(entry)
    return module.VARIABLES if layout is None else module.variables(layout)


def scenario_layout(scenario: Path):
    """The CatenaryPantograph layout of ``scenario``: its model's pantographs, OCLs and parameter values.

    The loader's and the model's warnings (a speed near the wave speed, ...) are printed as one line each.
    """
    _core_on_path()
    from catsim_core.model import build_model
    from catsim_core.scenario import load_scenario

    layout_cls = _entry_module(CATENARY).Layout
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = load_scenario(scenario)
        layout = layout_cls.of_model(loaded, build_model(loaded), source=scenario.name)
    for w in caught:
        print(f"build_fmu: warning: {scenario}: {w.message}", file=sys.stderr)
    return layout


def _stage_layout(tmp: Path, scenario: Path):
    """The layout and the scenario, staged as resources; returns the layout and the staged files.

    The scenario is staged resolved: a ``base`` it starts from (a shipped name or a file beside it) is merged
    in, so the bundled copy needs no other file.
    """
    _core_on_path()
    from catsim_core.params import dump_toml
    from catsim_core.scenario import scenario_table

    module = _entry_module(CATENARY)
    layout = scenario_layout(scenario)
    folder = tmp / "layout"
    folder.mkdir()
    (folder / module.LAYOUT_FILE).write_text(layout.to_json(), encoding="utf-8")
    table, data = _staged_data_files(scenario_table(scenario), folder)
    resolved = f"# {scenario.name}, resolved by build_fmu.py (its base merged in)\n" + dump_toml(table)
    (folder / module.DEFAULT_SCENARIO_FILE).write_text(resolved, encoding="utf-8")
    return layout, [folder / module.LAYOUT_FILE, folder / module.DEFAULT_SCENARIO_FILE, *data]


def _staged_data_files(table: dict, folder: Path) -> tuple[dict, list[Path]]:
    """The data files a resolved scenario names (:func:`catsim_core.scenario.data_file_slots`: a measured
    line's file, a 3D pantograph's parameter file; absolute after :func:`catsim_core.scenario.scenario_table`)
    copied into ``folder`` as ``catsim_<kind>_<k>_<name>``, and the table naming those copies, which sit beside
    the bundled scenario in the FMU's resources."""
    from catsim_core.scenario import data_file_slots

    staged = []
    for kind, k, holder, key in data_file_slots(table):
        source = Path(holder[key])
        target = folder / f"catsim_{kind}_{k}_{source.name}"
        shutil.copyfile(source, target)
        holder[key] = target.name
        staged.append(target)
    return table, staged


def _stage_core(tmp: Path) -> Path:
    """A clean copy of catsim_core (sources and bundled scenarios, no caches)."""
    dest = tmp / "catsim_core"
    shutil.copytree(ROOT / "catsim_core", dest, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def build(entry: Path, dest_dir: Path, *, with_core: bool, scenario: Path | None = None) -> Path:
    """Build one FMU from ``entry`` with pythonfmu and post-process its model description.

    ``with_core``: CatenaryPantograph, with catsim_core and the layout of ``scenario`` (default: the
    bundled EN 50318 line) packed in.
    """
    from pythonfmu import FmuBuilder

    if str(FMU_SRC) not in sys.path:
        sys.path.insert(0, str(FMU_SRC))  # the SHARED modules, imported by every entry module
    scenario = Path(scenario) if scenario is not None else default_scenario()
    with tempfile.TemporaryDirectory(prefix="catsim_fmu_") as tmp:
        project = list(SHARED)
        layout = None
        if with_core:
            project.append(_stage_core(Path(tmp)))
            layout, staged = _stage_layout(Path(tmp), scenario)
            project += staged
        raw = FmuBuilder.build_FMU(entry, dest=Path(tmp) / "raw", project_files=project,
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True,
                                   canHandleVariableCommunicationStepSize=True, needsExecutionTool=True)
        out = dest_dir / raw.name
        _postprocess(raw, out, _load_specs(entry, layout), scenario)
    return out


def _postprocess(raw: Path, out: Path, specs, scenario: Path) -> None:
    with zipfile.ZipFile(raw) as z:
        entries = {info.filename: z.read(info) for info in z.infolist() if not info.is_dir()}
    sources = hashlib.sha256()
    for name in sorted(entries):
        if name != "modelDescription.xml":
            sources.update(name.encode() + b"\0" + entries[name] + b"\0")
    digest = sources.hexdigest()
    guid = "{" + f"{digest[:8]}-{digest[8:12]}-{digest[12:16]}-{digest[16:20]}-{digest[20:32]}" + "}"
    entries["modelDescription.xml"] = _rewrite_xml(entries["modelDescription.xml"], specs, guid, scenario)
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, entries[name])


def _rewrite_xml(xml: bytes, specs, guid: str, scenario: Path) -> bytes:
    """pythonfmu's modelDescription.xml made honest (see the module docstring), pretty-printed without blank
    lines: the GUID, UnitDefinitions, the DefaultExperiment of ``scenario``, the Reals' attributes from
    ``specs`` and the ModelStructure."""
    root = ET.fromstring(xml)
    root.attrib.pop("generationDateAndTime", None)
    root.set("guid", guid)
    _insert_unit_definitions(root, specs)
    _replace_default_experiment(root, scenario)
    index = _describe_variables(_child(root, "ModelVariables"), specs)
    _write_model_structure(_child(root, "ModelStructure"), specs, index)
    text = parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(line for line in text.splitlines() if line.strip()) + b"\n"


def _insert_unit_definitions(root: ET.Element, specs) -> None:
    """UnitDefinitions of every unit of a Real in ``specs``, right after CoSimulation (FMI 2.0 schema order);
    SystemExit for a Real without unit or a unit missing from UNITS."""
    used = sorted({s.unit for s in specs if s.kind == "Real"})
    missing = [u for u in used if u not in UNITS]
    if missing or "" in used:
        raise SystemExit(f"build_fmu: no unit definition for {missing or 'a Real without unit'}")
    units = ET.Element("UnitDefinitions")
    for u in used:
        ET.SubElement(ET.SubElement(units, "Unit", name=u), "BaseUnit", {k: str(v) for k, v in UNITS[u].items()})
    children = list(root)
    cs_index = [c.tag for c in children].index("CoSimulation")
    root.insert(cs_index + 1, units)


def _replace_default_experiment(root: ET.Element, scenario: Path) -> None:
    """The DefaultExperiment of ``scenario`` (:func:`default_experiment`) instead of pythonfmu's, before
    ModelVariables."""
    old = root.find("DefaultExperiment")
    if old is not None:
        root.remove(old)
    tags = [c.tag for c in root]
    de = ET.Element("DefaultExperiment", default_experiment(scenario))
    root.insert(tags.index("ModelVariables"), de)


def _describe_variables(variables: ET.Element, specs) -> dict[str, int]:
    """Give each Real (and Integer: min, max) of ModelVariables its spec's attributes; returns each variable's
    index (from 1) by name."""
    by_name = {s.name: s for s in specs}
    index: dict[str, int] = {}
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        name = sv.get("name", "")
        index[name] = i
        spec = by_name[name]
        real = sv.find("Real")
        if real is not None:
            _describe_real(real, spec)
        integer = sv.find("Integer")
        if integer is not None:
            for attr in ("min", "max"):
                if getattr(spec, attr) is not None:
                    integer.set(attr, str(int(getattr(spec, attr))))
    return index


def _describe_real(real: ET.Element, spec) -> None:
    """A Real's unit, min, max, nominal and relativeQuantity from its spec; its start written as a float."""
    real.set("unit", spec.unit)
    for attr in ("min", "max", "nominal"):
        value = getattr(spec, attr)
        if value is not None:
            real.set(attr, repr(float(value)))
    if spec.relative:
        real.set("relativeQuantity", "true")
    start = real.get("start")
    if start is not None:
        real.set("start", repr(float(start)))


def _write_model_structure(structure: ET.Element, specs, index: dict[str, int]) -> None:
    """ModelStructure rewritten: the outputs with the indices of their direct dependencies, and as
    InitialUnknowns in index order."""
    for child in list(structure):
        structure.remove(child)
    outputs = [s for s in specs if s.causality == "output"]
    out_node = ET.SubElement(structure, "Outputs")
    for s in outputs:
        deps = " ".join(str(index[d]) for d in s.depends_on)
        ET.SubElement(out_node, "Unknown", index=str(index[s.name]), dependencies=deps)
    init_node = ET.SubElement(structure, "InitialUnknowns")
    for s in sorted(outputs, key=lambda s: index[s.name]):
        # no dependencies attribute: may depend on every parameter and input (FMI 2.0, 2.2.8)
        ET.SubElement(init_node, "Unknown", index=str(index[s.name]))


def _child(root: ET.Element, tag: str) -> ET.Element:
    """The ``tag`` child of the modelDescription pythonfmu wrote (it always writes it)."""
    node = root.find(tag)
    if node is None:
        raise SystemExit(f"build_fmu: pythonfmu wrote no {tag} into modelDescription.xml")
    return node


FMUS = (
    (CATENARY, True),
    (EXAMPLES / "catsim_example_car_body_fmu.py", False),
    (EXAMPLES / "catsim_example_tunnel_aero_fmu.py", False),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", default=str(ROOT / "dist"), help="output folder (default: dist/)")
    parser.add_argument("--only", choices=["catenary", "examples"], help="build only these")
    parser.add_argument("--scenario", type=Path, default=default_scenario(),
                        help="scenario TOML whose pantographs and OCLs CatenaryPantograph's variables follow "
                             "(default: the bundled EN 50318:2002 line)")
    args = parser.parse_args(argv)
    dest = Path(args.dest)
    for entry, with_core in FMUS:
        if args.only == "catenary" and not with_core or args.only == "examples" and with_core:
            continue
        if not entry.exists():
            continue
        try:
            print(build(entry, dest, with_core=with_core, scenario=args.scenario))
        except ValueError as err:  # the scenario loader's ParameterError, a layout that gives no FMI names
            raise SystemExit(f"build_fmu: {args.scenario}: {err}") from None
    return 0


if __name__ == "__main__":
    sys.exit(main())
