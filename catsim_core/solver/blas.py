"""One BLAS thread around the solver's calls, the process's own thread counts restored after.

A second BLAS thread makes the banded solves several times slower (see the shared solver notes). The limit
is applied around the solver's calls, not process-wide, because an FMU shares its host's process: the
host's own BLAS work keeps its threads.
"""

from __future__ import annotations

from typing import Self

from threadpoolctl import ThreadpoolController


class OneBlasThread:
    """Context manager: the process's BLAS libraries on one thread inside, their own counts restored after.

    ``threadpoolctl``'s ``limit`` context does the same with an inquiry of every library on entry, about
    20-50 us, which is several percent of a step when entered per step; this one asks the libraries found at
    construction for their thread counts and changes only those above one (about 2 us), and asks nothing when
    entered again inside its own entry. Re-entrant.
    """

    def __init__(self) -> None:
        self._libs = ThreadpoolController().select(user_api="blas").lib_controllers
        self._saved: list[list[tuple[object, int]]] = []

    def __enter__(self) -> Self:
        if self._saved:
            # inside an entry of its own (a step inside a run's loop): the libraries are on one thread already,
            # and asking them again costs about 2.5 us an entry, 0.3 % of a step
            self._saved.append([])
            return self
        changed = []
        for lib in self._libs:
            n = lib.get_num_threads()
            if n is not None and n != 1:
                lib.set_num_threads(1)
                changed.append((lib, n))
        self._saved.append(changed)
        return self

    def __exit__(self, *exc) -> None:
        for lib, n in self._saved.pop():
            lib.set_num_threads(n)  # type: ignore[attr-defined]
