"""What every command shares: -v/-q and logging, turning library errors into one-line messages and exit
codes, progress lines."""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import sys
from collections.abc import Callable, Iterator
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


def _set_verbosity(ctx: click.Context, param: click.Parameter, value: int | bool) -> None:
    """-v and -q count wherever they are given (`hapticli -v detect -v` is -vv): the totals live on the root
    context, and every occurrence sets logging up again from them."""
    totals = ctx.find_root().meta.setdefault("hapticli.verbosity", {"verbose": 0, "quiet": False})
    if param.name == "verbose":
        totals["verbose"] += int(value)
    else:
        totals["quiet"] = totals["quiet"] or bool(value)
    setup_logging(totals["verbose"], totals["quiet"])


def with_verbosity(command: click.Command) -> click.Command:
    """Give a command (the group, and every subcommand) -v/--verbose and -q/--quiet, once."""
    if not any(p.name == "verbose" for p in command.params):
        command.params += [
            click.Option(
                ["-v", "--verbose"],
                count=True,
                expose_value=False,
                callback=_set_verbosity,
                help="More detail on stderr (-v info, -vv debug).",
            ),
            click.Option(
                ["-q", "--quiet"],
                is_flag=True,
                expose_value=False,
                callback=_set_verbosity,
                help="Only errors on stderr.",
            ),
        ]
    return command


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
            sys.exit(signal_exit_code("SIGINT"))
        except Terminated:
            click.echo("error: terminated (SIGTERM)", err=True)
            sys.exit(Terminated.exit_code)

    return wrapper  # type: ignore[return-value]


class OneLineUsageError(click.UsageError):
    """A usage error (a malformed option value, a missing argument) shown as every hapticli error is: one
    `error: ...` line on stderr, exit 2 (click's own show prints the usage and a hint around it)."""

    def show(self, file: Any = None) -> None:
        click.echo(f"error: {self.format_message()}", err=True)


@contextlib.contextmanager
def one_line_usage_errors() -> Iterator[None]:
    try:
        yield
    except click.UsageError as exc:
        if isinstance(exc, OneLineUsageError):
            raise
        raise OneLineUsageError(exc.format_message(), exc.ctx) from None


def signal_exit_code(name: str) -> int:
    """The shell's exit code for a process stopped by the signal `name` ('SIGTERM' -> 143, 'SIGINT' -> 130);
    1 for a stop that no signal asked for."""
    return 128 + signal.Signals[name].value if name in signal.Signals.__members__ else 1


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


def progress_for(path: object) -> Callable[[str], None]:
    """progress() whose lines all start with the file they are about, so that several jobs sharing a
    terminal (`make -j`) can be told apart; a reporter for the library's callbacks (thread-safe: no state)."""
    return lambda message: progress(f"{path}: {message}")
