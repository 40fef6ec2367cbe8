"""The two layers: catsim_core is numerics and imports none of the FMI, plotting or cluster tooling."""

from __future__ import annotations

import subprocess
import sys

FORBIDDEN = ("pythonfmu", "fmpy", "libcosimpy", "matplotlib", "dask", "distributed")

SCRIPT = """
import importlib, pkgutil, sys
import catsim_core
names = sorted(m.name for m in pkgutil.walk_packages(catsim_core.__path__, "catsim_core."))
for name in names:
    importlib.import_module(name)
loaded = sorted({m.split(".")[0] for m in sys.modules} & set(sys.argv[1:]))
print(len(names), " ".join(loaded))
"""


def test_importing_every_core_module_loads_no_fmi_plotting_or_cluster_package() -> None:
    """Every module of catsim_core imported in a fresh interpreter: none of pythonfmu, fmpy, libcosimpy,
    matplotlib, dask is in sys.modules afterwards (an FMU's host gets every import of the core)."""
    run = subprocess.run([sys.executable, "-c", SCRIPT, *FORBIDDEN], capture_output=True, text=True, check=True)
    count, *loaded = run.stdout.split()
    assert int(count) >= 30  # every module was imported, not an empty walk
    assert loaded == []
