"""The co-simulation host package, co_sim_examples/host: coupling table, master schedule, SSP writer, FMU handle.

The table and the schedule are plain data, tested in this process. The SSP writer reads the FMUs' zips without
loading them (in this process too). Whatever loads an FMU runs in a fresh interpreter (tests/fmu_support.py
says why); the children import nothing of catsim_core.
"""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmu_support import ROOT, in_fresh_process

if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from co_sim_examples.host import coupling  # after ROOT is on the path
from co_sim_examples.host.coupling import (
    BASE,
    CATSIM_OUT,
    COMPONENTS,
    CONNECTIONS,
    Component,
    Connection,
    component,
    component_parameters,
)
from co_sim_examples.host.master import Transfer, schedule

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
SPEED = 300.0 / 3.6


# ------------------------------------------------------------------------------------------------ coupling table
def test_coupling_table_imports_no_fmi_library_and_no_core():
    """The table is read by masters before any FMU is loaded: importing it loads neither fmpy, pythonfmu,
    libcosimpy nor catsim_core (an FMU must bring its own copy)."""
    code = ("import sys; import co_sim_examples.host.coupling, co_sim_examples.host; "
            "print(sorted({m.split('.')[0] for m in sys.modules} "
            "& {'fmpy', 'pythonfmu', 'libcosimpy', 'catsim_core'}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_every_connection_starts_at_a_recorded_output_and_joins_two_components():
    names = [c.name for c in COMPONENTS]
    for con in CONNECTIONS:
        assert con.start_element in names and con.end_element in names and con.start_element != con.end_element
        assert con.start_connector in component(con.start_element).recorded, str(con)
    # each input is fed once
    ends = [(c.end_element, c.end_connector) for c in CONNECTIONS]
    assert len(ends) == len(set(ends))
    assert str(CONNECTIONS[-1]) == "catenary.pan1.position -> tunnel_aero.position"


def test_channels_are_prefix_dot_output_in_table_order():
    assert list(coupling.real_channels()) == [*(f"catsim.{n}" for n in CATSIM_OUT),
                                               *(f"car.pan_base.{b}" for b in BASE), "aero.lift"]
    assert coupling.real_channels()["aero.lift"] == ("tunnel_aero", "lift")


def test_unknown_component_names_those_there_are():
    with pytest.raises(KeyError, match="no component 'pantograph'.*catenary, car_body, tunnel_aero"):
        component("pantograph")


def test_connections_among_leaves_out_those_with_a_missing_end():
    kept = coupling.connections_among(["catenary", "tunnel_aero"])
    assert [str(c) for c in kept] == ["tunnel_aero.lift -> catenary.pan1.aero_lift",
                                      "catenary.pan1.position -> tunnel_aero.position"]
    assert coupling.connections_among(["catenary"]) == []


def test_component_parameters_give_the_speed_to_all_and_the_start_to_the_car_body(tmp_path):
    facts = coupling.ScenarioFacts(speed_m_s=50.0, start_m=30.0, end_m=130.0, statistics_start_m=40.0,
                                   statistics_end_m=120.0, filter_cutoff_Hz=20.0, time_step_s=1e-3, pantographs=1)
    assert facts.passage_time_s() == (130.0 - 30.0) / 50.0 and facts.passage_time_s(25.0) == 4.0
    scenario = tmp_path / "line.toml"
    params = component_parameters(facts, scenario, car_parameters={"mass": 3.0e4},
                                  aero_parameters={"train_speed": 1.0})
    assert list(params) == ["catenary", "car_body", "tunnel_aero"]
    assert params["catenary"] == {"scenario": str(scenario.resolve()), "train_speed": 50.0}
    assert params["car_body"] == {"train_speed": 50.0, "pantograph_start_position": 30.0, "mass": 3.0e4}
    assert params["tunnel_aero"] == {"train_speed": 1.0}  # the caller's values win
    bundled = component_parameters(facts, None, speed_m_s=10, components=["catenary"])
    assert bundled == {"catenary": {"scenario": "", "train_speed": 10.0}}


def test_two_pantographs_get_a_car_body_and_a_tunnel_each():
    """The coupling of a scenario with two pantographs: pan1's components and channels as with one, then
    ``car_body_2`` and ``tunnel_aero_2`` (channels ``car2.*``, ``aero2.lift``) coupled to pan2 as pan1's are."""
    assert coupling.coupling(1) == (COMPONENTS, CONNECTIONS)
    components, connections = coupling.coupling(2)
    assert [c.name for c in components] == ["catenary", "car_body", "tunnel_aero", "car_body_2", "tunnel_aero_2"]
    assert [c.prefix for c in components] == ["catsim", "car", "aero", "car2", "aero2"]
    assert components[0].recorded == (*CATSIM_OUT, *(n.replace("pan1.", "pan2.") for n in CATSIM_OUT))
    assert components[0].recorded_boolean == ("pan1.in_contact", "pan2.in_contact")
    assert connections[:len(CONNECTIONS)] == CONNECTIONS
    assert [str(c) for c in connections[len(CONNECTIONS):]] == [
        *(f"car_body_2.pan_base.{b} -> catenary.pan2.base.{b}" for b in BASE),
        "tunnel_aero_2.lift -> catenary.pan2.aero_lift", "catenary.pan2.position -> tunnel_aero_2.position"]
    channels = coupling.real_channels(components)
    assert channels["aero2.lift"] == ("tunnel_aero_2", "lift")
    assert channels["car2.pan_base.dz"] == ("car_body_2", "pan_base.dz")
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="pantographs = .*a whole number of at least 1"):
            coupling.coupling(bad)  # type: ignore[arg-type]


def test_the_schedule_of_two_pantographs_sets_all_the_catenarys_inputs_in_one_call():
    """Catenary (12 Real outputs, slots 0-11), then car body and tunnel of pan1 (12-19) and of pan2 (20-27): the
    catenary's 16 inputs come from consecutive slots, one fmi2SetReal; 5 steps and 9 transfers a step."""
    components, connections = coupling.coupling(2)
    plan = schedule(components, connections, feedthrough=["catenary"])
    sets = [t for t in plan.transfers() if t.function == "fmi2SetReal" and t.component == "catenary"]
    assert sets == [Transfer("fmi2SetReal", "catenary", tuple(
        f"pan{k}.{n}" for k in (1, 2) for n in (*(f"base.{b}" for b in BASE), "aero_lift")), 12)]
    assert Transfer("fmi2SetReal", "tunnel_aero_2", ("position",), 6 + CATSIM_OUT.index("pan1.position")) \
        in plan.transfers()
    assert len(plan.transfers()) + len(plan.order) == 14


def test_libcosim_observes_every_pantographs_channels_of_the_components_there_are():
    """run_libcosim takes the channels from the SSP run's slaves: a catenary with pan2's outputs has two
    pantographs' car bodies and tunnels observed."""
    from co_sim_examples.run_libcosim import CHANNELS, channels_of

    one = {"catenary": {"pan1.contact_force": 0}, "car_body": {}, "tunnel_aero": {}}
    assert channels_of(one) == CHANNELS
    two = {**one, "catenary": {"pan1.contact_force": 0, "pan2.contact_force": 1}, "car_body_2": {}, "tunnel_aero_2": {}}
    assert channels_of(two) == coupling.real_channels(coupling.coupling(2)[0])
    without = {k: v for k, v in two.items() if k != "tunnel_aero_2"}  # a component the SSP lacks: no channel
    assert set(channels_of(two)) - set(channels_of(without)) == {"aero2.lift"}


def test_each_car_body_starts_where_its_pantograph_does(tmp_path):
    """A trailing pantograph 100 m behind the first: its car body starts 100 m behind, on the same track; both
    car bodies take the same extra parameters, both tunnels theirs; a component the coupling lacks is named."""
    facts = coupling.ScenarioFacts(speed_m_s=50.0, start_m=130.0, end_m=300.0, statistics_start_m=150.0,
                                   statistics_end_m=200.0, filter_cutoff_Hz=20.0, time_step_s=1e-3, pantographs=2,
                                   offsets_m=(0.0, 100.0))
    assert facts.last_offset_m == 100.0
    names = [c.name for c in facts.coupling()[0]]
    params = component_parameters(facts, None, car_parameters={"mass": 3.0e4}, aero_parameters={"tunnel_start": 5.0},
                                  components=names)
    assert list(params) == names
    assert params["car_body"] == {"train_speed": 50.0, "pantograph_start_position": 130.0, "mass": 3.0e4}
    assert params["car_body_2"] == {"train_speed": 50.0, "pantograph_start_position": 30.0, "mass": 3.0e4}
    assert params["tunnel_aero"] == params["tunnel_aero_2"] == {"train_speed": 50.0, "tunnel_start": 5.0}
    with pytest.raises(KeyError, match="no component 'car_body_3' in the coupling of 2 pantograph"):
        component_parameters(facts, None, components=["catenary", "car_body_3"])


def test_scenario_facts_are_read_by_the_loader_and_a_bad_file_gives_its_message(tmp_path):
    """The +30 K scenario starts from the EN 50318 one (base = ...): its facts are that line's."""
    facts = coupling.scenario_facts(ROOT / "catsim_core" / "scenarios" / "en50318_2002_plus30K.toml")
    assert (facts.speed_m_s, facts.start_m, facts.end_m) == (pytest.approx(SPEED), 30.0, 570.0)
    assert (facts.statistics_start_m, facts.statistics_end_m, facts.pantographs) == (240.0, 360.0, 1)
    assert facts.offsets_m == (0.0,) and facts.last_offset_m == 0.0
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml").read_text()
                   .replace("speed_km_h = 300.0", "sped_km_h = 300.0"))
    with pytest.raises(ValueError, match="sped_km_h"):
        coupling.scenario_facts(bad)


def test_a_master_given_no_scenario_reads_the_one_the_catenary_fmu_was_built_from(tmp_path):
    """Without --scenario the masters read the FMU's build scenario (the one it runs with scenario = ""): before,
    they read the EN 50318 line while an FMU built from another ran its own (start 100 m at 250 km/h here); with
    no FMU in the folder, the EN 50318 line."""
    from fmu_support import build_fmus

    scenario = tmp_path / "mine.toml"
    scenario.write_text('base = "en50318_2002"\noperation.start_m = 100.0\noperation.speed_km_h = 250.0\n')
    dist = build_fmus(tmp_path / "dist", only="catenary", scenario=scenario)
    facts = coupling.scenario_facts(None, dist)
    assert (facts.start_m, facts.speed_m_s) == (100.0, pytest.approx(250.0 / 3.6))
    assert coupling.scenario_facts(None, tmp_path).start_m == 30.0  # no FMU there: the bundled line
    assert coupling.scenario_facts(scenario, None).start_m == 100.0
    # a measured line's data file is packed beside the scenario, which names it by its bare name
    measured = build_fmus(tmp_path / "measured", only="catenary",
                          scenario=ROOT / "catsim_core" / "scenarios" / "en50318_measured.toml")
    assert coupling.scenario_facts(None, measured).pantographs == 1


# ------------------------------------------------------------------------------------------------ master schedule
def test_schedule_of_the_three_fmus_is_nine_calls_a_step():
    """The catenary has feedthrough (pan1.position = path + base dx): its inputs are set before its outputs
    are read, after the other two have stepped and been read; the tunnel's position is set last."""
    plan = schedule(COMPONENTS, CONNECTIONS, feedthrough=["catenary"])
    assert plan.order == ("catenary", "car_body", "tunnel_aero")
    assert plan.real_slots[:6] == tuple(("catenary", n) for n in CATSIM_OUT)
    assert plan.real_slots[6:] == (*(("car_body", f"pan_base.{b}") for b in BASE), ("tunnel_aero", "lift"))
    assert plan.boolean_slots == (("catenary", "pan1.in_contact"),)
    base_out = tuple(f"pan_base.{b}" for b in BASE)
    cat_in = (*(f"pan1.base.{b}" for b in BASE), "pan1.aero_lift")
    assert plan.after_step == (
        (),
        (Transfer("fmi2GetReal", "car_body", base_out, 6),),
        (Transfer("fmi2GetReal", "tunnel_aero", ("lift",), 13),
         Transfer("fmi2SetReal", "catenary", cat_in, 6),  # slots 6..13: the car body's outputs, then the lift
         Transfer("fmi2GetReal", "catenary", CATSIM_OUT, 0),
         Transfer("fmi2GetBoolean", "catenary", ("pan1.in_contact",), 0),
         Transfer("fmi2SetReal", "tunnel_aero", ("position",), CATSIM_OUT.index("pan1.position"))),
    )
    assert len(plan.transfers()) + len(plan.order) == 9


def test_schedule_leaves_out_an_absent_component_and_its_connections():
    plan = schedule([component("catenary"), component("tunnel_aero")], CONNECTIONS, feedthrough=["catenary"])
    assert plan.real_slots == (*(("catenary", n) for n in CATSIM_OUT), ("tunnel_aero", "lift"))
    assert Transfer("fmi2SetReal", "catenary", ("pan1.aero_lift",), 6) in plan.transfers()
    alone = schedule([component("catenary")], CONNECTIONS, feedthrough=["catenary"])
    assert [t.function for t in alone.transfers()] == ["fmi2GetReal", "fmi2GetBoolean"]


def test_schedule_splits_sources_that_are_not_consecutive():
    """The lift's connection listed before the base's: its slot (13) does not follow theirs, so two calls."""
    reordered = (*CONNECTIONS[7:8], *CONNECTIONS[:7], *CONNECTIONS[8:])
    sets = [t for t in schedule(COMPONENTS, reordered, ["catenary"]).transfers()
            if t.function == "fmi2SetReal" and t.component == "catenary"]
    assert sets == [Transfer("fmi2SetReal", "catenary", ("pan1.aero_lift",), 13),
                    Transfer("fmi2SetReal", "catenary", tuple(f"pan1.base.{b}" for b in BASE), 6)]


def test_schedule_refuses_a_connection_from_an_output_nobody_records():
    con = Connection("car_body", "body.z", "tunnel_aero", "position")
    with pytest.raises(ValueError, match=r"car_body.body.z -> tunnel_aero.position: body.z is not a recorded"):
        schedule(COMPONENTS, [con], ["catenary"])


def test_schedule_needs_a_component_and_cosimulate_knows_its_components(tmp_path):
    from co_sim_examples.host.master import cosimulate

    with pytest.raises(ValueError, match="at least one component"):
        schedule([], CONNECTIONS)
    with pytest.raises(KeyError, match="no component 'carbody'.*there are catenary, car_body, tunnel_aero"):
        cosimulate(tmp_path, {"carbody": {}}, step_s=1e-3, n_steps=1)


def test_schedule_refuses_feedthrough_read_after_the_component_it_feeds():
    con = Connection("tunnel_aero", "lift", "catenary", "pan1.aero_lift")
    with pytest.raises(ValueError, match="both ends have direct feedthrough"):
        schedule(COMPONENTS, [con], feedthrough=["catenary", "tunnel_aero"])


# ------------------------------------------------------------------------------------------------ SSP writer
def _ssd(ssp: Path) -> ET.Element:
    with zipfile.ZipFile(ssp) as zf:
        return ET.fromstring(zf.read("SystemStructure.ssd"))


def test_ssp_holds_the_coupling_table_and_the_parameters_parsed_back(dist, scenario, tmp_path):
    """Read back: the connections are the table's, in its order; each component's connectors are those the
    writer promises, with the FMU's causality (connection starts are outputs, ends inputs) and declared
    units; the parameter values are component_parameters' to the last bit."""
    from co_sim_examples.host.ssp import connectors, write_ssp

    car, aero = {"mass": 41234.5678, "fade_in_length": 1.0 / 3.0}, {"tunnel_factor": 1.25}
    root = _ssd(write_ssp(tmp_path / "c.ssp", dist, scenario, speed_m_s=70.0, car_parameters=car,
                          aero_parameters=aero, stop_time_s=1.5))
    cons = [Connection(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in root.iterfind(".//ssd:Connections/ssd:Connection", NS)]
    assert cons == list(CONNECTIONS)
    units = {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    elements = {e.get("name"): e for e in root.iterfind(".//ssd:Elements/ssd:Component", NS)}
    assert list(elements) == [c.name for c in COMPONENTS]
    facts = coupling.scenario_facts(scenario)
    expected = component_parameters(facts, scenario, speed_m_s=70.0, car_parameters=car, aero_parameters=aero)
    for comp in COMPONENTS:
        el = elements[comp.name]
        assert el.get("source") == f"resources/{comp.fmu}"
        kinds = {c.get("name"): c.get("kind") for c in el.iterfind("ssd:Connectors/ssd:Connector", NS)}
        assert list(kinds) == connectors(comp)
        for con in CONNECTIONS:
            if con.start_element == comp.name:
                assert kinds[con.start_connector] == "output"
            if con.end_element == comp.name:
                assert kinds[con.end_connector] == "input"
        for typ in el.iterfind("ssd:Connectors/ssd:Connector/ssc:Real", NS):
            assert typ.get("unit") in units
        values = {}
        for p in el.iterfind(".//ssv:Parameter", NS):
            (typ,) = list(p)
            values[p.get("name")] = float(typ.get("value")) if typ.tag.endswith("Real") else typ.get("value")
        assert values == expected[comp.name], comp.name
    assert float(root.find("ssd:DefaultExperiment", NS).get("stopTime")) == 1.5


def test_ssp_writer_refuses_a_connector_or_parameter_the_fmu_lacks(dist):
    from co_sim_examples.host.ssp import system_structure

    wrong = (Component("tunnel_aero", "TunnelAero.fmu", "aero", ("lfit",)),)
    with pytest.raises(KeyError, match="TunnelAero.fmu has no variable 'lfit'"):
        system_structure(dist, components=wrong, connections=())
    with pytest.raises(KeyError, match="TunnelAero.fmu has no parameter 'position'"):
        system_structure(dist, {"tunnel_aero": {"position": 1.0}}, components=COMPONENTS[2:], connections=())


# ------------------------------------------------------------------------------------------------ FMU handle
def child_handle_errors(fmu) -> dict:
    """What the handle does with a misspelt name, a value of no FMI type and a step the FMU refuses."""
    sys.path.insert(0, str(ROOT))
    from fmpy.fmi2 import fmi2Real

    from co_sim_examples.host.fmu import FMICallException, Slave

    out = {}
    s = Slave(fmu, "aero")
    try:
        s.refs(["lfit"])
    except KeyError as err:
        out["refs"] = err.args[0]
    try:
        s.set({"position": [1.0]})
    except TypeError as err:
        out["set"] = str(err)
    s.initialize(parameters={"train_speed": 50.0, "lift_coefficient": 2.0e-3})
    buffer = (fmi2Real * 1)()
    s.prepared_call("fmi2GetReal", ["lift"], buffer)()
    out["lift"] = (buffer[0], s.fmu.getReal(s.refs(["lift"]))[0])
    s.set({"position": math.nan})
    try:
        s.fmu.doStep(0.0, 1e-3)
    except FMICallException as err:
        out["step"] = (err.status, s.messages())
    s.free()
    return out


def test_fmu_handle_names_a_wrong_variable_and_raises_on_a_refused_step(dist):
    out = in_fresh_process(child_handle_errors, dist / "TunnelAero.fmu")
    assert out["refs"] == "TunnelAero.fmu has no variable 'lfit'; did you mean 'lift'?"
    assert "position = [1.0]: a float, int, bool or str is needed" in out["set"]
    assert out["lift"] == (2.0e-3 * 50.0**2, 2.0e-3 * 50.0**2)  # the prepared call reads what fmpy reads
    status, log = out["step"]
    assert status == 2  # fmi2Discard
    assert "input position = nan is not finite" in log


def test_prepared_call_raises_on_an_error_status():
    """A status above fmi2Warning raises FMICallException with the function's name (a stand-in FMU whose
    fmi2GetReal answers fmi2Error)."""
    from types import SimpleNamespace

    from co_sim_examples.host.fmu import FMICallException, PreparedCall

    calls = []

    def get_real(*args):
        calls.append(args)
        return 3  # fmi2Error

    slave = SimpleNamespace(refs=lambda names: [7 for _ in names],
                            fmu=SimpleNamespace(dll=SimpleNamespace(fmi2GetReal=get_real), component="c"))
    call = PreparedCall(slave, "fmi2GetReal", ["x"], buffer=None)
    with pytest.raises(FMICallException) as err:
        call()
    assert (err.value.function, err.value.status) == ("fmi2GetReal", 3)
    assert calls[0][0] == "c" and list(calls[0][1]) == [7] and calls[0][2] == 1


# ------------------------------------------------------------------------------------------------ master
def child_car_into_tunnel(dist, n_steps, step_s):
    """The car body's roof height as the tunnel's position: the tunnel's lift rises once dz passes 0.1 mm."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.coupling import COMPONENTS, Connection
    from co_sim_examples.host.master import cosimulate

    connection = Connection("car_body", "pan_base.dz", "tunnel_aero", "position")
    parameters = {"car_body": {"train_speed": SPEED, "vertical_amplitude": 5e-3, "fade_in_length": 5.0},
                  "tunnel_aero": {"train_speed": SPEED, "tunnel_start": 1e-4, "tunnel_end": 1.0,
                                  "tunnel_factor": 1.5, "time_constant": 0.05, "lift_coefficient": 2e-3}}
    r = cosimulate(dist, parameters, step_s=step_s, n_steps=n_steps, components=COMPONENTS,
                   connections=[connection])
    return r.time_s, r.channels


def test_master_holds_each_input_over_the_step_jacobi(dist):
    """Without the catenary: the tunnel steps from t_i with dz(t_i) as its position, so its lift follows
    L_{i+1} = L*(dz_i) + (L_i - L*(dz_i)) exp(-h / tau) with L*(x) = c_L V^2 (k_t inside [x_1, x_2), else 1)."""
    h, n = 2e-3, 250
    t, ch = in_fresh_process(child_car_into_tunnel, dist, n, h)
    assert list(ch) == [*(f"car.pan_base.{b}" for b in BASE), "aero.lift"]
    np.testing.assert_array_equal(t, h * np.arange(n + 1))
    dz, lift = ch["car.pan_base.dz"], ch["aero.lift"]
    assert dz[0] == 0.0 and dz.max() > 1e-3  # the roof moves into the "tunnel" during the run
    open_air, decay = 2e-3 * SPEED**2, math.exp(-h / 0.05)
    expected = [open_air]
    for x in dz[:-1]:
        target = open_air * (1.5 if 1e-4 <= x < 1.0 else 1.0)
        expected.append(target + (expected[-1] - target) * decay)
    np.testing.assert_allclose(lift, expected, rtol=1e-12)


def child_refused_step(dist):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.fmu import FMICallException
    from co_sim_examples.host.master import cosimulate

    try:
        cosimulate(dist, {"tunnel_aero": {}}, step_s=-1e-3, n_steps=3)
    except FMICallException as err:  # still one for a master that catches fmpy's exception
        return err.function, err.status, err.component, err.time_s, err.message, str(err)
    return None


def test_master_raises_on_a_step_an_fmu_refuses(dist):
    function, status, component, time_s, message, text = in_fresh_process(child_refused_step, dist)
    assert (function, status, component, time_s) == ("fmi2DoStep", 2, "tunnel_aero", 0.0)  # fmi2Discard
    # the FMU's own reason for refusing the negative step, in the error's text
    assert message and message in text
    assert text.startswith("tunnel_aero: fmi2DoStep at t = 0 s answered discard: ")


def child_main(argv):
    import contextlib
    import io

    sys.path.insert(0, str(ROOT))
    from co_sim_examples import run_cosim

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = run_cosim.main(argv)
    return code, err.getvalue()


def test_run_cosim_answers_a_refused_step_with_one_line(dist, tmp_path):
    # the FMUs are built for the EN 50318 line: the crossing's two OCLs do not fit, and the catenary says so
    crossing = ROOT / "catsim_core" / "scenarios" / "koyama2021_crossing.toml"
    code, err = in_fresh_process(child_main, ["--scenario", str(crossing), "--fmu-dir", str(dist), "--stop-time",
                                              "0.01", "--no-plots", "--out", str(tmp_path / "out")])
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("run_cosim: error: catenary: fmi2DoStep at t = 0 s answered ")
    assert "does not fit this FMU" in err and "build_fmu.py --scenario" in err
    assert not (tmp_path / "out").exists()  # nothing written for a run that did not happen


def test_a_cosimulation_error_survives_pickling_with_its_fields():
    # the benchmark runs its masters in a process pool, which sends an exception back pickled
    import pickle

    from co_sim_examples.host.master import CoSimulationError

    err = CoSimulationError("fmi2SetReal", 3, "car_body", 0.25, "input out of range")
    back = pickle.loads(pickle.dumps(err))
    assert (back.function, back.status, back.component, back.time_s, back.message) == \
        ("fmi2SetReal", 3, "car_body", 0.25, "input out of range")
    assert str(back) == "car_body: fmi2SetReal at t = 0.25 s answered error: input out of range"
    assert repr(back) == f"CoSimulationError({str(back)!r})"  # what a sweep's recorded failure shows


def test_a_3d_pantograph_file_is_found_beside_its_scenario_and_packed_into_the_fmu(tmp_path, monkeypatch):
    """A scenario naming its own 3D pantograph file by a relative path: the path is the scenario folder's (it
    was the working folder's), and build_fmu.py packs the file beside the FMU's scenario (it packed none, so
    the FMU needed the file at the build's path on its host); a master reads the packed scenario with it."""
    from fmu_support import build_fmus

    from catsim_core.scenario import load_scenario

    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "my_frame.toml").write_bytes((ROOT / "catsim_core" / "pantograph" / "data" / "shinkansen.toml").read_bytes())
    scenario = folder / "s.toml"
    scenario.write_text('base = "koyama2021_crossing"\n[[pantographs]]\nname = "mine"\nmodel = "frame3d"\n'
                        'frame3d = "my_frame.toml"\nstatic_uplift_N = 54.0\n')
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    assert load_scenario(scenario).pantographs[0].frame3d == str((folder / "my_frame.toml").resolve())
    dist = build_fmus(tmp_path / "dist", only="catenary", scenario=scenario)
    with zipfile.ZipFile(dist / "CatenaryPantograph.fmu") as archive:
        assert "resources/catsim_frame3d_0_my_frame.toml" in archive.namelist()
        packed = archive.read("resources/catsim_default_scenario.toml").decode()
    assert 'frame3d = "catsim_frame3d_0_my_frame.toml"' in packed
    assert coupling.scenario_facts(None, dist).pantographs == 1


@pytest.mark.parametrize(("args", "message"), [
    (["--fmu-dir", "{tmp}/none"], "not found: {tmp}/none/CatenaryPantograph.fmu"),
    (["--out", "{tmp}"], "--out {tmp}: is a folder; give the archive's file name"),
    (["--scenario", "{tmp}/none.toml"], "--scenario {tmp}/none.toml: no such file"),
    (["--stop-time", "-1"], "argument --stop-time: '-1': a simulated time in s, finite and > 0"),
])
def test_the_ssp_writer_refuses_bad_arguments_in_one_line(dist, tmp_path, args, message, capsys):
    """``python -m co_sim_examples.host.ssp`` ended in tracebacks for a missing FMU folder, an --out that is a folder
    or a missing scenario, and wrote stopTime="-1.0" for a negative stop time."""
    from co_sim_examples.host.ssp import main

    given = [a.replace("{tmp}", str(tmp_path)) for a in args]
    fmu_dir = [] if "--fmu-dir" in args else ["--fmu-dir", str(dist)]
    with pytest.raises(SystemExit) as exit_info:
        main([*fmu_dir, "--out", str(tmp_path / "x.ssp"), *given])
    assert exit_info.value.code == 2
    assert message.replace("{tmp}", str(tmp_path)) in capsys.readouterr().err


def test_the_ssp_writer_refuses_a_scenario_of_other_pantographs_than_the_fmus(dist, tmp_path, capsys):
    """A two-pantograph scenario with FMUs built for one: the SSD had pan2's car body and tunnel connected to
    inputs the FMU lacks; now one line says so."""
    from co_sim_examples.host.ssp import main

    two_mass = "masses_kg = [7.2, 15.0], stiffnesses_N_m = [4200.0, 50.0], dampings_Ns_m = [10.0, 90.0], " \
               "static_uplift_N = 120.0"
    two = tmp_path / "two.toml"
    two.write_text(f'base = "en50318_2002"\npantographs = [{{name = "a", {two_mass}}}, {{name = "b", offset_m = 100.0, '
                   f'{two_mass}}}]\noperation.start_m = 130.0\n')
    assert main(["--fmu-dir", str(dist), "--out", str(tmp_path / "x.ssp"), "--scenario", str(two)]) == 1
    assert "the scenario has 2 pantograph(s) but" in capsys.readouterr().err and not (tmp_path / "x.ssp").exists()
