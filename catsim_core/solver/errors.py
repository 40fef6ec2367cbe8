"""The ways a time step can fail: what ``catsim run`` reports as one error line and the FMU as fmi2Discard; and
the static solve's failure, which the command line reports the same way.

Kept apart from the steppers so that the command line and the FMU can name them without importing the
solver (which pulls in scipy and the model).
"""

from __future__ import annotations

__all__ = ["REFUSALS", "ContactSearchError", "DewirementError", "StaticConvergenceError", "StepError"]


class StepError(RuntimeError):
    """A time step that cannot be solved; the state is left as it was before the step."""


class ContactSearchError(StepError):
    """A pantograph left the modelled contact wires."""


class DewirementError(ContactSearchError):
    """A contact wire no longer crosses a panhead: it has slipped beyond the end of the collector (dewirement).

    Without a crossing there is no contact pair, so the panhead would rise freely past the wire and meet it
    again from above; such a run is no passage, and its statistics would be meaningless.
    """


class StaticConvergenceError(RuntimeError):
    """Newton-Raphson did not reach the static equilibrium (the inputs may have none: a wire without tension)."""


REFUSALS = (ValueError, StepError, StaticConvergenceError)
"""What a run answers with a message of its own rather than a traceback: bad input (a ValueError, the loader's
ParameterError among them), a step that cannot be solved, a line without static equilibrium. The command line
prints them as one line; a study records them as a failed case, not retried."""
