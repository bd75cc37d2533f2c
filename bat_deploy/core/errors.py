"""User-facing errors. Each names the file, the field and what was expected; the CLI prints the
message as one paragraph and exits with code 2, before anything moves."""

from __future__ import annotations

from pathlib import Path


class BatDeployError(Exception):
    """Base class of errors the CLI reports without a traceback (exit code 2)."""

    exit_code = 2


class ConfigError(BatDeployError):
    """A bundle, task, spec or config file is invalid.

    Args:
        source: File (or logical source) the problem is in.
        field: Dotted path of the offending field, e.g. ``controllers.pi_d.obs.terms[3].dim``.
        problem: What is wrong, including the expected value.
    """

    def __init__(self, source: str | Path, field: str, problem: str) -> None:
        self.source = str(source)
        self.field = field
        self.problem = problem
        where = f"{self.source}" + (f", field '{field}'" if field else "")
        super().__init__(f"{where}: {problem}")


class FaultError(BatDeployError):
    """A runtime fault that could not be handled by damping (e.g. the backend failed to connect)."""
