"""What catsim's FMUs do against two defects of pythonfmu 0.7.0's native library, first of all.

pythonfmu's library (``binaries/<platform>/<model>.so`` of every pythonfmu FMU) runs inside the host's Python
and, in that version, writes into freed memory in two places. Each entry module imports this module before
anything else and calls :func:`release_pythonfmu_at_exit` at its top level ahead of its host check
(``catsim_fmu_requirements.check_host``): the library's state exists from the first ``fmi2Instantiate`` on,
also in a host the check then refuses, and that host must exit as cleanly as any other. It calls
:func:`balance_pythonfmu_import` after the check (a refused import never reaches the release it balances).
So this module, like the host check, uses the standard library only and no syntax newer than Python 3.6
(the entry modules' ``from __future__ import annotations`` makes 3.7 the oldest interpreter that gets the
check's message; from 3.8 on, where ``threading`` gives a thread's native id, a refused host also releases
the library's state at exit).
"""

import atexit
import ctypes
import os
import threading


def balance_pythonfmu_import(module_globals, module_locals):
    """Give back the reference to an entry module's namespace that pythonfmu 0.7.0 takes at each instantiation.

    Call it at the top level of an FMU's entry module with ``globals(), locals()``. At every fmi2Instantiate,
    pythonfmu's ``findClass`` imports the entry module, executes its source once more with the module's
    namespace as globals and a fresh dict as locals (to find the slave class), and then releases one
    reference to the namespace that it only borrowed (``Py_DECREF`` on the result of ``PyModule_GetDict``).
    Each instantiation leaves the namespace's reference count one lower than the references to it; once
    the count reaches zero while functions still refer to it, Python frees a dict in use. That execution
    is the one where ``locals()`` is not ``globals()``: this call then stores one more reference, which
    balances the one released (a list kept in the namespace; the count is exact, never one short). An
    import that fails (the host check refusing the host) never reaches that release, and stores nothing.

    Parameters
    ----------
    module_globals, module_locals : dict
        The entry module's ``globals()`` and ``locals()`` at its top level.
    """
    if module_locals is not module_globals:
        module_globals.setdefault("_pythonfmu_namespace_references", []).append(module_globals)


def release_pythonfmu_at_exit():
    """Reset pythonfmu's interpreter state of this FMU's native library while the host's Python exits.

    pythonfmu 0.7.0's library keeps a static ``std::shared_ptr`` to its interpreter state, made at the first
    fmi2Instantiate (whether or not the instantiation then succeeds), and resets it in a library destructor.
    The library is never unloaded before the process exits (it holds GNU unique symbols), and at exit the C++
    runtime destroys the static pointer first, freeing its control block, and only then does the loader run
    the destructor, which writes into that freed block (valgrind: "Invalid read ... in
    finalizePythonInterpreter ... by _dl_fini"; the same trace as NTNU-IHB/PythonFMU#229). Now and then the
    write corrupts a malloc bin list and glibc aborts the exiting host ("corrupted double-linked list",
    "corrupted unsorted chunks"), whatever its master did before. An interpreter ``atexit`` handler runs
    before the C runtime's handlers: calling the library's exported ``finalizePythonInterpreter`` there
    releases the state while it is alive, and the destructor later finds an empty pointer.

    Registered only in a host whose Python was started on the process's main thread (a Python program, or a
    program embedding Python itself); where pythonfmu started the interpreter (a C host), pythonfmu's own
    worker thread finalises it and the release would run inside that finalisation. Elsewhere than Linux it
    does nothing, and so it does where no FMU's library is loaded (``build_fmu.py`` importing the module).
    Registering again is harmless: the handler is one function, registered last.
    """
    main_thread_id = getattr(threading.main_thread(), "native_id", None)  # Python 3.8+
    if not os.path.exists("/proc/self/maps") or main_thread_id != os.getpid():
        return
    atexit.unregister(_release_pythonfmu_libraries)
    atexit.register(_release_pythonfmu_libraries)


def loaded_pythonfmu_binaries():
    """Shared objects mapped into this process from an FMU's ``binaries/`` folder (Linux; else empty).

    Returns
    -------
    list of str
        Their paths, each once, in the order of ``/proc/self/maps``.
    """
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
    except OSError:
        return []
    paths = []
    for line in lines:
        fields = line.split(maxsplit=5)
        if len(fields) < 6:
            continue
        path = fields[5]
        if path.endswith(" (deleted)"):  # noqa: FURB188 (str.removesuffix is Python 3.9+)
            path = path[: -len(" (deleted)")]  # the FMU's extraction may be gone by exit
        if "/binaries/" in path and path.endswith(".so") and path not in paths:
            paths.append(path)
    return paths


def _release_pythonfmu_libraries():
    for path in loaded_pythonfmu_binaries():
        try:
            # RTLD_NOLOAD: a handle on the library already loaded, never a load
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
            release = lib.finalizePythonInterpreter
        except (OSError, AttributeError):  # not loaded under that name, or not a pythonfmu binary
            continue
        release.restype = None
        release()
