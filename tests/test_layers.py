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


FAST_VERDICT = """
import sys
from catsim_core import cli
code = cli.main(["run", sys.argv[1], "--out", sys.argv[2], "--set", "operation.sped_km_h=3"])
heavy = sorted(m for m in ("scipy.sparse", "scipy.signal", "numba", "catsim_core.model", "catsim_core.simulation")
               if m in sys.modules)
print(code, " ".join(heavy))
"""


def test_an_input_error_comes_before_the_solver_is_imported(tmp_path) -> None:
    """A bad --set key is refused (exit 2) with none of the solver, the model, scipy.sparse, scipy.signal or
    numba imported: the loader's verdict comes first (their imports took about 4 s before)."""
    from catsim_core.scenario import bundled_scenario

    run = subprocess.run([sys.executable, "-c", FAST_VERDICT, str(bundled_scenario("en50318_2002")),
                          str(tmp_path / "out")], capture_output=True, text=True, check=True)
    code, *heavy = run.stdout.split()
    assert code == "2" and heavy == [], run.stdout
    assert "unknown key" in run.stderr or "sped_km_h" in run.stderr


SIZE_RULE_FOLDERS = ("catsim_core/solver", "fmu_src")
MAX_FUNCTION_LINES, MAX_CLASS_LINES = 80, 300


def test_engine_room_functions_and_classes_stay_short_unless_their_docstring_says_why() -> None:
    """No function over 80 lines and no class over 300 in catsim_core/solver/ and fmu_src/, unless its
    docstring says why it is longer than the rule ("longer than the code's ... rule")."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    too_long = []
    for folder in SIZE_RULE_FOLDERS:
        for path in sorted((root / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    limit = MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES
                    lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                    if lines > limit and "longer than the code's" not in (ast.get_docstring(node) or ""):
                        too_long.append(f"{path.relative_to(root)}:{node.lineno} {node.name} ({lines} lines)")
    assert too_long == []


GROUND_FLOOR = ("params", "scenario", "wires", "wear", "alignment", "contact", "accelerators", "fem", "ocl",
                "pantograph")
ABOVE_SOLVER = ("model", "simulation", "history", "statistics", "results", "plotting", "summary", "study",
                "validation", "bench", "cli", "elasticity", "static_state", "wear_traffic")


def test_no_import_runs_upwards() -> None:
    """The physics ground floor (parameters, wires, alignment, FE, layout, pantograph, contact) imports nothing
    of the solver or above; the solver imports nothing of the model, the run or the reports."""
    import ast
    from pathlib import Path

    core = Path(__file__).resolve().parents[1] / "catsim_core"

    def imported(path: Path) -> set[str]:
        names = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("catsim_core"):
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                names.update(a.name for a in node.names if a.name.startswith("catsim_core"))
        return names

    def files(part: str) -> list[Path]:
        return sorted((core / part).rglob("*.py")) if (core / part).is_dir() else [core / f"{part}.py"]

    upward = []
    for part in GROUND_FLOOR:
        for path in files(part):
            upward += [f"{path.name}: {m}" for m in imported(path) if _part(m) in ("solver", *ABOVE_SOLVER)]
    for path in files("solver"):
        upward += [f"solver/{path.name}: {m}" for m in imported(path) if _part(m) in ABOVE_SOLVER]
    assert upward == []


def _part(module: str) -> str:
    """The catsim_core part a dotted name is in: ``catsim_core.solver.kernels`` is ``solver`` ("" for the package)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""
