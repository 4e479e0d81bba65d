"""``sonarmap ARGS`` run in the test process, answering as ``python -m sonarmap ARGS`` would.

A fresh ``python -m sonarmap`` costs a second or more of start-up (numpy, shapely, the plugins,
numba's kernel cache) before it does anything, and the command-line tests ran hundreds of them.
:func:`run_cli` calls :func:`sonarmap.cli.main` instead and returns what the process would
have given: the exit status (argparse's ``SystemExit`` included), stdout and stderr as text,
every warning raised during the run written on stderr as Python prints it, and an uncaught
exception as its traceback on stderr with status 1. A test that checks "no traceback, no
warning, exit status N" therefore checks the same thing in-process. The tests where the process
boundary is itself the subject (a closed pipe, a signal, start-up imports, the interpreter's own
warning filters) keep a real subprocess, and a few probes of test_hardening run both ways.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import traceback
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path

__all__ = ["run_cli"]


@contextlib.contextmanager
def _environment(env: Mapping[str, str] | None) -> Iterator[None]:
    """``os.environ`` updated with ``env`` inside the block, restored after it."""
    old = {k: os.environ.get(k) for k in env or {}}
    os.environ.update(env or {})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_cli(
    *args: str | Path,
    cwd: str | Path | None = None,
    env: Mapping[str, str] | None = None,
    deprecation_is_error: bool = False,
) -> subprocess.CompletedProcess[str]:
    """Run ``sonarmap ARGS`` in this process, in ``cwd``, with ``env`` added to the environment.

    Parameters
    ----------
    *args : str or Path
        The command line after ``sonarmap``.
    cwd : str or Path, optional
        The working directory during the run (restored after it).
    env : mapping, optional
        Environment variables set during the run (restored after it).
    deprecation_is_error : bool
        Raise a ``DeprecationWarning`` as an error (``PYTHONWARNINGS=error::DeprecationWarning``);
        otherwise every warning is shown on stderr, as under ``PYTHONWARNINGS=default``.

    Returns
    -------
    subprocess.CompletedProcess
        ``returncode``, ``stdout`` and ``stderr`` (text), as ``subprocess.run`` returns them.
    """
    from sonarmap.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    with (
        _environment(env),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always")
        if deprecation_is_error:
            warnings.simplefilter("error", DeprecationWarning)
        try:
            if cwd is not None:
                os.chdir(cwd)
            code: int | str | None = main(argv)
        except SystemExit as exc:  # argparse: --help (0), usage errors (2)
            code = exc.code
        except Exception:  # what the interpreter would print, and its exit status
            sys.stderr.write(traceback.format_exc())
            code = 1
        finally:
            os.chdir(here)
        for w in caught:
            sys.stderr.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno))
    if isinstance(code, str):  # SystemExit("message"): printed, status 1
        err.write(code + "\n")
        code = 1
    return subprocess.CompletedProcess(
        ["sonarmap", *argv], code or 0, out.getvalue(), err.getvalue()
    )
