"""`hapticli study STUDY.toml -o DIR`: a grid of sessions, reconstructions and scores, cached, on Dask."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from hapticli.cli.common import handle_errors, progress_for
from hapticli.cli.options import InputFile


@click.command("study")
@click.argument("study_file", metavar="STUDY.toml", type=InputFile("a study file", dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    metavar="DIR",
    help="Folder for rows.csv, rows.jsonl, summary.md, summary.csv and the figure.",
)
@click.option(
    "--store",
    metavar="DIR|URL",
    help="Artefact store shared by the workers: a directory or an fsspec URL such as s3://bucket/path "
    "(default: OUTPUT/store).",
)
@click.option(
    "--scheduler",
    metavar="tcp://HOST:8786",
    help="Run on this Dask scheduler (its workers need hapticli and the store) instead of a local cluster.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    metavar="N",
    help="Local cluster: worker processes of one thread each (default: one per core).",
)
@handle_errors
def cmd(study_file: Path, output: Path, store: str | None, scheduler: str | None, workers: int | None) -> None:
    """Record, detect, reconstruct and evaluate every cell of STUDY.toml; cells already in the store are
    read, not computed, so a re-run or a grown study computes only what is missing.

    \b
    hapticli study studies/paper.toml -o out/paper
    hapticli study my.toml -o out/my --scheduler tcp://head:8786 --store s3://bucket/hapticli
    """
    from hapticli.errors import InputError
    from hapticli.study.file import load_study
    from hapticli.study.plots import plot_error_vs_contacts
    from hapticli.study.runner import run_study
    from hapticli.study.store import Store
    from hapticli.study.tables import study_rows, summary_markdown, write_rows, write_summary

    if scheduler is not None and workers is not None:
        raise InputError("--workers sizes the local cluster: a --scheduler has its own workers")
    study = load_study(study_file)
    report = progress_for(study_file)
    if scheduler is not None and store is None:
        report(f"study: the store is {output / 'store'}: every worker of {scheduler} must see this path")
    run = run_study(study, Store(store or str(output / "store")), scheduler, workers, report)
    rows = study_rows(run)
    written = write_rows(rows, output) + write_summary(rows, study.metrics, output)
    figure = output / "error_vs_contacts.png"
    plot_error_vs_contacts(rows, study.plot_metric, figure)
    click.echo(summary_markdown(rows, study.metrics), nl=False)
    failed = sum(r["status"] != "ok" for r in rows)
    report(
        f"study {study.name}: {len(rows) - failed}/{len(rows)} cells in {run.seconds:.0f} s "
        f"({run.cached} from the store); {', '.join(p.name for p in [*written, figure])} in {output}/"
    )
    if failed:
        click.echo(f"error: {failed} of {len(rows)} cells failed (listed in {output / 'summary.md'})", err=True)
        sys.exit(1)
