"""What every command shares: logging set-up and turning library errors into one-line messages."""

from __future__ import annotations

import functools
import logging
import os
import signal
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import click

from hapticli.errors import HapticliError, OutputError, Terminated

F = TypeVar("F", bound=Callable[..., Any])

log = logging.getLogger("hapticli")


def setup_logging(verbosity: int, quiet: bool) -> None:
    """Log to stderr: warnings by default, info with -v, debug with -vv, errors only with --quiet."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbosity, 2)]
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    root = logging.getLogger("hapticli")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def handle_errors(func: F) -> F:
    """Run a command body; a HapticliError becomes 'error: ...' on stderr and its exit code. An OSError that
    no layer named (they name the file they write, see hapticli.io.outputs) is one line all the same."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except HapticliError as exc:
            click.echo(f"error: {exc.renamed(flag_of)}", err=True)
            sys.exit(exc.exit_code)
        except BrokenPipeError:  # the reader of stdout went away (`| head`): nothing to say to anyone
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(128 + signal.SIGPIPE)
        except OSError as exc:
            name = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"error: {name}{exc.strerror or exc}", err=True)
            sys.exit(OutputError.exit_code)
        except KeyboardInterrupt:
            click.echo("error: interrupted", err=True)
            sys.exit(130)
        except Terminated:
            click.echo("error: terminated (SIGTERM)", err=True)
            sys.exit(Terminated.exit_code)

    return wrapper  # type: ignore[return-value]


def flag_of(name: str) -> str:
    """The running command's flag for a library parameter name (`value_noise` -> `--value-noise`)."""
    ctx = click.get_current_context(silent=True)
    for param in ctx.command.params if ctx else ():
        if param.name == name and isinstance(param, click.Option):
            return max(param.opts, key=len)
    return name


def progress(message: str) -> None:
    """A progress line on stderr (results go to stdout or the named file)."""
    if log.isEnabledFor(logging.WARNING):
        click.echo(message, err=True)
