"""The work of one task, through the library calls the subcommands make: `record --sim` (lock-step
bench), `detect`, `reconstruct` and `evaluate`, each reading and writing its artefacts in the store.

Every function first looks for its artefact and returns its record when it was made before; so a task
run twice (a re-run, or a retry after a lost worker) computes nothing the second time. Any failure is
raised as a StageError naming the stage: the cell records it, the study goes on.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.arm import ArmConfig, load_arm
from hapticli.record.plan import Plan, load_plan
from hapticli.study.cells import ContactsTask, ScoreTask, SessionTask
from hapticli.study.file import Source
from hapticli.study.store import Store


class StageError(Exception):
    """A stage of a cell failed: `stage` is record, detect, reconstruct or evaluate."""

    def __init__(self, stage: str, message: str) -> None:
        super().__init__(stage, message)
        self.stage, self.message = stage, message

    def __str__(self) -> str:
        return f"{self.stage}: {self.message}"


@contextlib.contextmanager
def _stage(name: str) -> Iterator[None]:
    try:
        yield
    except StageError:
        raise
    except Exception as exc:  # any error of the library, a mesh parser or the file system fails the cell
        raise StageError(name, f"{type(exc).__name__}: {exc}") from exc


def session_name(task: SessionTask) -> str:
    return f"sessions/{task.key}.mcap"


def contacts_name(task: ContactsTask) -> str:
    return f"contacts/{task.key}.ply"


def mesh_name(task: ScoreTask) -> str:
    return f"meshes/{task.mesh_key}.ply"


def scores_name(task: ScoreTask) -> str:
    return f"scores/{task.key}.json"


@contextlib.contextmanager
def _source(store: Store, source: Source | None) -> Iterator[str | None]:
    """A shipped name as it is, a file as a local path (from the store)."""
    if source is None or source.file is None:
        yield None if source is None else source.name
        return
    with store.reading(source.file.stored) as path:
        yield str(path)


def bench_inputs(task: SessionTask, store: Store) -> tuple[ArmConfig, Any, Any, Plan]:
    """The arm, sim configuration, object mesh and plan of `hapticli record --sim OBJECT --arm ARM
    [--sim-config F] --seed S --contacts N | --plan P` (the lock-step bench)."""
    from hapticli.record.reach import STANDOFF
    from hapticli.record.spread import spread_rays
    from hapticli.sim.config import load_sim_config
    from hapticli.sim.world import object_in_base

    sim_file = None if task.sim_config is None else Source("sim", file=task.sim_config)
    with (
        _source(store, task.arm) as arm_name,
        _source(store, task.object) as object_name,
        _source(store, sim_file) as sim_path,
        _source(store, task.plan) as plan_path,
    ):
        arm = load_arm(arm_name)
        overrides = {"object": {"name": object_name}}
        sim = load_sim_config(sim_path, seed=task.seed, overrides=overrides, arm_defaults=arm.sim_defaults)
        mesh = object_in_base(sim)
        if plan_path is None:
            plan = spread_rays(mesh, arm, task.contacts, task.seed, sim.approach_speed)
        else:
            plan = load_plan(plan_path).with_object(float(mesh.bounds[1, 2]), STANDOFF)
    return arm, sim, mesh, plan


def record(task: SessionTask, store: Store) -> dict[str, Any]:
    """The session artefact (recording it unless it is in the store); its record."""
    name = session_name(task)
    made = store.made(name)
    if made is not None:
        return made
    from hapticli.record.benches import record_simulated

    with _stage("record"):
        arm, sim, mesh, plan = bench_inputs(task, store)
        started = time.perf_counter()
        with store.writing(name) as tmp:
            summary = record_simulated(tmp, arm, sim, mesh, plan)
            if summary.fault is not None:
                raise summary.fault
            size = tmp.stat().st_size
        made = {
            "made_from": task.made_from,
            "file": {"name": name, "size": size},
            "record_s": time.perf_counter() - started,
            "rays": len(plan.rays),
            "session_s": summary.session_seconds,
            "touched": summary.contacts,
            "misses": summary.misses,
            "unreachable": summary.unreachable,
        }
        store.write_json(f"{name}.json", made)
    return made


def _nested_subset(task: ContactsTask, session: Any, contacts: Any, store: Store) -> Any:
    """The contacts made on the rays of the task's smaller spread plan."""
    from hapticli.record.spread import spread_rays
    from hapticli.study.nesting import contact_rays, nested_rays

    arm, sim, mesh, plan = bench_inputs(task.session, store)
    smaller = spread_rays(mesh, arm, task.rays_of, task.session.seed, sim.approach_speed)
    rays = nested_rays(plan, smaller)
    return contacts.subset(np.isin(contact_rays(session.events, contacts.t), rays)), len(smaller.rays)


def detect(session_task: SessionTask, tasks: list[ContactsTask], store: Store, session: dict) -> dict[str, dict]:
    """The contacts artefacts of one session (detecting once for all of them); their records by key."""
    from hapticli.detection.batch import detect_session
    from hapticli.io.contacts import write_contacts
    from hapticli.session.reader import load_session

    records = {t.key: store.made(contacts_name(t)) for t in tasks}
    todo = [t for t in tasks if records[t.key] is None]
    if not todo:
        return records
    with _stage("detect"), store.reading(session_name(session_task)) as path:
        loaded = load_session(path, require=("imu", "joints"))
        options = dict(todo[0].detect)
        min_confidence = options.pop("min_confidence", 0.0)
        started = time.perf_counter()
        detection = detect_session(loaded, options, min_confidence)
        detect_s = time.perf_counter() - started
        for task in todo:
            contacts, rays = detection.contacts, session["rays"]
            if task.rays_of is not None:
                contacts, rays = _nested_subset(task, loaded, contacts, store)
            name = contacts_name(task)
            with store.writing(name) as tmp:
                write_contacts(tmp, contacts)
                size = tmp.stat().st_size
            records[task.key] = {
                "file": {"name": name, "size": size},
                "detect_s": detect_s,
                "rays": rays,
                "make_events": len(detection.intervals),
                "confirmed": len(detection.estimates),
                "detected": len(contacts),
            }
            store.write_json(f"{name}.json", records[task.key])
    return records


def _reconstruct(task: ScoreTask, store: Store) -> dict[str, Any]:
    from hapticli.io.contacts import clean_contacts, read_contacts
    from hapticli.io.mesh_writer import save_mesh
    from hapticli.reconstruction import reconstruct
    from hapticli.study.options import reconstruct_options

    name = mesh_name(task)
    made = store.made(name)
    if made is not None:
        return made
    with _stage("reconstruct"), store.reading(contacts_name(task.contacts)) as path:
        contacts = clean_contacts(read_contacts(path), str(path))
        started = time.perf_counter()
        result = reconstruct(contacts.points, contacts.normals, reconstruct_options(task.reconstruct))
        with store.writing(name) as tmp:
            save_mesh(tmp, result.mesh, result.vertex_properties(), fit=result.fit_record())
            size = tmp.stat().st_size
        made = {"file": {"name": name, "size": size}, "reconstruct_s": time.perf_counter() - started}
        store.write_json(f"{name}.json", made)
    return made


def score(task: ScoreTask, store: Store, session: dict, contacts: dict[str, dict]) -> dict[str, Any]:
    """Reconstruct (unless the mesh is in the store) and evaluate against the session's reference; the
    scores record: `evaluate --json`'s object, the stages' timings and the detection counts."""
    from hapticli.evaluation.evaluate import evaluate_meshes
    from hapticli.evaluation.reference import load_reference
    from hapticli.io.meshes import load_mesh, read_fit
    from hapticli.study.options import evaluation_settings

    name = scores_name(task)
    made = store.read_json(name)
    if made is not None:
        return made
    mesh = _reconstruct(task, store)
    with _stage("evaluate"), store.reading(mesh_name(task)) as mesh_path:
        with store.reading(session_name(task.contacts.session)) as session_path:
            reference = load_reference(Path(session_path))
        settings = evaluation_settings(task.evaluate, reference)
        started = time.perf_counter()
        result = evaluate_meshes(
            load_mesh(mesh_path), reference.mesh, settings, names=(mesh_name(task), session_name(task.contacts.session))
        )
        evaluation = result.to_dict() | {"fit": read_fit(mesh_path)}
        del evaluation["conventions"]  # the same text in every row: `hapticli evaluate --json` shows it
        counts = contacts[task.contacts.key]
        made = {
            "evaluation": evaluation,
            "timings": {
                "record_s": session["record_s"],
                "detect_s": counts["detect_s"],
                "reconstruct_s": mesh["reconstruct_s"],
                "evaluate_s": time.perf_counter() - started,
            },
            "detection": {k: counts[k] for k in ("rays", "make_events", "confirmed", "detected")},
            "session": {k: session[k] for k in ("session_s", "touched", "misses", "unreachable")},
        }
        store.write_json(name, made)
    return made
