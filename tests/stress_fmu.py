"""Stress the FMUs' life cycles in many fresh host processes, side by side: looks for crashes of the host.

Run on request, not in the default suite (a full run takes several minutes)::

    .venv/bin/python tests/stress_fmu.py --lifecycles 200 --parallel 4 --beside ".venv/bin/catsim bench"

It builds the FMUs from the current sources (or takes ``--fmu-dir``), then runs ``--lifecycles`` host
processes, ``--parallel`` at a time, each a plain fmpy master in a new interpreter with ``-X faulthandler``
(every third also with ``PYTHONMALLOC=debug``, which turns a use of freed Python memory into a crash). The
kinds of life cycle, taken in turn:

- ``full``: instantiate, initialise, 1000 steps of 1 ms with a sine on ``pan1.base.dz``, terminate, free;
- ``exit``: the same without terminate and free (the process exits with the instance alive);
- ``state``: 300 steps, fmi2GetFMUstate, 200 steps, fmi2SetFMUstate, the same 200 steps (compared), exit
  without terminate and free;
- ``serialise``: a state serialised and restored into a second instance of another extraction;
- ``cycles``: 8 instantiate / initialise / 20 steps / free cycles in one process;
- ``failed``: an initialisation that fails (a bad scenario path), then fmi2FreeInstance;
- ``cold``: ``full`` with a compiled-kernel cache folder that starts empty and is shared by the processes
  running at that moment (several processes compile and write the cache at once);
- ``three``: the three FMUs (catenary, car body, tunnel) in one process, 300 steps, exit without free.

``--beside COMMAND`` runs COMMAND again and again in the background while the life cycles run (another
workload on the machine: a benchmark, the test suite, a package install). A crash is a host process that
does not exit 0 after printing ``done``. The report (``--json``) lists every run; the summary line counts
runs and crashes per kind.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from fmu_support import build_fmus

KINDS = ("full", "exit", "state", "serialise", "cycles", "failed", "cold", "three")

PRELUDE = textwrap.dedent("""
    import math, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def open_fmu(path, name):
        md = read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
        return s, {v.name: v.valueReference for v in md.modelVariables}

    def start(s, vr, scenario=None):
        s.setupExperiment(startTime=0.0)
        if scenario:
            s.setString([vr["scenario"]], [scenario])
        s.enterInitializationMode()
        s.exitInitializationMode()

    def steps(s, vr, n0, n):
        out = []
        for i in range(n0, n0 + n):
            t = i * 1e-3
            dz = 2e-3 * math.sin(2 * math.pi * 1.5 * t)
            s.setReal([vr["pan1.base.dz"], vr["pan1.base.vz"]], [dz, 2e-3 * 2 * math.pi * 1.5 * math.cos(2 * math.pi * 1.5 * t)])
            s.doStep(t, 1e-3)
            out.append(s.getReal([vr["pan1.contact_force"]])[0])
        return out
    """)

BODIES = {
    "full": """
        s, vr = open_fmu(CAT, "full")
        start(s, vr)
        steps(s, vr, 0, 1000)
        s.terminate()
        s.freeInstance()
    """,
    "exit": """
        s, vr = open_fmu(CAT, "exit")
        start(s, vr)
        steps(s, vr, 0, 1000)
    """,
    "state": """
        s, vr = open_fmu(CAT, "state")
        start(s, vr)
        steps(s, vr, 0, 300)
        saved = s.getFMUstate()
        first = steps(s, vr, 300, 200)
        s.setFMUstate(saved)
        again = steps(s, vr, 300, 200)
        assert first == again, "a restored state stepped differently"
    """,
    "serialise": """
        a, vr = open_fmu(CAT, "a")
        start(a, vr)
        steps(a, vr, 0, 100)
        blob = a.serializeFMUstate(a.getFMUstate())
        first = steps(a, vr, 100, 50)
        b, _ = open_fmu(CAT, "b")
        start(b, vr)
        b.setFMUstate(b.deSerializeFMUstate(blob))
        assert steps(b, vr, 100, 50) == first, "a deserialised state stepped differently"
        a.terminate()
        a.freeInstance()
    """,
    "cycles": """
        for k in range(8):
            s, vr = open_fmu(CAT, f"cycle{k}")
            start(s, vr)
            steps(s, vr, 0, 20)
            s.terminate()
            s.freeInstance()
    """,
    "failed": """
        s, vr = open_fmu(CAT, "failed")
        try:
            start(s, vr, "/no/such/scenario.toml")  # an FMU that raises here answers fmi2Fatal
        except Exception:
            pass
        s.freeInstance()
    """,
    "three": """
        s, vr = open_fmu(CAT, "cat")
        car, cvr = open_fmu(CAR, "car")
        aero, avr = open_fmu(AERO, "aero")
        for f, r in ((s, vr), (car, cvr), (aero, avr)):
            start(f, r)
        for i in range(300):
            t = i * 1e-3
            for f in (s, car, aero):
                f.doStep(t, 1e-3)
            motion = car.getReal([cvr[f"pan_base.{k}"] for k in ("dx", "dy", "dz", "vz", "roll", "pitch", "yaw")])
            s.setReal([vr[f"pan1.base.{k}"] for k in ("dx", "dy", "dz", "vz", "roll", "pitch", "yaw")], motion)
            s.setReal([vr["pan1.aero_lift"]], aero.getReal([avr["lift"]]))
            aero.setReal([avr["position"]], s.getReal([vr["pan1.position"]]))
    """,
}


BODIES["cold"] = BODIES["full"]  # the same life cycle; run_one gives it an empty, shared kernel cache


def script(kind: str, fmu_dir: Path) -> str:
    paths = (f"CAT = {str(fmu_dir / 'CatenaryPantograph.fmu')!r}\nCAR = {str(fmu_dir / 'CarBody.fmu')!r}\n"
             f"AERO = {str(fmu_dir / 'TunnelAero.fmu')!r}\n")
    return PRELUDE + paths + textwrap.dedent(BODIES[kind]) + "print('done', flush=True)\n"


def run_one(index: int, kind: str, fmu_dir: Path, work: Path, cold_cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONMALLOC", "NUMBA_CACHE_DIR")}
    debug_malloc = index % 3 == 0
    if debug_malloc:
        env["PYTHONMALLOC"] = "debug"
    if kind == "cold":
        env["NUMBA_CACHE_DIR"] = str(cold_cache)
    path = work / f"run{index:04d}_{kind}.py"
    path.write_text(script(kind, fmu_dir))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-X", "faulthandler", str(path)], capture_output=True, text=True,
                              env=env, timeout=900, check=False)
        rc, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc, out, err = "timeout", exc.stdout or "", exc.stderr or ""
    ok = rc == 0 and str(out).strip().endswith("done")
    return {"index": index, "kind": kind, "pythonmalloc_debug": debug_malloc, "returncode": rc, "ok": ok,
            "seconds": round(time.perf_counter() - t0, 2), "stderr_tail": "" if ok else str(err)[-3000:]}


def _beside(command: str, stop: threading.Event, log: list) -> None:
    while not stop.is_set():
        proc = subprocess.Popen(shlex.split(command), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None:
            if stop.wait(0.5):
                proc.terminate()
                proc.wait()
                break
        log.append(proc.returncode)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lifecycles", type=int, default=200, help="host processes to run (default 200)")
    parser.add_argument("--parallel", type=int, default=4, help="processes at a time (default 4)")
    parser.add_argument("--fmu-dir", type=Path, help="the built FMUs (default: built now from the sources)")
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"comma-separated subset of {','.join(KINDS)}")
    parser.add_argument("--beside", help="a command run again and again in the background meanwhile")
    parser.add_argument("--json", type=Path, help="write the report there")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown or args.lifecycles < 1 or args.parallel < 1:
        parser.error(f"--kinds {unknown} unknown (known: {', '.join(KINDS)})" if unknown
                     else "--lifecycles and --parallel must be at least 1")
    with tempfile.TemporaryDirectory(prefix="catsim_stress_") as tmp:
        work = Path(tmp)
        fmu_dir = args.fmu_dir or build_fmus(work / "dist")
        stop, beside_log = threading.Event(), []
        thread = None
        if args.beside:
            thread = threading.Thread(target=_beside, args=(args.beside, stop, beside_log), daemon=True)
            thread.start()
        t0 = time.perf_counter()
        runs: list[dict] = []
        with ThreadPoolExecutor(args.parallel) as pool:
            futures = []
            for i in range(args.lifecycles):
                kind = kinds[i % len(kinds)]
                # a cold cache per wave of parallel processes: they compile and write it at the same time
                cold = work / f"cold_cache_{i // args.parallel}"
                futures.append(pool.submit(run_one, i, kind, fmu_dir, work, cold))
            for k, f in enumerate(futures, start=1):
                r = f.result()
                runs.append(r)
                if not r["ok"]:
                    print(f"CRASH run {r['index']} ({r['kind']}): returncode {r['returncode']}\n"
                          f"{r['stderr_tail']}", file=sys.stderr)
                if k % 20 == 0 or k == len(futures):
                    print(f"{k}/{len(futures)} life cycles, {sum(not x['ok'] for x in runs)} crashed, "
                          f"{time.perf_counter() - t0:.0f} s", flush=True)
        stop.set()
        if thread is not None:
            thread.join()
    wall = time.perf_counter() - t0
    per_kind = {k: {"runs": sum(r["kind"] == k for r in runs), "crashed": sum(r["kind"] == k and not r["ok"]
                                                                            for r in runs)} for k in kinds}
    report = {"lifecycles": len(runs), "parallel": args.parallel, "crashed": sum(not r["ok"] for r in runs),
              "pythonmalloc_debug_runs": sum(r["pythonmalloc_debug"] for r in runs), "wall_time_s": round(wall, 1),
              "beside": args.beside, "beside_runs": len(beside_log), "per_kind": per_kind, "runs": runs}
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    print(f"{report['lifecycles']} life cycles ({args.parallel} at a time, {report['pythonmalloc_debug_runs']} with "
          f"PYTHONMALLOC=debug) in {wall:.0f} s: {report['crashed']} crashed; beside: "
          f"{args.beside or 'nothing'} ({len(beside_log)} runs)")
    for k, v in per_kind.items():
        print(f"  {k:10s} {v['runs']:4d} runs, {v['crashed']} crashed")
    return 1 if report["crashed"] else 0


if __name__ == "__main__":
    sys.exit(main())
