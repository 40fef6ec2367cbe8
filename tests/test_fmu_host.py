"""What a host's Python needs, said by the FMU itself: each case in a virtual environment made for it.

The host is tests/ctypes_host.py, a master on ctypes alone, so it runs where numpy or the right Python
version is missing. The environments get their packages by links to this interpreter's installed ones (no
download), only those the case has.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmu_support import ROOT, build_fmus

HOST = ROOT / "tests" / "ctypes_host.py"
SITE = Path(np.__file__).resolve().parents[1]  # this interpreter's site-packages
PYTHON_310 = Path("/root/.pyenv/versions/3.10.13/bin/python")


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return build_fmus(tmp_path_factory.mktemp("dist"), only="catenary") / "CatenaryPantograph.fmu"


def _venv(folder: Path, packages: tuple[str, ...]) -> Path:
    """A virtual environment of this Python with links to ``packages`` (top-level names) of its site-packages."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True)
    site = next((folder / "lib").glob("python3*/site-packages"))
    for name in packages:
        for entry in (SITE / name, SITE / f"{name}.libs", SITE / f"{name}.py"):
            if entry.exists():
                (site / entry.name).symlink_to(entry)
    return folder / "bin" / "python"


def _host(python: Path, fmu: Path, steps: int = 0) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    run = subprocess.run([str(python), str(HOST), str(fmu), str(steps)], capture_output=True, text=True, env=env,
                         timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-3000:]  # whatever the FMU says, the host lives on
    return run.stdout.splitlines()


def test_a_host_without_numpy_is_told_what_to_install(fmu, tmp_path):
    python = _venv(tmp_path / "bare", ())
    out = _host(python, fmu)
    assert out[-1] == "instantiate failed"
    text = "\n".join(out)  # pythonfmu logs the message as fmi2Fatal, after a line of its own
    assert text.count("log Fatal") == 1
    assert "numpy (not installed); scipy (not installed); threadpoolctl (not installed)" in text
    assert f"install with: {python} -m pip install 'numpy>=1.26' 'scipy>=1.11' 'threadpoolctl>=3.1'" in text


def test_a_host_without_scipy_is_told_to_install_scipy(fmu, tmp_path):
    python = _venv(tmp_path / "numpy_only", ("numpy",))
    out = _host(python, fmu)
    assert out[-1] == "instantiate failed"
    text = "\n".join(out)
    assert "scipy (not installed); threadpoolctl (not installed)" in text and "numpy (not" not in text
    assert f"{python} -m pip install 'scipy>=1.11' 'threadpoolctl>=3.1'" in text


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
@pytest.mark.parametrize("host", ["numpy_only", "bare", "python_3_10"])
def test_a_refused_host_exits_without_touching_freed_memory(fmu, tmp_path, host):
    """pythonfmu 0.7.0 makes its interpreter state at fmi2Instantiate even when the host check then refuses the
    host, and its library destructor writes into that state's freed control block at exit (valgrind: invalid
    read in finalizePythonInterpreter, at _dl_fini; now and then 'free(): corrupted unsorted chunks' aborts the
    host). The entry module registers the release before its host check, so a refused host exits cleanly too
    (the FMU built before that showed the invalid read on every such exit): a Python without scipy, one without
    numpy, and an old interpreter."""
    if host == "python_3_10":
        if not PYTHON_310.exists():
            pytest.skip("needs a Python 3.10 interpreter")
        python = PYTHON_310
    else:
        python = _venv(tmp_path / host, ("numpy",) if host == "numpy_only" else ())
    log = tmp_path / "valgrind.log"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    run = subprocess.run(["valgrind", f"--log-file={log}", str(python), str(HOST), str(fmu), "0"],
                         capture_output=True, text=True, env={**env, "PYTHONMALLOC": "malloc"}, timeout=600,
                         check=False)
    assert run.returncode == 0 and run.stdout.splitlines()[-1] == "instantiate failed", run.stderr[-2000:]
    text = log.read_text()
    assert "ERROR SUMMARY" in text and "finalizePythonInterpreter" not in text


def test_a_host_without_numba_runs_on_the_numpy_kernels_and_says_so_once(fmu, tmp_path):
    python = _venv(tmp_path / "no_numba", ("numpy", "scipy", "threadpoolctl"))
    out = _host(python, fmu, steps=5)
    assert out[-1] == "done"
    assert [line for line in out if line.startswith("step ")] == [f"step {k} OK" for k in range(5)]
    notes = [line for line in out if "numba is not installed" in line]
    assert len(notes) == 1 and "numpy kernels" in notes[0]
    assert any("numpy kernels" in line and "model built" in line for line in out)


@pytest.mark.skipif(not PYTHON_310.exists(), reason="needs a Python 3.10 interpreter")
def test_an_old_python_is_told_the_version_it_needs(fmu):
    out = _host(PYTHON_310, fmu)
    assert out[-1] == "instantiate failed"
    text = "\n".join(out)
    assert "Python 3.11 or newer (this is Python 3.10" in text
    assert "tomllib" not in text and "Traceback" not in text


@pytest.mark.parametrize("name", ["catsim_pythonfmu_defects.py", "catsim_fmu_requirements.py"])
def test_what_an_entry_module_runs_first_parses_as_python_3_6(name):
    """An old interpreter must get as far as the host check's message, so these two use no newer syntax (the
    entry modules' ``from __future__ import annotations`` makes 3.7 the floor for the message itself)."""
    ast.parse((ROOT / "fmu_src" / name).read_text(), feature_version=(3, 6))
