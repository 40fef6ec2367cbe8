"""Shared support of the FMU-level tests: a fast scenario, fresh FMU builds and fresh interpreters.

FMU tests load pythonfmu FMUs, which run inside the loading interpreter and import their packed sources by
module name: a process that has imported catsim_core (or an older build) would test the wrong code. So the
FMUs are always built from the current sources into a temporary folder, and they are loaded only in new
interpreters (spawn). This module imports neither catsim_core nor fmpy, because spawned children import it.
"""

from __future__ import annotations

import multiprocessing
import re
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def short_scenario_text(statistics_start_m: float = 60.0, statistics_end_m: float = 180.0,
                        time_step_s: float = 1e-3) -> str:
    """The bundled EN 50318 line cut to 4 spans with 0.5 m elements (a fast model for FMU tests)."""
    src = (ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml").read_text()
    for key, value in (("n_spans", "4"), ("start_m", "30.0"), ("end_m", "200.0"),
                       ("statistics_start_m", str(statistics_start_m)), ("statistics_end_m", str(statistics_end_m)),
                       ("element_length_m", "0.5"), ("time_step_s", repr(time_step_s))):
        src, n = re.subn(rf"(?m)^{key}\s*=\s*[^#\n]*", f"{key} = {value}  ", src)
        assert n == 1, key
    return src


def two_pantograph_scenario_text(offset_m: float = 200.0) -> str:
    """The bundled EN 50318 line with a second, identical pantograph ``offset_m`` behind the first, which
    starts at 230 m so that both are on the line (as in tests/test_simulation.py)."""
    src = (ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml").read_text()
    block = src[src.index("[[pantographs]]"):src.index("[operation]")]
    trailing = block.replace('name = "EN 50318 two-mass"', f'name = "trailing"\noffset_m = {offset_m}')
    src = src.replace("[operation]", trailing + "\n[operation]")
    for key, value in (("start_m", "230.0"), ("end_m", "490.0"), ("statistics_start_m", "240.0"),
                       ("statistics_end_m", "285.0")):
        src, n = re.subn(rf"(?m)^{key}\s*=\s*[^#\n]*", f"{key} = {value}  ", src)
        assert n == 1, key
    return src


def build_fmus(dest: Path, only: str | None = None, scenario: Path | None = None) -> Path:
    """Build the FMUs (all, or ``only="catenary"``) from the current sources into ``dest``; CatenaryPantograph's
    variables follow ``scenario`` (default: the bundled EN 50318 line)."""
    args = [sys.executable, str(ROOT / "build_fmu.py"), "--dest", str(dest)]
    if only is not None:
        args += ["--only", only]
    if scenario is not None:
        args += ["--scenario", str(scenario)]
    subprocess.run(args, check=True, cwd=ROOT, capture_output=True)
    return dest


def in_fresh_process(func, *args):
    """``func(*args)`` in a new interpreter (spawn, one task per process)."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), max_tasks_per_child=1) as pool:
        return pool.submit(func, *args).result(timeout=300)
