"""Parameter studies (catsim sweep) on dask.distributed: the same numbers as catsim run, kept, resumed, robust.

The cases run a short line (2 spans of the EN 50318 catenary, 0.5 m elements, 2 ms steps; about a second
each) on a LocalCluster of 2 workers, and on a scheduler and workers started here as separate processes on
127.0.0.1.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from cli_support import run_cli as _main
from fmu_support import short_scenario_text

from catsim_core.params import ParameterError
from catsim_core.study import bundled_study, load_study, run_study

pytest.importorskip("dask.distributed")

GRID = """scenario = "short.toml"
[grid]
"operation.speed_km_h" = [200.0, 250.0]
"pantographs[0].static_uplift_N" = [100.0, 120.0]
"""


def _short(folder: Path, end_m: float = 90.0, n_spans: int = 2) -> Path:
    text = short_scenario_text(40.0, 80.0, time_step_s=2e-3)
    text = re.sub(r"(?m)^n_spans\s*=.*$", f"n_spans = {n_spans}", text)
    text = re.sub(r"(?m)^end_m\s*=.*$", f"end_m = {end_m}", text)
    path = folder / "short.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def grid_study(tmp_path_factory) -> dict:
    """The 2 x 2 grid through ``catsim sweep`` on a LocalCluster of 2 workers, then once more (all cached)."""
    folder = tmp_path_factory.mktemp("grid")
    _short(folder)
    (folder / "study.toml").write_text(GRID)
    first = _main(["sweep", str(folder / "study.toml"), "--out", str(folder / "out"), "--workers", "2"])
    report = json.loads((folder / "out" / "sweep.json").read_text())
    second = _main(["sweep", str(folder / "study.toml"), "--out", str(folder / "out"), "--workers", "2"])
    again = json.loads((folder / "out" / "sweep.json").read_text())
    return {"folder": folder, "first": first, "report": report, "second": second, "again": again}


def test_grid_cases_equal_catsim_run_of_the_same_cases(grid_study, tmp_path):
    """Every grid case's statistics equal those of catsim run with the same --set values (to 1e-9)."""
    code, stdout, _ = grid_study["first"]
    assert code == 0 and "4 done, 0 failed, 0 cached" in stdout
    report = grid_study["report"]
    assert (report["n_cases"], report["n_done"], report["n_failed"], report["n_cached"]) == (4, 4, 0, 0)
    for k, case in enumerate(report["cases"]):
        sets = [arg for key, value in case["values"].items() for arg in ("--set", f"{key}={value!r}")]
        out = tmp_path / f"run{k}"
        assert _main(["run", str(grid_study["folder"] / "short.toml"), "--out", str(out), "--no-plots", *sets])[0] == 0
        direct = json.loads((out / "summary.json").read_text())["statistics"]
        for ours, theirs in zip(case["statistics"], direct, strict=True):
            for name, value in theirs.items():
                if isinstance(value, float):
                    assert ours[name] == pytest.approx(value, rel=1e-9, abs=1e-9), (case["values"], name)
        summary = grid_study["folder"] / "out" / "cases" / case["case_id"] / "summary.json"
        assert json.loads(summary.read_text())["statistics"] == case["statistics"]


def test_a_study_run_again_is_all_cached(grid_study):
    code, stdout, _ = grid_study["second"]
    assert code == 0 and "0 done, 0 failed, 4 cached" in stdout
    again = grid_study["again"]
    assert (again["n_done"], again["n_cached"]) == (0, 4)
    assert [c["status"] for c in again["cases"]] == ["cached"] * 4
    assert [c["statistics"] for c in again["cases"]] == [c["statistics"] for c in grid_study["report"]["cases"]]


def test_results_table_has_a_row_per_case_and_pantograph(grid_study):
    lines = (grid_study["folder"] / "out" / "results.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["case_id", "status", "operation.speed_km_h", "pantographs[0].static_uplift_N"]
    assert "mean_N" in header and "contact_loss_percent" in header
    assert len(lines) == 1 + 4
    assert (grid_study["folder"] / "out" / "sweep.png").is_file()


def test_results_table_names_the_scenario_where_cases_have_their_own():
    """Cases naming scenarios of their own (the speed sweep's EN 50318 and Table 1 rows at the same speeds):
    results.csv tells them apart by a scenario column; with one scenario it has none (as before)."""
    from catsim_core.study import result_rows

    study = load_study(bundled_study("speed_sweep"))
    cases = [{"case_id": c.case_id, "status": "done", "values": c.values, "scenario": c.scenario, "error": "",
              "statistics": [{"pantograph": "p", "mean_N": 1.0}]} for c in study.cases]
    columns, rows = result_rows(study, {"cases": cases})
    assert columns[:3] == ["case_id", "status", "scenario"]
    assert {r["scenario"] for r in rows} == {"en50318_2002.toml", "koyama2021_table1.toml"}
    one = [dict(c, scenario=cases[0]["scenario"]) for c in cases]
    assert "scenario" not in result_rows(study, {"cases": one})[0]


def test_case_id_is_the_same_for_the_same_case(grid_study):
    ids = [c.case_id for c in load_study(grid_study["folder"] / "study.toml").cases]
    assert ids == [c["case_id"] for c in grid_study["report"]["cases"]] and len(set(ids)) == 4


def test_an_invalid_combination_fails_alone(tmp_path):
    """Each value is allowed alone, one combination is not (an evaluation window past the end of the run): that
    case is failed with the loader's message, the three others are done."""
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('''scenario = "short.toml"
[grid]
"operation.end_m" = [90.0, 85.0]
"output.statistics_end_m" = [80.0, 88.0]
''')
    report = run_study(load_study(tmp_path / "study.toml"), tmp_path / "out", workers=2)
    statuses = {(c["values"]["operation.end_m"], c["values"]["output.statistics_end_m"]): c for c in report["cases"]}
    bad = statuses[(85.0, 88.0)]
    assert bad["status"] == "failed" and "statistics_end_m" in bad["error"] and "85" in bad["error"]
    assert [c["status"] for k, c in statuses.items() if k != (85.0, 88.0)] == ["done"] * 3


def test_a_study_beside_another_cluster_takes_a_free_port_without_a_warning(tmp_path):
    """Another cluster (here: a socket) holds dask's default web port 8787: the study's LocalCluster serves on
    a free port and says nothing (distributed warned "Port 8787 is already in use" with dashboard_address=None)."""
    import socket
    import warnings

    holder = socket.socket()
    try:
        holder.bind(("", 8787))
    except OSError:
        holder.close()
        pytest.skip("port 8787 is taken by something this test cannot stand in for")
    holder.listen()
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"operation.end_m" = [90.0]\n')
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            report = run_study(load_study(tmp_path / "study.toml"), tmp_path / "out", workers=1)
    finally:
        holder.close()
    assert [c["status"] for c in report["cases"]] == ["done"]
    assert not [w for w in caught if "8787" in str(w.message)]


def test_kept_timeseries_are_catsim_runs_thinned_by_the_cases_sample_every(tmp_path):
    """--keep-timeseries writes what catsim run writes for the same case: every ``output.sample_every``-th step."""
    _short(tmp_path, end_m=60.0)
    text = (tmp_path / "short.toml").read_text()
    (tmp_path / "short.toml").write_text(re.sub(r"(?m)^statistics_end_m\s*=.*$", "statistics_end_m = 55.0", text))
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"output.sample_every" = [1, 4]\n')
    report = run_study(load_study(tmp_path / "study.toml"), tmp_path / "out", keep_timeseries=True, serial=True)
    tables = {}
    for case in report["cases"]:
        every = case["values"]["output.sample_every"]
        kept = (tmp_path / "out" / "cases" / case["case_id"] / "timeseries.csv").read_text()
        code, _, _ = _main(["run", str(tmp_path / "short.toml"), "--out", str(tmp_path / f"run{every}"), "--no-plots",
                            "--set", f"output.sample_every={every}"])
        assert code == 0
        assert kept == (tmp_path / f"run{every}" / "timeseries.csv").read_text()
        tables[every] = kept.splitlines()
    assert tables[4] == tables[1][:1] + tables[1][1::4]


def test_a_value_that_set_refuses_stops_the_study_before_any_run(tmp_path):
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"operation.speed_km_h" = [250.0, -5.0]\n')
    with pytest.raises(ParameterError, match=r"\[grid\]: operation.speed_km_h = -5.0: .*speed_km_h = -5.0 km/h"):
        load_study(tmp_path / "study.toml")
    code, _, stderr = _main(["sweep", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out")])
    assert code == 2 and stderr.count("\n") == 1 and stderr.startswith("catsim: error: [grid]")
    assert not (tmp_path / "out" / "sweep.json").exists()


def test_sample_is_a_latin_hypercube_with_its_seed(tmp_path):
    """n samples; each uniform input's n draws fall one in each of n equal strata (Latin hypercube); a choice
    picks among its entries; the same seed gives the same cases."""
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('''scenario = "short.toml"
[sample]
n = 8
seed = 3
"line.presag_m" = {uniform = [0.0, 0.04]}
"line.steady_arm.mass_kg" = {choice = [0.0, 0.5]}
''')
    a, b = load_study(tmp_path / "study.toml"), load_study(tmp_path / "study.toml")
    assert [c.values for c in a.cases] == [c.values for c in b.cases] and len(a.cases) == 8
    strata = sorted(int(c.values["line.presag_m"] / 0.04 * 8) for c in a.cases)
    assert strata == list(range(8))
    assert {c.values["line.steady_arm.mass_kg"] for c in a.cases} <= {0.0, 0.5}


# ------------------------------------------------------------------------------------------------ a real cluster
@contextlib.contextmanager
def _cluster(folder: Path, n_workers: int = 2):
    """``dask scheduler`` and ``dask worker`` started as processes on 127.0.0.1; yields the scheduler address."""
    exe = Path(sys.executable).parent / "dask"
    file = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "2"}
    # --no-dashboard still serves the scheduler's web pages, on :8787 unless told: a free port instead
    scheduler = subprocess.Popen([str(exe), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--dashboard-address", ":0", "--scheduler-file", str(file)], env=env,
                                 stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    workers = None
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        workers = subprocess.Popen([str(exe), "worker", address, "--nworkers", str(n_workers), "--nthreads", "1",
                                    "--host", "127.0.0.1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        from dask.distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(n_workers, timeout=60)
        yield address
    finally:
        for p in (workers, scheduler):
            if p is not None:
                p.terminate()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(timeout=20)
                if p.poll() is None:
                    p.kill()


def test_a_separate_cluster_runs_the_study_and_a_killed_worker_loses_nothing(tmp_path):
    """A scheduler and two workers started as processes; one worker process is killed (SIGKILL) while it runs
    a case: its nanny starts a new one, the scheduler gives the case again, and every case ends done."""
    from dask.distributed import Client

    _short(tmp_path, end_m=200.0, n_spans=4)  # a few seconds a case: long enough to be killed in the middle
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n'
                                         '"pantographs[0].static_uplift_N" = [100.0, 110.0, 120.0, 130.0]\n')
    study = load_study(tmp_path / "study.toml")
    with _cluster(tmp_path) as address, Client(address) as watcher:
        result: dict = {}
        runner = threading.Thread(target=lambda: result.update(
            run_study(study, tmp_path / "out", scheduler=address, retries=1)))
        runner.start()
        killed = None
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and runner.is_alive():
            busy = [w for w, keys in watcher.processing().items() if keys]
            if busy:
                time.sleep(0.5)  # well into the case
                pid = watcher.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed = busy[0]
            time.sleep(0.05)
        runner.join(timeout=300)
    assert killed is not None, "no case was seen running"
    assert result["n_done"] == 4 and result["n_failed"] == 0, [c["error"] for c in result["cases"]]


def test_a_missing_study_file_is_called_a_study_file(tmp_path):
    code, _, stderr = _main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "out")])
    assert code == 2 and stderr.strip() == f"catsim: error: study file not found: {tmp_path / 'nope.toml'}"


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[1] / "catsim_core" / "sweeps").glob("*.toml")),
                         ids=lambda p: p.stem)
def test_every_shipped_study_loads_with_its_cases_checked(path: Path) -> None:
    # the loader checks every key and value as --set does, before any run
    study = load_study(path)
    assert len(study.cases) >= 6
    assert len({c.case_id for c in study.cases}) == len(study.cases)
    assert [c.invalid for c in study.cases] == [""] * len(study.cases)  # every combination builds


def test_a_study_without_a_scenario_says_the_key_is_missing(tmp_path):
    """Before: 'scenario = \'\' has the wrong type' for a key the file does not have."""
    study = tmp_path / "study.toml"
    study.write_text('[grid]\n"operation.speed_km_h" = [250.0]\n')
    with pytest.raises(ParameterError, match=r"missing required key scenario in the study file"):
        load_study(study)


def test_a_changed_measurement_file_is_a_new_case(tmp_path):
    """The case id hashed the resolved scenario table, which names a [line.measured] file by its path only: a
    measurement edited under the same name found the old results cached (std 30.99 N reported for a file that
    gives 35.01 N). Its bytes are hashed now; the same bytes give the same id."""
    from catsim_core.study import case_id

    (tmp_path / "m.csv").write_text("x_m,contact_wire_height_m\n0,5.3\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text('base = "en50318_2002"\n[line.measured]\nfile = "m.csv"\n')
    first = case_id(scenario, ["operation.speed_km_h=250"])
    (tmp_path / "m.csv").write_text("x_m,contact_wire_height_m\n0,5.27\n")
    second = case_id(scenario, ["operation.speed_km_h=250"])
    assert second != first
    (tmp_path / "m.csv").write_text("x_m,contact_wire_height_m\n0,5.3\n")
    assert case_id(scenario, ["operation.speed_km_h=250"]) == first


def test_the_case_id_changes_with_the_code_that_runs_it(tmp_path, monkeypatch):
    """Results cached by another catsim are not taken for this one's: the id holds the version and a digest of
    the package's code and data files (a change of one byte in one file changes it; compiled caches do not)."""
    import shutil

    import catsim_core
    from catsim_core import study

    root = tmp_path / "pkg"
    shutil.copytree(Path(catsim_core.__file__).parent, root, ignore=shutil.ignore_patterns("__pycache__"))
    first = study.source_digest(root)
    (root / "__pycache__").mkdir(exist_ok=True)
    (root / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"\0")
    assert study.source_digest(root) == first
    params = root / "params.py"
    params.write_bytes(params.read_bytes() + b"\n")
    assert study.source_digest(root) != first

    from catsim_core.scenario import bundled_scenario

    scenario = bundled_scenario("en50318_2002")
    here = study.case_id(scenario, ["operation.speed_km_h=250"])
    monkeypatch.setattr(study, "_installed_code_digest", lambda: "0.1.0:another")
    assert study.case_id(scenario, ["operation.speed_km_h=250"]) != here


def test_a_rerun_with_keep_timeseries_runs_the_cases_cached_without_them(tmp_path):
    """A study run without --keep-timeseries, then again with it: before, every case counted as cached and no
    time series came; now the cases without one run again and bring it, and a third run finds them cached."""
    _short(tmp_path, end_m=60.0)
    text = (tmp_path / "short.toml").read_text()
    (tmp_path / "short.toml").write_text(re.sub(r"(?m)^statistics_end_m\s*=.*$", "statistics_end_m = 55.0", text))
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"output.sample_every" = [1, 4]\n')
    study = load_study(tmp_path / "study.toml")
    first = run_study(study, tmp_path / "out", serial=True)
    second = run_study(study, tmp_path / "out", keep_timeseries=True, serial=True)
    third = run_study(study, tmp_path / "out", keep_timeseries=True, serial=True)
    assert [(r["n_done"], r["n_cached"]) for r in (first, second, third)] == [(2, 0), (2, 0), (0, 2)]
    assert all((tmp_path / "out" / "cases" / c.case_id / "timeseries.csv").is_file() for c in study.cases)


def _refusing_task(case, keep_timeseries):
    """A case task for the test below: marks each attempt in the folder the case's values name, and refuses
    the case whose uplift is 110 N as its inputs would (a ValueError)."""
    from catsim_core.study import case_summary

    uplift = case.values["pantographs[0].static_uplift_N"]
    marks = Path(case.values["__marks__"]) if "__marks__" in case.values else None
    if marks is not None:
        with open(marks / f"{uplift:g}", "a") as f:
            f.write("x")
    if uplift == 110.0:
        raise ValueError("pantographs[0].static_uplift_N = 110 N: refused for the test")
    return case_summary(case, keep_timeseries)


def test_a_case_its_inputs_refuse_is_not_retried_on_dask(tmp_path):
    """Retries are for a worker that died or an error that may pass; a refused case gave the same error
    retries + 1 times, each with a worker traceback in the terminal. It now runs once and is reported with its
    message; the other case is done."""
    import dataclasses

    _short(tmp_path, end_m=60.0)
    text = (tmp_path / "short.toml").read_text()
    (tmp_path / "short.toml").write_text(re.sub(r"(?m)^statistics_end_m\s*=.*$", "statistics_end_m = 55.0", text))
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n'
                                         '"pantographs[0].static_uplift_N" = [100.0, 110.0]\n')
    marks = tmp_path / "marks"
    marks.mkdir()
    study = load_study(tmp_path / "study.toml")
    study = dataclasses.replace(study, cases=tuple(dataclasses.replace(c, values={**c.values, "__marks__": str(marks)})
                                                   for c in study.cases))
    report = run_study(study, tmp_path / "out", workers=1, retries=2, task=_refusing_task)
    status = {c["values"]["pantographs[0].static_uplift_N"]: (c["status"], c["error"]) for c in report["cases"]}
    assert status == {100.0: ("done", ""), 110.0: ("failed", "pantographs[0].static_uplift_N = 110 N: refused for the test")}
    assert (marks / "110").read_text() == "x"  # one attempt


def test_a_scheduler_address_that_is_no_dask_scheduler_is_one_error_naming_the_option(tmp_path):
    """A port that greets like an SSH daemon: distributed read its greeting as a frame header and failed with an
    ArrayMemoryError of 2.82 EiB, a traceback. Now a ValueError naming --scheduler and the address."""
    import socket

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def greet() -> None:
        with contextlib.suppress(OSError):
            while True:
                conn, _ = server.accept()
                conn.sendall(b"SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n")

    threading.Thread(target=greet, daemon=True).start()
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"pantographs[0].static_uplift_N" = [100.0]\n')
    try:
        with pytest.raises(ValueError, match=rf"--scheduler tcp://127.0.0.1:{port}: no dask scheduler answers there"):
            run_study(load_study(tmp_path / "study.toml"), tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}")
    finally:
        server.close()


def test_a_case_may_move_the_evaluation_window_with_the_run(tmp_path):
    """Each value was checked applied alone to the base: a case's statistics window at 60..120 m was refused
    against the base's 240 m start ('statistics_end_m > statistics_start_m = 240'), whatever its other values,
    and the study stopped. Values are now checked alone for type and range only; the case's whole set passes
    (and a set that fails as a whole is a failed case, the others running: the study file's promise)."""
    (tmp_path / "study.toml").write_text(
        'scenario = "en50318_2002"\n'
        '[[cases]]\n"output.statistics_start_m" = 60.0\n"output.statistics_end_m" = 120.0\n"operation.end_m" = 150.0\n'
        '"line.n_spans" = 3\n"solver.element_length_m" = 0.5\n"solver.time_step_s" = 0.002\n'
        '[[cases]]\n"output.statistics_start_m" = 60.0\n"output.statistics_end_m" = 170.0\n"operation.end_m" = 150.0\n'
        '"line.n_spans" = 3\n"solver.element_length_m" = 0.5\n"solver.time_step_s" = 0.002\n')
    study = load_study(tmp_path / "study.toml")
    assert study.cases[0].invalid == ""
    assert "inside the run [30.0, 150.0] m" in study.cases[1].invalid
    report = run_study(study, tmp_path / "out", serial=True)
    assert [c["status"] for c in report["cases"]] == ["done", "failed"]


def test_a_scheduler_address_that_never_answers_is_given_up(tmp_path, monkeypatch):
    """A port that accepts and never answers (an HTTP server, a scheduler's dashboard) hung the study for ever:
    distributed's handshake after the connection has no timeout. It is given up after CONNECT_TIMEOUT_S (made
    short here) with a ValueError naming --scheduler."""
    import socket

    from catsim_core import study as study_module

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    held = []

    def hold() -> None:
        with contextlib.suppress(OSError):
            while True:
                held.append(server.accept()[0])  # accepted, never answered

    threading.Thread(target=hold, daemon=True).start()
    monkeypatch.setattr(study_module, "CONNECT_TIMEOUT_S", 2.0)
    _short(tmp_path)
    (tmp_path / "study.toml").write_text('scenario = "short.toml"\n[grid]\n"pantographs[0].static_uplift_N" = [100.0]\n')
    t0 = time.monotonic()
    try:
        with pytest.raises(ValueError, match=rf"--scheduler tcp://127.0.0.1:{port}: nothing answered as a dask "
                                             r"scheduler within 2 s"):
            run_study(load_study(tmp_path / "study.toml"), tmp_path / "out", scheduler=f"tcp://127.0.0.1:{port}")
    finally:
        server.close()
    assert time.monotonic() - t0 < 20


def test_study_files_with_unquoted_dotted_keys_negative_seeds_or_repeated_cases(tmp_path):
    """QA of studies: a dotted key without quotes (TOML makes a table of it) was a TypeError traceback in
    [[cases]], [grid] and [sample], and a misleading [grid] message; a negative seed was scipy's bare message;
    combinations that resolve to one scenario were merged without a word."""
    import warnings

    from catsim_core.params import InputWarning, ParameterError

    study = tmp_path / "s.toml"
    for body, message in (
            ('[[cases]]\noperation.speed_km_h = 200.0\n',
             (r'\[\[cases\]\] 1: operation = \{speed_km_h = \.\.\.\} is a table, not a value: a dotted key must be '
             r'quoted in a study file, e.g. "operation.speed_km_h" = \.\.\.')),
            ('[grid]\noperation.speed_km_h = [200.0]\n',
             (r'\[grid\]: operation is a table: a dotted key must be quoted in a study file, e.g. '
             r'"operation.speed_km_h" = \[\.\.\.\]')),
            ('[grid]\n"operation" = [{speed_km_h = 200.0}]\n', r"\[grid\]: operation = \{speed_km_h = \.\.\.\} is a table"),
            ('[sample]\nn = 2\nseed = -1\n"line.presag_m" = {uniform = [0.0, 0.05]}\n',
             r"\[sample\]: seed = -1 must be a whole number >= 0")):
        study.write_text('scenario = "en50318_2002"\n' + body)
        with pytest.raises(ParameterError, match=message):
            load_study(study)
    study.write_text('scenario = "en50318_2002"\n[[cases]]\n"operation.speed_km_h" = 300.0\n[[cases]]\n'
                     '"line.presag_m" = 0.055\n[[cases]]\n"line.presag_m" = 0.02\n')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cases = load_study(study).cases
    assert len(cases) == 2  # 300 km/h and a presag of 0.055 m are the scenario's own values
    said = [str(w.message) for w in caught if issubclass(w.category, InputWarning)]
    assert said == [("1 of the study's 3 combinations resolve to the scenario of an earlier one (equal values, a "
                    "value equal to the scenario's own, or equal draws of a choice) and are run once: 2 cases, one "
                    "row each in results.csv")], said


def test_a_changed_3d_pantograph_file_changes_the_case_id(tmp_path):
    """The case id hashes every file a scenario reads by path (catsim_core.scenario.data_files): a 3D
    pantograph's own TOML file too, not only measured lines."""
    from catsim_core.study import case_id

    frame = tmp_path / "frame.toml"
    source = Path(__file__).resolve().parents[1] / "catsim_core" / "pantograph" / "data" / "shinkansen.toml"
    frame.write_bytes(source.read_bytes())
    scenario = tmp_path / "s.toml"
    scenario.write_text('base = "koyama2021_crossing"\n[[pantographs]]\nname = "mine"\nmodel = "frame3d"\n'
                        'frame3d = "frame.toml"\nstatic_uplift_N = 54.0\n')
    first = case_id(scenario, [])
    frame.write_bytes(source.read_bytes() + b"\n# changed\n")
    assert case_id(scenario, []) != first
