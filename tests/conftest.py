"""Fixtures shared by several test modules: the co-simulation tests' FMUs and scenario (tests/test_cosim_*.py),
and the step's law solver in each implementation (tests/test_active_set.py, tests/test_physics_contact.py)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from fmu_support import build_fmus, short_scenario_text

from catsim_core.accelerators import compiled_available


def pytest_configure(config) -> None:
    """Every test process keeps catsim's compiled kernels in the per-user cache stamped by the sources' hash
    (:func:`catsim_core.solver.kernel_cache.use_user_cache`, as the command line, the FMU and the sweep
    workers do), and the first process, before pytest-xdist starts its workers, compiles them into it.

    With numba's default cache next to the sources, the workers compiled the same kernels into one
    ``__pycache__`` at once, and a process that then loaded them crashed now and then (a segmentation
    fault; the last seen: ``run_cosim.py --benchmark``'s direct run in the suite on a fresh clone, as a
    BrokenProcessPool). Compiled once before the workers exist, the cache is only read while they run.
    """
    from catsim_core.solver.kernel_cache import use_user_cache

    use_user_cache()
    if hasattr(config, "workerinput") or not compiled_available():
        return
    from catsim_core.solver import _compiled
    from catsim_core.solver.kernels import _warm_up

    for two_sided in (False, True):
        _warm_up(_compiled, two_sided)


@pytest.fixture(scope="session")
def dist(tmp_path_factory) -> Path:
    """The three FMUs, built once per session from the current sources (never a possibly stale dist/)."""
    return build_fmus(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def scenario(tmp_path_factory) -> Path:
    """The short EN 50318 line of the co-simulation tests (statistics window 40..50 m)."""
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(short_scenario_text(40.0, 50.0))
    return path


@pytest.fixture(params=["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not compiled_available(), reason="numba not installed"))])
def laws(request) -> Callable:
    """The law solver of a step (:func:`catsim_core.solver.active_set.solve_laws`) as the kernels hold it: the
    Python source, which the numpy kernels' step calls, or its numba build, which the compiled kernels' whole-step
    solve (``_compiled.solve_step``) calls."""
    from catsim_core.solver.kernels import LineKernels

    return LineKernels(np.ones((1, 1)), request.param).solve_laws
