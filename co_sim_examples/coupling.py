"""The example coupling shared by the fmpy master, the SSP description and the libcosim master.

Names (no FMI library is imported here): where the FMUs are, the bundled line, the base-motion channels the
car body hands to the catenary FMU, the catenary outputs the masters record; and the scenario's facts a
master needs, read by catsim_core's loader (:func:`scenario_facts`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
BUNDLED = ROOT / "catsim_core" / "scenarios" / "en50318_2002.toml"
BASE = ("dx", "dy", "dz", "vz", "roll", "pitch", "yaw")
CATSIM_OUT = ("pan1.contact_force", "pan1.contact_height", "pan1.panhead_height", "pan1.gap", "pan1.position",
              "pan1.base_force.z")


FACTS_CODE = """
import json, sys
from catsim_core.scenario import load_scenario
sc = load_scenario(sys.argv[1])
op, out = sc.operation, sc.output
print(json.dumps({"speed_m_s": op.speed_m_s, "start_m": op.start_m, "end_m": op.end_m,
                  "statistics_start_m": out.statistics_start_m, "statistics_end_m": out.statistics_end_m,
                  "filter_cutoff_Hz": out.filter_cutoff_Hz, "time_step_s": sc.solver.time_step_s,
                  "pantographs": len(sc.pantographs)}))
"""


def scenario_facts(scenario: str | Path | None = None) -> dict:
    """What a master needs of a scenario (speed, run, evaluation window, step), read by catsim_core's loader.

    The loader runs in a separate interpreter: the master's own process must not import catsim_core before
    the FMUs are loaded, or they would run that copy instead of the one packed in them (pythonfmu imports by
    module name). So a scenario that starts from another (``base = ...``) or has ``--set``-style values is read
    exactly as ``catsim run`` reads it, and a bad one gives the loader's one-line message.

    Raises
    ------
    ValueError
        The loader's message for a file it refuses.
    """
    path = Path(scenario) if scenario else BUNDLED
    run = subprocess.run([sys.executable, "-c", FACTS_CODE, str(path)], capture_output=True, text=True,
                         check=False)
    if run.returncode != 0:
        lines = [ln for ln in run.stderr.strip().splitlines() if ln.strip()]
        raise ValueError(lines[-1] if lines else f"cannot read scenario {path}")
    return json.loads(run.stdout)
