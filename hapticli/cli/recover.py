"""`hapticli recover BROKEN -o FIXED`: repair a session file whose recorder was killed."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from hapticli.cli.common import handle_errors, log
from hapticli.cli.options import InputFile, file_metavar
from hapticli.io.outputs import SESSION_SUFFIXES, Output, check_outputs


@click.command("recover")
@click.argument("broken", metavar="BROKEN.mcap", type=InputFile("a session", dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    "fixed",
    required=True,
    type=click.Path(path_type=Path),
    metavar=file_metavar("FIXED", SESSION_SUFFIXES),
    help="The repaired session file to write.",
)
@handle_errors
def recover(broken: Path, fixed: Path) -> None:
    """Rewrite every readable message of BROKEN.mcap (e.g. a killed recording) into a valid file (-v also
    lists the saved messages per topic)."""
    from hapticli.session.recover import recover as recover_file

    check_outputs([Output("-o", fixed, SESSION_SUFFIXES)], [broken])
    r = recover_file(broken, fixed)
    if r.complete:
        state = "the file had its footer"
    elif r.bytes_kept == r.bytes_total:
        state = "no footer; every record was readable"
    else:
        state = f"no footer; dropped the torn last {r.bytes_total - r.bytes_kept} of {r.bytes_total} bytes"
    click.echo(
        f"saved {r.total} messages, {r.metadata} metadata records, {r.attachments} attachments to {fixed} ({state})"
    )
    if r.torn_chunks or r.orphans:
        click.echo(f"dropped {r.torn_chunks} corrupt chunks and {r.orphans} messages without a channel")
    if log.isEnabledFor(logging.INFO):
        width = max([len(t) for t in r.messages] + [5])
        for topic, n in sorted(r.messages.items()):
            click.echo(f"  {topic:<{width}}  {n:>8}")
