"""`hapticli`: the command group. Each subcommand lives in its own module under hapticli/cli/."""

from __future__ import annotations

import click

from hapticli import __version__
from hapticli.cli.common import setup_logging
from hapticli.cli.detect import cmd as detect_cmd
from hapticli.cli.evaluate import cmd as evaluate_cmd
from hapticli.cli.export import cmd as export_cmd
from hapticli.cli.firmware import firmware
from hapticli.cli.info import info
from hapticli.cli.reconstruct import reconstruct
from hapticli.cli.record import cmd as record_cmd
from hapticli.cli.recover import recover
from hapticli.cli.study import cmd as study_cmd


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="hapticli")
@click.option("-v", "--verbose", count=True, help="More detail on stderr (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors on stderr.")
def cli(verbose: int, quiet: bool) -> None:
    """Tactile shape exploration with an IMU-on-a-spring fingertip sensor.

    record -> session.mcap -> detect -> contacts.ply -> reconstruct -> mesh.stl -> evaluate
    """
    setup_logging(verbose, quiet)


cli.add_command(detect_cmd)
cli.add_command(reconstruct)
cli.add_command(info)
cli.add_command(recover)
cli.add_command(firmware)
cli.add_command(evaluate_cmd)
cli.add_command(record_cmd)
cli.add_command(export_cmd)
cli.add_command(study_cmd)


def main() -> None:
    cli(prog_name="hapticli")
