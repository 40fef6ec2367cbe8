"""Which optional accelerators this interpreter has, asked without importing them (the loader asks early)."""

from __future__ import annotations

import importlib.util

__all__ = ["compiled_available"]


def compiled_available() -> bool:
    """Whether numba can be imported (the compiled kernels are usable)."""
    return importlib.util.find_spec("numba") is not None
