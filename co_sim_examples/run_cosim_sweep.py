"""A sweep of co-simulations over speed: each case the three-FMU run of run_cosim.py, on a Dask worker.

``python co_sim_examples/run_cosim_sweep.py --speeds 200,250,300 [--stop-time S] [--workers N]
[--scheduler ADDRESS] [--out DIR]`` runs :func:`co_sim_examples.run_cosim.run` (car body, tunnel and catenary
FMUs coupled by the fmpy master) once per speed, each as one task on a dask.distributed cluster (a
``LocalCluster`` of worker processes with one thread each, or a running scheduler), and writes
``cosim_sweep.json`` and ``cosim_sweep.csv`` (the contact-force statistics per speed) into DIR. With a
scenario of several pantographs every one is coupled to its own car body and tunnel (as in run_cosim.py); the
statistics are then every pantograph's (``pantograph_statistics`` in the JSON, columns ``pan<k>.<figure>`` in
the CSV for the second and further ones).

Each worker is a fresh process, so the FMUs it loads run their own packed catsim_core; the cases of one
worker share the FMUs' modules (one build, so the same code) and each makes its own instances. Build the FMUs
first: ``python build_fmu.py``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from co_sim_examples.host.coupling import DIST, ROOT, ScenarioError, missing_fmus, scenario_facts
from co_sim_examples.run_cosim import positive_int_argument, stop_time_argument


def cosim_case(speed_km_h: float, fmu_dir: str, scenario: str | None, stop_time_s: float | None) -> dict:
    """One co-simulation at ``speed_km_h`` (a Dask task): its statistics, wall time and the position it reached;
    a case that fails returns ``{"speed_km_h", "error"}`` (its error line), so that the worker logs no
    traceback for it."""
    from co_sim_examples.run_cosim import run

    try:
        r = run(scenario, fmu_dir=fmu_dir, speed_m_s=speed_km_h / 3.6, stop_time_s=stop_time_s)
    except Exception as err:  # noqa: BLE001 - one failed case does not stop the sweep
        return {"speed_km_h": speed_km_h, "error": f"{type(err).__name__}: {err}"}
    every = [None if s is None else s.as_dict() for s in r.pantograph_statistics]
    case = {"speed_km_h": speed_km_h, "steps": len(r.time_s) - 1, "wall_time_s": r.wall_time_s,
            "end_position_m": float(r.channels["catsim.pan1.position"][-1]), "statistics": every[0]}
    if len(every) > 1:
        case["pantograph_statistics"] = every
    return case


def sweep(speeds_km_h, *, fmu_dir: str | Path = DIST, scenario: str | Path | None = None,
          stop_time_s: float | None = None, workers: int | None = None, scheduler: str | None = None) -> list[dict]:
    """Co-simulate every speed on a Dask cluster; the cases in the order of ``speeds_km_h``.

    A case that fails is recorded with its error line (``{"speed_km_h", "error"}``); the others go on.

    Notes
    -----
    Expected figures: the default sweep, ``sweep([200, 250, 300])`` (bundled EN 50318 line, whole passages),
    gives mean contact forces of 128.175, 133.183 and 137.685 N, standard deviations of 27.4281, 28.1133 and
    34.3503 N, and no contact loss (``python co_sim_examples/run_cosim_sweep.py``,
    measured; the 300 km/h case is :func:`co_sim_examples.run_cosim.run`'s default case).
    """
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client, cluster = Client(scheduler, timeout="30s"), None
        except (ValueError, OSError, TimeoutError) as err:  # an address that is none, or nobody answering
            raise ValueError(f"--scheduler {scheduler}: no dask scheduler answers there ({type(err).__name__}: "
                             f"{' '.join(str(err).split())[:200]}); give the address a scheduler prints, "
                             "tcp://HOST:PORT") from None
    else:
        # ":0": a free port for the scheduler's web server (None still asks for 8787, see catsim_core.study)
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
    try:
        futures = [client.submit(cosim_case, float(v), str(fmu_dir), None if scenario is None else str(scenario),
                                 stop_time_s, pure=False) for v in speeds_km_h]
        results = []
        for v, future in zip(speeds_km_h, futures):
            try:
                results.append(future.result())
            except Exception as err:  # noqa: BLE001 - one failed case does not stop the sweep
                results.append({"speed_km_h": float(v), "error": f"{type(err).__name__}: {err}"})
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write(results: list[dict], out_dir: Path) -> list[Path]:
    """``cosim_sweep.json`` (every case) and ``cosim_sweep.csv`` (one row per speed) in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "cosim_sweep.json").write_text(json.dumps(results, indent=2) + "\n")
    stat_keys = sorted({k for r in results if r.get("statistics") for k in r["statistics"]})
    n_pan = max((len(r.get("pantograph_statistics", ())) for r in results), default=0)
    further = [(k, key) for k in range(2, n_pan + 1) for key in stat_keys]  # the trailing pantographs' figures
    with (out_dir / "cosim_sweep.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["speed_km_h", "steps", "wall_time_s", *stat_keys, *(f"pan{k}.{key}" for k, key in further),
                    "error"])
        for r in results:
            s = r.get("statistics") or {}
            every = r.get("pantograph_statistics") or []
            w.writerow([r["speed_km_h"], r.get("steps", ""), r.get("wall_time_s", ""),
                        *(s.get(k, "") for k in stat_keys),
                        *((every[k - 1] or {}).get(key, "") if k <= len(every) else "" for k, key in further),
                        r.get("error", "")])
    return [out_dir / "cosim_sweep.json", out_dir / "cosim_sweep.csv"]


def main(argv: list[str] | None = None) -> int:
    """``python co_sim_examples/run_cosim_sweep.py [--speeds V1,V2,...] [--scenario F] [--fmu-dir D]
    [--stop-time S] [--workers N] [--scheduler ADDRESS] [--out D]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", default="200,250,300", help="comma-separated speeds in km/h")
    parser.add_argument("--scenario", help="scenario TOML (default: the one the catenary FMU was built from; the bundled EN 50318 line for a default build)")
    parser.add_argument("--fmu-dir", default=str(DIST), help="folder with the three FMUs (default: dist/)")
    parser.add_argument("--stop-time", type=stop_time_argument, help="simulated time per case (s); default: the whole passage")
    parser.add_argument("--workers", type=positive_int_argument, help="local worker processes (default: the machine's cores)")
    parser.add_argument("--scheduler", help="a running dask scheduler (tcp://HOST:PORT)")
    parser.add_argument("--out", default=str(ROOT / "results" / "cosim_sweep"), help="output folder")
    args = parser.parse_args(argv)
    try:
        speeds = [float(v) for v in args.speeds.split(",") if v.strip()]
    except ValueError:
        speeds = []
    if not speeds or not all(math.isfinite(v) and v > 0.0 for v in speeds):
        parser.error(f"--speeds {args.speeds!r}: comma-separated speeds above 0 km/h, e.g. 200,250,300")
    # before the cluster starts: a missing FMU or scenario would fail every case on the workers
    missing = missing_fmus(args.fmu_dir)
    if missing:
        parser.error(f"not found: {', '.join(missing)} (build the FMUs with build_fmu.py, or give --fmu-dir)")
    if args.scenario and not Path(args.scenario).is_file():
        parser.error(f"--scenario {args.scenario}: no such file")
    try:
        scenario_facts(args.scenario, args.fmu_dir)
    except ScenarioError as err:
        print(f"run_cosim_sweep: error: {err}", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    try:
        results = sweep(speeds, fmu_dir=args.fmu_dir, scenario=args.scenario, stop_time_s=args.stop_time,
                        workers=args.workers, scheduler=args.scheduler)
    except ValueError as err:  # a scheduler that is not there
        print(f"run_cosim_sweep: error: {err}", file=sys.stderr)
        return 1
    for r in results:
        every = r.get("pantograph_statistics") or [r.get("statistics")]
        for k, s in enumerate(every, start=1):
            which = f" pan{k}" if len(every) > 1 else ""
            print(f"{r['speed_km_h']:6.1f} km/h{which}: " + (r["error"] if "error" in r else
                  "no statistics (the run ends before the window)" if s is None else
                  f"F_m {s['mean_N']:.1f} N, sigma {s['std_N']:.1f} N, contact loss {s['contact_loss_percent']:.2f} %"))
    for path in write(results, Path(args.out)):
        print(f"wrote {path}")
    print(f"{len(results)} co-simulation{'s' if len(results) != 1 else ''} in {time.perf_counter() - t0:.1f} s")
    return 1 if all("error" in r for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
