"""The ``catsim`` command called in-process, for the tests of its faces (run, sweep, validate, bench)."""

from __future__ import annotations

import contextlib
import io

from catsim_core import cli


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``catsim ARGV`` in this process: its exit code, standard output and standard error."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()
