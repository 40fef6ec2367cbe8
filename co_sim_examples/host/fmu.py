"""A handle on one FMI 2.0 co-simulation FMU instance through fmpy: variables by name, captured log lines.

fmpy has no multi-FMU master; :mod:`co_sim_examples.host.master` writes the coupling loop over these handles
with calls prepared once (:class:`PreparedCall`). Nothing here imports catsim_core: an FMU must load its own
packed copy.
"""

from __future__ import annotations

import atexit
import difflib
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2ValueReference,
    fmi2Warning,
)

__all__ = ["FMICallException", "PreparedCall", "Slave", "check_extraction_path"]


def check_extraction_path(unzip_dir: str | Path) -> None:
    """Refuse an extraction folder whose resource URI needs percent-encoding other than a space's.

    fmpy passes ``Path(unzip_dir, "resources").as_uri()`` to ``fmi2Instantiate``, and pythonfmu 0.7.0's native
    library does not decode its escapes but a space's: it finds no slave class under the encoded path and then
    calls a null pointer, ending the host process with a segmentation fault before any of the FMU's Python runs
    (a ten-line pythonfmu FMU does the same). Seen for a letter outside ASCII (``ü``), ``%``, ``(``, ``)`` and
    ``+``; a space works.

    Raises
    ------
    ValueError
        Naming the folder, the characters and what to do instead.
    """
    uri = Path(unzip_dir, "resources").as_uri()
    if "%" in uri.replace("%20", ""):
        path = str(Path(unzip_dir, "resources"))
        odd = sorted({c for c in path if c != " " and Path("/" + c).as_uri() != "file:///" + c})
        raise ValueError(f"the FMU would be extracted to {str(unzip_dir)!r}, whose path holds characters a file: "
                         f"URI must percent-encode ({' '.join(odd)}): pythonfmu's native library cannot load an FMU "
                         "from there and would end this process; extract it to a folder whose path has only "
                         "letters A-Z and a-z, digits, spaces and - _ . / (set TMPDIR, or pass unzip_dir)")


class Slave:
    """One instance of an FMU.

    Parameters
    ----------
    fmu : path
        The ``.fmu`` file.
    instance_name : str
    unzip_dir : str, optional
        An extraction of the FMU to share between instances; extracted to a temporary folder if omitted,
        removed when the interpreter exits: a pythonfmu FMU's modules stay imported from that folder
        after fmi2FreeInstance (e.g. its bundled scenario files are read from there by the next instance).
    logging_on : bool
        The ``loggingOn`` argument of fmi2Instantiate.

    Attributes
    ----------
    fmu : fmpy.fmi2.FMU2Slave
        The instance, for the FMI calls themselves.
    logs : list of (status, category, message)
        Every message the FMU logged.
    vr : dict
        Value reference of each variable name.
    depends_on : dict
        Output name -> the names of the variables it depends on directly (the modelDescription's
        ``ModelStructure/Outputs``; empty: no direct feedthrough).
    """

    def __init__(self, fmu: str | Path, instance_name: str, unzip_dir: str | None = None, logging_on: bool = True):
        self.name = Path(fmu).name
        self.model_description = md = read_model_description(str(fmu))
        if unzip_dir is None:
            unzip_dir = extract(str(fmu))
            atexit.register(shutil.rmtree, unzip_dir, ignore_errors=True)
        self.unzip_dir = unzip_dir
        check_extraction_path(unzip_dir)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self._integers = {v.name for v in md.modelVariables if v.type == "Integer"}
        self.depends_on = {u.variable.name: tuple(d.name for d in (u.dependencies or ())) for u in md.outputs}
        self.logs: list[tuple[int, str, str]] = []
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate(callbacks=self._callbacks(), loggingOn=logging_on)

    def _callbacks(self) -> fmi2CallbackFunctions:
        from fmpy import calloc, free

        def logger(_env, _name, status, category, message):
            # the message is a printf format without arguments: "%%" stands for "%". fmpy's addLoggerProxy,
            # which formats in C, keeps one global callback, so with several FMUs it calls a freed one.
            text = (message or b"").decode(errors="replace").replace("%%", "%")
            self.logs.append((int(status), (category or b"").decode(), text))

        cb = fmi2CallbackFunctions()
        thunks = (fmi2CallbackLoggerTYPE(logger), fmi2CallbackAllocateMemoryTYPE(calloc),
                  fmi2CallbackFreeMemoryTYPE(free))
        cb.logger, cb.allocateMemory, cb.freeMemory = thunks
        self._thunks = thunks  # alive as long as the instance
        return cb

    def last_complaint(self) -> str:
        """The last message this instance logged with fmi2Discard, fmi2Error or fmi2Fatal ("" if none)."""
        return next((text for status, _category, text in reversed(self.logs) if status >= 2), "")

    def refs(self, names: Iterable[str]) -> list[int]:
        """The value references of ``names``.

        Raises
        ------
        KeyError
            A name that is no variable of the FMU; the message names the FMU and the closest names it has.
        """
        out = []
        for n in names:
            vr = self.vr.get(n)
            if vr is None:
                close = difflib.get_close_matches(n, self.vr, n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise KeyError(f"{self.name} has no variable {n!r}{hint}")
            out.append(vr)
        return out

    def set(self, values: Mapping[str, Any]) -> None:
        """Set variables by name, as Real, Integer, Boolean or String: by the value's Python type, and an int as
        Integer where the variable is one (else as Real).

        Raises
        ------
        KeyError
            A name that is no variable of the FMU (nothing is set then).
        TypeError
            A value of another type (nothing is set then).
        """
        reals, integers, booleans, strings = {}, {}, {}, {}
        for name, value in values.items():
            if isinstance(value, bool):
                booleans[name] = value
            elif isinstance(value, int) and name in self._integers:
                integers[name] = value
            elif isinstance(value, float | int):
                reals[name] = float(value)
            elif isinstance(value, str):
                strings[name] = value
            else:
                raise TypeError(f"{self.name}: {name} = {value!r}: a float, int, bool or str is needed")
        refs = {kind: self.refs(group) for kind, group in (("r", reals), ("i", integers), ("b", booleans),
                                                           ("s", strings))}
        if reals:
            self.fmu.setReal(refs["r"], list(reals.values()))
        if integers:
            self.fmu.setInteger(refs["i"], list(integers.values()))
        if booleans:
            self.fmu.setBoolean(refs["b"], list(booleans.values()))
        if strings:
            self.fmu.setString(refs["s"], list(strings.values()))

    def initialize(self, start_time: float = 0.0, parameters: Mapping | None = None,
                   inputs: Mapping | None = None) -> None:
        """setupExperiment, parameters and inputs, enter and exit initialisation mode."""
        self.enter_initialization(start_time, parameters, inputs)
        self.fmu.exitInitializationMode()

    def enter_initialization(self, start_time: float = 0.0, parameters: Mapping | None = None,
                             inputs: Mapping | None = None) -> None:
        """setupExperiment, parameters and inputs, enter initialisation mode (the master exits it)."""
        self.fmu.setupExperiment(startTime=start_time)
        self.set(parameters or {})
        self.set(inputs or {})
        self.fmu.enterInitializationMode()

    def prepared_call(self, function: str, names: Iterable[str], buffer) -> PreparedCall:
        """An FMI get or set call of ``names`` on ``buffer`` (a ctypes array or pointer), to make every step."""
        return PreparedCall(self, function, names, buffer)

    def messages(self) -> str:
        """Every logged message, one a line."""
        return "\n".join(m for _s, _c, m in self.logs)

    def free(self, terminate: bool = True, release: bool = False) -> None:
        """End the instance: fmi2Terminate (skip it after an fmi2Fatal), and fmi2FreeInstance if ``release``.

        By default the instance is left to the end of the process. With pythonfmu 0.7.0, fmi2FreeInstance
        after an fmi2Fatal releases the Python objects a second time (pythonfmu released them when it turned
        the exception into fmi2Fatal) and corrupts the heap; catsim's FMUs raise only where pythonfmu leaves no
        other way (a failed initialisation, a host without their requirements). Without a fatal error freeing
        is safe, and so is exiting without it: each catsim FMU releases pythonfmu's state itself when the
        interpreter exits (``catsim_pythonfmu_defects.release_pythonfmu_at_exit``).
        """
        if terminate:
            self.fmu.terminate()
        if release:
            self.fmu.freeInstance()


class PreparedCall:
    """One FMI get or set call of a fixed list of variables on a fixed buffer, made on every step.

    It calls the FMU's C function directly (fmpy has set its argument types) with value references and
    buffer prepared once: fmpy's list-based ``getReal`` / ``setReal`` build new ctypes arrays and lists on
    every call, and its wrappers add a Python call per FMI call.

    Parameters
    ----------
    slave : Slave
    function : str
        The FMI function, e.g. ``"fmi2GetReal"``, ``"fmi2SetReal"``, ``"fmi2GetBoolean"``.
    names : iterable of str
        The variables, in the order of the buffer.
    buffer : ctypes array or pointer
        Of the function's value type, at least as long as ``names``; kept alive with the call.

    Attributes
    ----------
    call : (C function, arguments, name)
        For a loop that makes the call itself (and checks the status as :meth:`__call__` does).
    """

    def __init__(self, slave: Slave, function: str, names: Iterable[str], buffer):
        refs = slave.refs(names)
        vr = (fmi2ValueReference * len(refs))(*refs)
        self._buffer = buffer
        self.call = (getattr(slave.fmu.dll, function), (slave.fmu.component, vr, len(refs), buffer), function)

    def __call__(self) -> None:
        """Make the call.

        Raises
        ------
        FMICallException
            A status above fmi2Warning, as fmpy raises it (``function`` and ``status`` attributes).
        """
        function, args, name = self.call
        status = function(*args)
        if status > fmi2Warning:
            raise FMICallException(function=name, status=status)
