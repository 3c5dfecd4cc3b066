"""`hapticli`: the command group. Each subcommand lives in its own module under hapticli/cli/, imported only
when the command line names it (or `--help` lists it).

A command module imports only click and light hapticli modules at import time; the numerical stack (numpy,
scipy, trimesh, numba, mcap) is imported inside the command's body. So `--version`, `--help`, every
`COMMAND --help` and shell completion start as fast as Python and click do
(tests/test_cli_startup.py checks what they import, benchmarks/startup.py times them).
"""

from __future__ import annotations

import importlib
import os

# BLAS on one thread in the tool's processes, unless the user sets it: the commands parallelise on their own
# (local experts in forked processes, grid rows in threads, the recorder's streams), and OpenBLAS's own
# threads only wait for them and for other programs. Measured on 2 cores under load: a 3000 x 3000 Cholesky
# took 2.2 s on two OpenBLAS threads against 0.2 s on one, `reconstruct` of 500 contacts 3.4 s against 1.6 s,
# and importing numpy, scipy and trimesh 0.55 s against 0.43 s. Set before numpy is imported, which reads
# it once.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click

from hapticli import __version__
from hapticli.cli.common import one_line_usage_errors, with_verbosity
from hapticli.cli.kernels import announce_kernel_compilation

# name -> "module:attribute" of the click command, in the order `--help` lists them (the pipeline first)
COMMANDS = {
    "record": "hapticli.cli.record:cmd",
    "detect": "hapticli.cli.detect:cmd",
    "reconstruct": "hapticli.cli.reconstruct:reconstruct",
    "evaluate": "hapticli.cli.evaluate:cmd",
    "info": "hapticli.cli.info:info",
    "export": "hapticli.cli.export:cmd",
    "recover": "hapticli.cli.recover:recover",
    "study": "hapticli.cli.study:cmd",
    "firmware": "hapticli.cli.firmware:firmware",
}


class LazyGroup(click.Group):
    """A group whose commands are imported from COMMANDS when they are looked up, and whose usage errors
    (its own and its commands') are one `error:` line."""

    def make_context(self, *args, **kwargs) -> click.Context:  # type: ignore[override]
        with one_line_usage_errors():
            return super().make_context(*args, **kwargs)

    def invoke(self, ctx: click.Context):  # type: ignore[override]
        with one_line_usage_errors():
            return super().invoke(ctx)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module, _, attribute = COMMANDS[cmd_name].partition(":")
        return with_verbosity(getattr(importlib.import_module(module), attribute))


@with_verbosity
@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="hapticli")
def cli() -> None:
    """Tactile shape exploration with an IMU-on-a-spring fingertip sensor.

    record -> session.mcap -> detect -> contacts.ply -> reconstruct -> mesh.stl -> evaluate
    """
    announce_kernel_compilation()  # a command runs (not --help, --version or completion)


def main() -> None:
    cli(prog_name="hapticli")
