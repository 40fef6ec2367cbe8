"""The SSP of the three-FMU coupling, and libcosim (libcosimpy) as a second, independent master.

``co_sim_examples/host/ssp.py`` writes the coupling of ``co_sim_examples/run_cosim.py`` as an SSP 1.0 archive;
``co_sim_examples/run_libcosim.py`` runs that archive under libcosim's fixed-step algorithm. Both masters are
Jacobi at 1 ms and start the first step from the outputs at t0, so the contact force and contact height agree
at every communication point (to rtol 1e-9; they are in fact bit-identical).

One difference in what the masters *record*: run_cosim.py reads the catenary's outputs after it has set the
new inputs at ``t_{i+1}``, libcosim right after ``fmi2DoStep`` (inputs still those of ``t_i``). Outputs with
direct feedthrough therefore differ by the input change over one step: ``pan1.position`` (nominal path plus
``pan1.base.dx``) by ``dx(t_i) - dx(t_{i+1})``, checked below; ``pan1.base_force.z`` likewise (not compared).
The position the tunnel receives differs in the same way (about 1e-10 m here), which matters only for a
portal within that distance of a communication point; the test's portal is not.

Each master runs in a fresh interpreter (multiprocessing spawn, one task per process): both load the pythonfmu
FMUs in-process, and an FMU's modules stay imported by name (see tests/test_fmu_catenary.py). This module
imports neither fmpy, libcosimpy nor catsim_core at module level, because the spawned children import it.
"""

from __future__ import annotations

import importlib.util
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_support import ROOT, in_fresh_process

FMUS = ("CatenaryPantograph.fmu", "CarBody.fmu", "TunnelAero.fmu")
STOP_S = 0.3
# a tunnel portal the pantograph passes at about 0.121 s, between communication points (0.0833 m apart)
AERO = {"tunnel_start": 40.04, "tunnel_end": 150.0, "tunnel_factor": 1.5, "time_constant": 0.1,
        "lift_coefficient": 3.0e-3}
CAR = {"vertical_amplitude": 5.0e-3, "fade_in_length": 5.0}

# found, not imported: libcosimpy loads only in the children
needs_libcosim = pytest.mark.skipif(importlib.util.find_spec("libcosimpy") is None,
                                    reason="libcosimpy not installed (pip install -e '.[test]')")


def child_fmpy(dist, scenario):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_cosim import run

    r = run(scenario, fmu_dir=dist, stop_time_s=STOP_S, car_parameters=CAR, aero_parameters=AERO)
    return r.time_s, r.channels


def child_libcosim(ssp):
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_libcosim import run

    r = run(ssp=ssp, stop_time_s=STOP_S)
    return r.time_ns, r.channels


@pytest.fixture(scope="module")
def ssp(dist, scenario, tmp_path_factory) -> Path:
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.ssp import write_ssp

    return write_ssp(tmp_path_factory.mktemp("ssp") / "cosim.ssp", dist, scenario, car_parameters=CAR,
                     aero_parameters=AERO, stop_time_s=STOP_S)


def test_ssp_archive_valid_and_deterministic(ssp, dist, scenario, tmp_path):
    from lxml import etree

    from co_sim_examples.host.ssp import write_ssp

    with zipfile.ZipFile(ssp) as zf:
        assert zf.namelist() == ["SystemStructure.ssd", *(f"resources/{f}" for f in sorted(FMUS))]
        for f in FMUS:
            assert zf.read(f"resources/{f}") == (dist / f).read_bytes()
        ssd = zf.read("SystemStructure.ssd")
    root = etree.fromstring(ssd)
    schema_dir = Path(__import__("fmpy").__file__).parent / "ssp" / "schema"  # the SSP 1.0 schemas
    schema = etree.XMLSchema(file=str(schema_dir / "SystemStructureDescription.xsd"))
    assert schema.validate(root), schema.error_log
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
    pairs = {(c.get("startElement") + "." + c.get("startConnector"), c.get("endElement") + "." + c.get("endConnector"))
             for c in root.iterfind(".//ssd:Connection", ns)}
    base = ("dx", "dy", "dz", "vz", "roll", "pitch", "yaw")
    assert pairs == {*((f"car_body.pan_base.{b}", f"catenary.pan1.base.{b}") for b in base),
                     ("tunnel_aero.lift", "catenary.pan1.aero_lift"), ("catenary.pan1.position", "tunnel_aero.position")}
    values = {(c.get("name"), p.get("name")): next(iter(p)).get("value")
              for c in root.iterfind(".//ssd:Component", ns) for p in c.iterfind(".//ssv:Parameter", ns)}
    assert values[("catenary", "scenario")] == str(scenario.resolve())
    assert float(values[("tunnel_aero", "tunnel_start")]) == AERO["tunnel_start"]
    assert float(values[("car_body", "train_speed")]) == 300.0 / 3.6
    step = root.find(".//osp:FixedStepAlgorithm", ns)
    assert float(step.get("baseStepSize")) == 1e-3
    again = write_ssp(tmp_path / "again.ssp", dist, scenario, car_parameters=CAR, aero_parameters=AERO,
                      stop_time_s=STOP_S)
    assert again.read_bytes() == ssp.read_bytes()


@needs_libcosim
def test_libcosim_matches_fmpy_master(dist, scenario, ssp):
    t_f, ch_f = in_fresh_process(child_fmpy, dist, scenario)
    t_ns, ch_l = in_fresh_process(child_libcosim, ssp)
    n = round(STOP_S / 1e-3)
    assert len(t_f) == len(t_ns) == n + 1
    np.testing.assert_array_equal(t_ns, np.arange(n + 1, dtype=np.int64) * 1_000_000)
    np.testing.assert_allclose(t_f, t_ns * 1e-9, rtol=0, atol=1e-12)
    # the coupled quantities: every state-like output, the car body's roof motion and the lift
    for name in ("catsim.pan1.contact_force", "catsim.pan1.contact_height", "catsim.pan1.panhead_height",
                 "catsim.pan1.gap", "car.pan_base.dz", "car.pan_base.vz", "aero.lift"):
        np.testing.assert_allclose(ch_l[name], ch_f[name], rtol=1e-9, atol=0, err_msg=name)
    # the run is not trivial: the car body moves the base, the tunnel raises the lift, the contact holds
    assert np.abs(ch_f["car.pan_base.dz"]).max() > 1e-4
    lift = ch_f["aero.lift"]
    assert lift[0] == pytest.approx(3.0e-3 * (300 / 3.6) ** 2) and lift[-1] > 1.3 * lift[0]
    assert ch_f["catsim.pan1.contact_force"].min() > 0.0
    # direct feedthrough: libcosim samples pan1.position before the new dx is set (see module docstring)
    dx = ch_f["car.pan_base.dx"]
    assert ch_l["catsim.pan1.position"][0] == ch_f["catsim.pan1.position"][0]
    np.testing.assert_allclose(ch_l["catsim.pan1.position"][1:], ch_f["catsim.pan1.position"][1:] - dx[1:] + dx[:-1],
                               rtol=0, atol=1e-11)


def child_libcosim_main(ssp):
    import contextlib
    import io

    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_libcosim import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):  # libcosim's own log goes to the process's stderr, not here
        code = main(["--ssp", str(ssp), "--stop-time", "0.01"])
    return code, err.getvalue()


@needs_libcosim
def test_run_libcosim_answers_a_failed_run_with_one_line(dist, tmp_path):
    # the FMUs are built for the EN 50318 line: the crossing's two OCLs do not fit them
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.host.ssp import write_ssp

    crossing = ROOT / "catsim_core" / "scenarios" / "koyama2021_crossing.toml"
    bad = write_ssp(tmp_path / "crossing.ssp", dist, crossing, stop_time_s=0.01)
    code, err = in_fresh_process(child_libcosim_main, bad)
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("run_libcosim: error: libcosim: simulation failed at t = 0 ns")


@pytest.mark.parametrize(("args", "message"), [
    (["--ssp", "/nonexistent.ssp"], "--ssp /nonexistent.ssp: no such file"),
    (["--scenario", "/nonexistent.toml"], "--scenario /nonexistent.toml: no such file"),
    (["--stop-time", "-1"], "argument --stop-time: '-1': a simulated time in s, finite and > 0"),
])
def test_run_libcosim_refuses_bad_arguments_before_libcosim_starts(args, message, capsys):
    """Before, a missing archive was an AssertionError traceback from libcosimpy, missing FMUs a
    FileNotFoundError traceback; now argparse's line, exit code 2, before anything is loaded."""
    sys.path.insert(0, str(ROOT))
    from co_sim_examples.run_libcosim import main

    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


@needs_libcosim
def test_run_libcosim_answers_a_file_that_is_no_ssp_in_one_line(tmp_path):
    """A scenario TOML given as --ssp: libcosimpy's AssertionError traceback; now one line, exit code 1."""
    not_ssp = tmp_path / "two.toml"
    not_ssp.write_text('base = "en50318_2002"\n')
    code, err = in_fresh_process(child_libcosim_main, not_ssp)
    assert code == 1, err
    assert err.strip().splitlines()[-1].startswith(f"run_libcosim: error: libcosim: cannot make an execution from "
                                                   f"{not_ssp} (not an SSP archive of this coupling")
    assert "Traceback" not in err
