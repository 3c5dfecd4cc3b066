"""Errors the CLI turns into one-line messages and exit codes, instead of tracebacks."""

from __future__ import annotations

import re
from collections.abc import Callable

_NAME = re.compile(r"\{(\w+)\}")


class HapticliError(Exception):
    """Base of every error a user can cause or meet; `exit_code` is what the CLI exits with.

    A library names parameters in its messages as a caller spells them (`margin`), never as a CLI flag; an
    error made by `naming` keeps the template ('{margin} must exceed 1'), so the CLI can put its own flag
    names in (`renamed`) while str() gives the plain parameter names.
    """

    exit_code = 1
    template: str | None = None

    @classmethod
    def naming(cls, template: str) -> HapticliError:
        """An error whose message names parameters as {name}."""
        error = cls(_NAME.sub(r"\1", template))
        error.template = template
        return error

    def renamed(self, name_of: Callable[[str], str]) -> str:
        """The message with every {name} of the template spelt by name_of (the plain message without one)."""
        return _NAME.sub(lambda m: name_of(m.group(1)), self.template) if self.template else str(self)


class InputError(HapticliError):
    """A file, option or value that is malformed or makes no sense."""

    exit_code = 2


class ConfigError(InputError):
    """An arm, plan or simulation file that cannot be used (bad TOML, missing key, bad value)."""


class NumericalError(HapticliError):
    """A computation that cannot give a trustworthy answer (e.g. a covariance that is not positive definite)."""

    exit_code = 3


class HardwareError(HapticliError):
    """A drive, bus or sensor that fails, does not answer or reports a fault."""

    exit_code = 4


class OutputError(HapticliError):
    """An output that may not or cannot be written (an input of the same command, a full disk, no permission)."""

    exit_code = 2


class Terminated(BaseException):
    """SIGTERM while an output is being written: raised so that the temporary file is removed on the way out
    (a BaseException, like KeyboardInterrupt, so that no `except Exception` stops it)."""

    exit_code = 143  # 128 + SIGTERM
