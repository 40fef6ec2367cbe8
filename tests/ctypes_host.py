"""A minimal FMI 2.0 co-simulation host on ctypes and the standard library alone.

``python tests/ctypes_host.py FMU [STEPS]`` extracts the FMU, instantiates it with a logger that prints every
message as ``log <status> <message>``, and, if that succeeds, initialises it and makes STEPS steps of 1 ms,
printing ``step <k> <status>``; then frees it and prints ``done``. ``instantiate failed`` is printed when
fmi2Instantiate returns NULL.

It needs no numpy and no fmpy, so it runs in a Python that lacks what the FMU needs (a bare virtual
environment, an older interpreter): the host-requirement tests use it to see what such a host is told.
"""

import atexit
import ctypes
import pathlib
import shutil
import sys
import tempfile
import zipfile
from ctypes import CFUNCTYPE, POINTER, Structure, c_char_p, c_double, c_int, c_size_t, c_void_p

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
STEP_FINISHED = CFUNCTYPE(None, c_void_p, c_int)


class Callbacks(Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", c_void_p)]


def _log(_env, _name, status, _category, message):
    text = (message or b"").decode(errors="replace").replace("%%", "%")
    print(f"log {STATUS[status] if 0 <= status < len(STATUS) else status} {text}", flush=True)


_BLOCKS: dict[int, ctypes.Array] = {}
"""The blocks handed out by ``_allocate``, kept alive until ``_free``: a buffer that nothing refers to is freed
by Python at once, and the FMU would write into freed memory (the host crashed at exit, 'free(): corrupted
unsorted chunks', once in a dozen runs)."""


def _allocate(n, size):
    block = ctypes.create_string_buffer(max(1, n * size))  # zeroed, as fmi2CallbackAllocateMemory must be
    address = ctypes.addressof(block)
    _BLOCKS[address] = block
    return address


def _free(address):
    if address:
        _BLOCKS.pop(address, None)


def main(argv):
    fmu, steps = argv[1], int(argv[2]) if len(argv) > 2 else 0
    folder = pathlib.Path(tempfile.mkdtemp(prefix="ctypes_host_"))
    # removed at exit, after the FMU's own exit handlers (registered later, run earlier): every run left one
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
        text = z.read("modelDescription.xml").decode()
    guid = text.split('guid="', 1)[1].split('"', 1)[0]
    model = text.split('modelIdentifier="', 1)[1].split('"', 1)[0]
    lib = ctypes.CDLL(str(folder / "binaries" / "linux64" / f"{model}.so"))
    lib.fmi2Instantiate.restype = c_void_p
    lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks), c_int, c_int]
    for name in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
                 "fmi2DoStep", "fmi2Terminate"):
        getattr(lib, name).restype = c_int
    lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
    lib.fmi2EnterInitializationMode.argtypes = [c_void_p]
    lib.fmi2ExitInitializationMode.argtypes = [c_void_p]
    lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
    lib.fmi2Terminate.argtypes = [c_void_p]
    lib.fmi2FreeInstance.argtypes = [c_void_p]
    lib.fmi2FreeInstance.restype = None
    callbacks = Callbacks(LOGGER(_log), ALLOCATE(_allocate), FREE(_free), STEP_FINISHED(0), None)
    resources = (folder / "resources").as_uri().encode()
    component = lib.fmi2Instantiate(b"host", 1, guid.encode(), resources, ctypes.byref(callbacks), 0, 1)
    if not component:
        print("instantiate failed", flush=True)
        return 0
    print(f"setup {STATUS[lib.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0)]}", flush=True)
    print(f"enter {STATUS[lib.fmi2EnterInitializationMode(component)]}", flush=True)
    print(f"exit {STATUS[lib.fmi2ExitInitializationMode(component)]}", flush=True)
    for k in range(steps):
        print(f"step {k} {STATUS[lib.fmi2DoStep(component, k * 1e-3, 1e-3, 1)]}", flush=True)
    lib.fmi2Terminate(component)
    lib.fmi2FreeInstance(component)
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
