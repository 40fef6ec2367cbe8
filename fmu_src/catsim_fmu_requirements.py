"""What a host's Python needs to run catsim's FMUs, checked before anything else is imported.

A pythonfmu FMU runs inside the host's Python, so the host's interpreter and packages are the FMU's. Each
entry module calls :func:`check_host` first; a host that lacks something then fails ``fmi2Instantiate`` with
one log line naming what is missing and the command that installs it, instead of an ImportError from deep
inside the FMU. The module itself uses no third-party package and no syntax newer than Python 3.6; the entry
modules open with ``from __future__ import annotations``, so an interpreter from Python 3.7 on reaches the
message (3.6 stops at that line with a SyntaxError).
"""

import importlib
import sys

MIN_PYTHON = (3, 11)

CORE_PACKAGES = (("numpy", "1.26"), ("scipy", "1.11"), ("threadpoolctl", "3.1"))
"""What catsim_core imports (pyproject.toml's core dependencies), with the lowest tested versions."""


class HostRequirementError(ImportError):
    """The host's Python cannot run the FMU; the message says what is missing and how to install it."""


def _version_tuple(text):
    parts = []
    for piece in str(text).split(".")[:3]:
        digits = ""
        for ch in piece:
            if not ch.isdigit():
                break
            digits += ch
        parts.append(int(digits or 0))
    return tuple(parts)


def problems(packages=CORE_PACKAGES, version_info=None):
    """What this interpreter lacks for ``packages``: a list of (what, pip requirement or None)."""
    version_info = sys.version_info if version_info is None else version_info
    out = []
    if tuple(version_info[:2]) < MIN_PYTHON:
        out.append(("Python {}.{} or newer (this is Python {}.{}.{})".format(
            *MIN_PYTHON, *tuple(version_info[:3])), None))
        return out
    for name, lowest in packages:
        try:
            module = importlib.import_module(name)
        except ImportError:
            out.append((f"{name} (not installed)", f"{name}>={lowest}"))
            continue
        found = getattr(module, "__version__", "0")
        if _version_tuple(found) < _version_tuple(lowest):
            out.append((f"{name} {lowest} or newer (installed: {found})",
                        f"{name}>={lowest}"))
    return out


def check_host(fmu_name, packages=CORE_PACKAGES, version_info=None):
    """Raise :class:`HostRequirementError` naming what the host lacks for FMU ``fmu_name``, if anything."""
    missing = problems(packages, version_info)
    if not missing:
        return
    exe = sys.executable or "python3"
    what = "; ".join(w for w, _ in missing)
    reqs = " ".join(f"'{r}'" for _, r in missing if r)
    fix = (f"install with: {exe} -m pip install {reqs}" if reqs else
           "run the FMU in a Python {}.{} or newer host (with numpy, scipy and threadpoolctl)".format(*MIN_PYTHON))
    # every % doubled: pythonfmu hands the text to the host's logger as a printf format
    raise HostRequirementError(f"{fmu_name} needs in its host's Python ({exe}): {what}; {fix}".replace("%", "%%"))
