"""`hapticli study` on a LocalCluster the test starts: the rows are what the subcommands give by hand, a
re-run computes nothing, and a worker killed mid-study loses only the cells it was running, which the
re-run then finishes. A tiny study (2 objects x 2 seeds x 2 variants, 3-ray plans, coarse grids)."""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import threading
import time
from pathlib import Path

import dask
import pytest
from click.testing import CliRunner
from distributed import Client, LocalCluster

from hapticli.cli.main import cli
from hapticli.gpis.hyper import Hyper
from hapticli.study.file import load_study
from hapticli.study.runner import LOCAL_CLUSTER, dask_client, run_study
from hapticli.study.store import Store
from hapticli.study.tables import study_rows

pytestmark = pytest.mark.slow

TINY = """
name = "tiny"
objects = ["stairs", "halfpipe"]
contacts = [3]
seeds = 2
[variant.with]
normals = true
hyper_mode = "auto"
resolution = 32
depth = 0.08
[variant.without]
normals = false
resolution = 32
depth = 0.08
[evaluate]
samples = 4000
tau = "2mm"
"""
BY_HAND = {"with": ["--normals", "--hyper", "auto"], "without": ["--no-normals"]}
LABELS = ("cell", "object", "seed", "variant", "session_file", "contacts_file", "mesh_file")


def _cluster(**config) -> LocalCluster:
    with dask.config.set(config):
        return LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, silence_logs=logging.CRITICAL, dashboard_address=":0"
        )


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny study run once on a cluster of two worker processes: its folder, study and rows."""
    folder = tmp_path_factory.mktemp("tiny")
    (folder / "tiny.toml").write_text(TINY)
    study = load_study(folder / "tiny.toml")
    with _cluster() as cluster:
        run = run_study(study, Store(str(folder / "store")), cluster.scheduler_address, report=lambda _: None)
    return folder, study, study_rows(run)


def _metrics(row: dict) -> dict:
    """Everything of a row that the inputs determine (not the timings, names or artefact paths)."""
    skip = ("name", "_s")
    return {k: v for k, v in row.items() if k not in LABELS and not k.endswith(skip)}


def _by_hand(tmp: Path, obj: str, seed: int, variant: str) -> tuple[dict, str]:
    """evaluate --json's object, and what reconstruct -v said on stderr."""

    def run(*args: str) -> str:
        result = CliRunner().invoke(cli, list(args))
        assert result.exit_code == 0, result.output
        return result.stdout, result.stderr

    session, contacts, mesh = tmp / f"{obj}{seed}.mcap", tmp / f"{obj}{seed}.ply", tmp / f"{obj}{seed}{variant}.ply"
    if not session.exists():
        run("record", "--sim", obj, "--seed", str(seed), "--contacts", "3", "-o", str(session))
        run("detect", str(session), "-o", str(contacts))
    _, said = run(
        "-v", "reconstruct", str(contacts), "-o", str(mesh), "--resolution", "32", "--depth", "0.08", *BY_HAND[variant]
    )
    scores, _ = run("evaluate", str(mesh), str(session), "--json", "--samples", "4000", "--tau", "2mm")
    return json.loads(scores), said


def _flat(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        out |= _flat(value, f"{prefix}{key}.") if isinstance(value, dict) else {f"{prefix}{key}": value}
    return out


def _worker_settings() -> tuple[str | None, bool]:
    return os.environ.get("MALLOC_MMAP_THRESHOLD_"), dask.config.get("distributed.worker.profile.enabled")


def test_the_local_cluster_workers_run_with_its_settings() -> None:
    """The cluster a study starts itself (no --scheduler) gives its workers runner.LOCAL_CLUSTER's malloc
    thresholds and sampling settings, which keep Dask's own overhead off the tasks' cores."""
    with dask_client(None, 1) as client:
        seen = client.run(_worker_settings)
    expected = str(LOCAL_CLUSTER["distributed.nanny.pre-spawn-environ"]["MALLOC_MMAP_THRESHOLD_"])
    assert list(seen.values()) == [(expected, False)]


def test_the_rows_are_what_the_subcommands_give_by_hand(tiny, tmp_path) -> None:
    _, _, rows = tiny
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    for row in rows:
        scores, said = _by_hand(tmp_path, row["object"], row["seed"], row["variant"])
        by_hand = _flat(scores)
        metrics = {k: v for k, v in _metrics(row).items() if k in by_hand}
        assert len(metrics) > 40  # every metric of evaluate --json is a column
        assert metrics == {k: by_hand[k] for k in metrics}, row["cell"]
        assert row["detected"] == row["touched"] == 3
        # the values the model was fitted with: what evaluate --json reads from the mesh, and reconstruct -v reports
        assert {k for k in row if k.startswith("fit.")} <= metrics.keys()
        assert (
            f"margin={row['fit.hyper.margin']!r}, length_scale=None, value_noise={row['fit.hyper.value_noise']!r}"
            in said
        )
        if row["variant"] == "with":
            value, normal = row["fit.learned.value_noise"], row["fit.learned.normal_noise"]
            assert f"positions {value:.3g}, normal components {normal:.3g}" in said, said
            assert row["fit.hyper.value_noise"] != Hyper().value_noise
        else:
            assert row["fit.learned"] is None and row["fit.hyper.value_noise"] == Hyper().value_noise
        assert row["fit.outliers"] == 0


def test_a_rerun_computes_nothing(tiny) -> None:
    folder, study, rows = tiny
    store = folder / "store"
    before = {p: p.stat().st_mtime_ns for p in store.rglob("*")}
    # nothing is missing, so no scheduler is contacted: this address has none
    run = run_study(study, Store(str(store)), "tcp://127.0.0.1:9", report=lambda _: None)
    assert run.cached == 8 and not run.errors
    assert study_rows(run) == rows
    assert {p: p.stat().st_mtime_ns for p in store.rglob("*")} == before


def test_a_killed_worker_loses_only_its_cells_and_the_rerun_finishes_them(tiny, tmp_path) -> None:
    _, study, rows = tiny
    store = Store(str(tmp_path / "store"))
    lost: set[str] = set()
    with _cluster(**{"distributed.scheduler.allowed-failures": 0}) as cluster, Client(cluster) as client:
        result = {}
        thread = threading.Thread(
            target=lambda: result.update(run=run_study(study, store, cluster.scheduler_address, report=lambda _: None))
        )
        thread.start()
        pids = client.run(os.getpid)
        while not lost:  # kill a worker while it records a session
            for worker, keys in client.processing().items():
                if any(k.startswith("record-") for k in keys):
                    os.kill(pids[worker], signal.SIGKILL)
                    killed, lost = worker, {k.split("-")[1] for k in keys}  # session keys (record, detect), score keys
                    break
            time.sleep(0.2)
        thread.join()
    first = result["run"]
    failed = [cell for cell in first.cells if cell.id in first.errors]
    # the recording it was running is lost...
    assert any(cell.score.contacts.session.key in lost or cell.score.key in lost for cell in failed)
    for cell in failed:  # ...and only the cells of what it was running: the scheduler names that task and worker
        # (the snapshot of its tasks may miss one it was given between the snapshot and the kill's detection)
        error = first.errors[cell.id]
        task = re.search(r"Attempted to run task '\w+-(\w+)'", error)
        assert task and task.group(1) in (cell.score.contacts.session.key, cell.score.key) and killed in error, error
    assert len(first.scores) + len(first.errors) == 8
    with _cluster() as cluster:
        second = run_study(study, store, cluster.scheduler_address, report=lambda _: None)
    assert second.cached == len(first.scores) and not second.errors
    assert [_metrics(r) for r in study_rows(second)] == [_metrics(r) for r in rows]
