"""Errors the CLI turns into one-line messages and exit codes, instead of tracebacks."""


class HapticliError(Exception):
    """Base of every error a user can cause or meet; `exit_code` is what the CLI exits with."""

    exit_code = 1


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
