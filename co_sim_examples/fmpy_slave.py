"""A thin handle on one FMI 2.0 co-simulation FMU through fmpy: variables by name, captured log lines.

fmpy has no multi-FMU master; :mod:`co_sim_examples.run_cosim` writes the coupling loop over these handles.
Nothing here imports catsim_core: an FMU must load its own packed copy.
"""

from __future__ import annotations

import atexit
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

__all__ = ["FMICallException", "Slave"]


class Slave:
    """One instance of an FMU.

    Parameters
    ----------
    fmu : path of the .fmu file
    instance_name : str
    unzip_dir : str, optional
        An extraction of the FMU to share between instances; extracted to a temporary folder if omitted,
        removed when the interpreter exits: a pythonfmu FMU's modules stay imported from that folder
        after fmi2FreeInstance (e.g. its bundled scenario files are read from there by the next instance).
    logging_on : bool
        The ``loggingOn`` argument of fmi2Instantiate.

    Attributes
    ----------
    logs : list of (status, category, message)
        Every message the FMU logged.
    vr : dict
        Value reference of each variable name.
    """

    def __init__(self, fmu: str | Path, instance_name: str, unzip_dir: str | None = None, logging_on: bool = True):
        self.model_description = read_model_description(str(fmu))
        if unzip_dir is None:
            unzip_dir = extract(str(fmu))
            atexit.register(shutil.rmtree, unzip_dir, ignore_errors=True)
        self.unzip_dir = unzip_dir
        self.vr = {v.name: v.valueReference for v in self.model_description.modelVariables}
        self.logs: list[tuple[int, str, str]] = []
        md = self.model_description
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

    def refs(self, names) -> list[int]:
        return [self.vr[n] for n in names]

    def set(self, values: dict) -> None:
        """Set variables by name (Real, Boolean or String by the value's type)."""
        reals = {k: v for k, v in values.items() if isinstance(v, float | int) and not isinstance(v, bool)}
        strings = {k: v for k, v in values.items() if isinstance(v, str)}
        if reals:
            self.fmu.setReal(self.refs(reals), [float(v) for v in reals.values()])
        if strings:
            self.fmu.setString(self.refs(strings), list(strings.values()))

    def initialize(self, start_time: float = 0.0, parameters: dict | None = None, inputs: dict | None = None) -> None:
        """setupExperiment, parameters and inputs, enter and exit initialisation mode."""
        self.fmu.setupExperiment(startTime=start_time)
        self.set(parameters or {})
        self.set(inputs or {})
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def messages(self) -> str:
        return "\n".join(m for _s, _c, m in self.logs)

    def free(self, terminate: bool = True, release: bool = False) -> None:
        """End the instance: fmi2Terminate (skip it after an fmi2Fatal), and fmi2FreeInstance if ``release``.

        By default the instance is left to the end of the process. With pythonfmu 0.7.0, fmi2FreeInstance
        after an fmi2Fatal releases the Python objects a second time (pythonfmu released them when it turned
        the exception into fmi2Fatal) and corrupts the heap; catsim's FMUs raise only where pythonfmu leaves no
        other way (a failed initialisation, a host without their requirements). Without a fatal error freeing
        is safe, and so is exiting without it: each catsim FMU releases pythonfmu's state itself when the
        interpreter exits (``catsim_fmi_common.release_pythonfmu_at_exit``).
        """
        if terminate:
            self.fmu.terminate()
        if release:
            self.fmu.freeInstance()
