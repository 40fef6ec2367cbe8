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

    Parameters
    ----------
    needed : bool
        Whether an entry limits the libraries at all (the attribute may change between entries; an exit
        restores what its own entry changed). A stepper with compiled kernels sets it False after its
        factorisation: its steps call no BLAS routine that threads (the banded sweeps are its own code, the
        laws' dense systems have a few unknowns), while an FMU enters the limit at every ``fmi2DoStep``, where
        asking and changing both OpenBLAS libraries twice cost 3.4 us against 0.26 us (timeit, warm). With
        BLAS on two threads and on one, 16 blocks of steps taking turns gave the same step time: EN 50318
        831 and 828 us (medians), the crossing 771 and 773 us, the nonlinear EN 50318 2368 and 2373 us.
    """

    def __init__(self, needed: bool = True) -> None:
        self._libs = ThreadpoolController().select(user_api="blas").lib_controllers
        self._saved: list[list[tuple[object, int]]] = []
        self.needed = needed

    def __enter__(self) -> Self:
        if self._saved or not self.needed:
            # inside an entry of its own (a step inside a run's loop): the libraries are on one thread already,
            # and asking them again costs about 2.5 us an entry, 0.3 % of a step; or not needed at all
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
