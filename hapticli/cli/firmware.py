"""`hapticli firmware DIR`: write the Arduino Due sketch that streams BNO055 frames, ready to upload."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import click

from hapticli.cli.common import handle_errors, progress
from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output
from hapticli.io.outputs import Output, check_outputs

SKETCH = "hapticli_bno055"


@click.command("firmware")
@click.argument("directory", metavar="DIR", type=click.Path(file_okay=False, path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite a sketch that is already there.")
@handle_errors
def firmware(directory: Path, force: bool) -> None:
    """Write the Arduino sketch folder DIR/hapticli_bno055/ (board: Arduino Due, native USB port)."""
    source = resources.files("hapticli.hardware").joinpath("firmware", SKETCH)
    target = directory / SKETCH
    files = sorted(f for f in source.iterdir() if f.is_file())
    existing = [target / f.name for f in files if (target / f.name).exists()]
    if existing and not force:
        raise InputError(f"{existing[0]} exists (use --force to overwrite)")
    if directory.exists() and not directory.is_dir():
        raise InputError(f"{directory} is not a directory")
    check_outputs(Output("DIR", target / f.name, (Path(f.name).suffix,)) for f in files)
    for f in files:
        with atomic_output(target / f.name) as tmp:
            tmp.write_bytes(f.read_bytes())
    progress(f"wrote {target}/ ({', '.join(f.name for f in files)})")
    click.echo(str(target))
