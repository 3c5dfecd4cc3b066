"""A study expanded into its cells (one row each) and the tasks that make them, with their cache keys.

Three kinds of task, each making artefacts keyed by everything they were made from (and hapticli's
version): a session (object, arm, sim file, plan, seed), its contacts (the session, the detection options
and, for a nested count, which rays), and a score (the contacts, the reconstruction options and the
evaluation settings: the mesh and the scores). Cells that share a session share its task.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from typing import Any

from hapticli import __version__
from hapticli.errors import ConfigError
from hapticli.record.plan import load_plan
from hapticli.sim.config import load_sim_config
from hapticli.study.file import Grid, InputFile, Source, Study
from hapticli.study.options import reconstruct_plain
from hapticli.study.store import key_of


@functools.cache
def default_bench() -> str:
    """The hash of the simulated bench's defaults (the shipped sim file): an input of every session too."""
    return hashlib.sha256(load_sim_config().source.encode()).hexdigest()


@dataclass(frozen=True)
class SessionTask:
    """One simulated session: `record --sim OBJECT --arm ARM [--sim-config F] --seed S` with --contacts
    N or --plan P."""

    object: Source
    arm: Source
    sim_config: InputFile | None
    seed: int
    contacts: int | None  # a spread plan of so many rays, or
    plan: Source | None  # a plan file
    rays: int  # rays planned (asked for, with --contacts)

    @property
    def made_from(self) -> dict[str, Any]:
        plan = {"contacts": self.contacts} if self.plan is None else self.plan.identity
        return {
            "artefact": "session",
            "version": __version__,
            "object": self.object.identity,
            "arm": self.arm.identity,
            "bench": default_bench(),
            "sim_config": None if self.sim_config is None else self.sim_config.sha256,
            "plan": plan,
            "seed": self.seed,
        }

    @functools.cached_property
    def key(self) -> str:
        return key_of(self.made_from)


@dataclass(frozen=True)
class ContactsTask:
    """The contacts of a session (`detect`), all of them or those on the rays of a smaller spread plan."""

    session: SessionTask
    detect: dict[str, Any]
    rays_of: int | None  # nested: the contacts on the rays an n-ray spread plan shares with the session's

    @functools.cached_property
    def key(self) -> str:
        return key_of(
            {
                "artefact": "contacts",
                "version": __version__,
                "session": self.session.key,
                "detect": self.detect,
                "rays_of": self.rays_of,
            }
        )


@dataclass(frozen=True)
class ScoreTask:
    """`reconstruct` of one contact set with one variant, then `evaluate` against the session."""

    contacts: ContactsTask
    reconstruct: dict[str, Any]  # every ReconstructOptions field, as plain data
    evaluate: dict[str, Any]

    @functools.cached_property
    def mesh_key(self) -> str:
        made_from = {"artefact": "mesh", "version": __version__, "contacts": self.contacts.key}
        return key_of(made_from | {"reconstruct": self.reconstruct})

    @functools.cached_property
    def key(self) -> str:
        made_from = {"artefact": "scores", "version": __version__, "mesh": self.mesh_key}
        return key_of(made_from | {"evaluate": self.evaluate})


@dataclass(frozen=True)
class Cell:
    """One row of the study."""

    object: str
    arm: str
    sim: str  # the sim file's name, or "" for the default bench
    plan: str  # the plan file's name, or "" for a spread plan
    contacts: int  # rays planned (for a nested cell: of the smaller plan)
    nested_in: int | None  # the larger session a nested cell was scored in
    seed: int
    variant: str
    score: ScoreTask

    @property
    def id(self) -> str:
        plan = self.plan or f"{self.contacts}{'' if self.nested_in is None else f'-of-{self.nested_in}'}"
        bench = f"{self.arm}+{self.sim}" if self.sim else self.arm
        return f"{self.object}/{bench}/{plan}/seed{self.seed}/{self.variant}"

    @property
    def labels(self) -> dict[str, Any]:
        return {
            "cell": self.id,
            "object": self.object,
            "arm": self.arm,
            "sim": self.sim,
            "plan": self.plan,
            "contacts": self.contacts,
            "nested_in": self.nested_in,
            "seed": self.seed,
            "variant": self.variant,
        }


def _grid_cells(study: Study, grid: Grid) -> list[Cell]:
    cells = []
    sim = "" if grid.sim_config is None else grid.sim_config.path.name
    for obj in grid.objects:
        for arm in grid.arms:
            for seed in grid.seeds:
                sets: list[tuple[str, int, int | None, ContactsTask]] = []  # plan label, rays, nested_in, task
                counts = grid.contacts
                if grid.nested and len(counts) > 1:
                    big = SessionTask(obj, arm, grid.sim_config, seed, max(counts), None, max(counts))
                    for n in counts:
                        nested = n < big.rays
                        task = ContactsTask(big, study.detect, n if nested else None)
                        sets.append(("", n, big.rays if nested else None, task))
                else:
                    for n in counts:
                        session = SessionTask(obj, arm, grid.sim_config, seed, n, None, n)
                        sets.append(("", n, None, ContactsTask(session, study.detect, None)))
                for plan in grid.plans:
                    assert plan.file is not None
                    rays = len(load_plan(plan.file.path).rays)
                    session = SessionTask(obj, arm, grid.sim_config, seed, None, plan, rays)
                    sets.append((plan.label, rays, None, ContactsTask(session, study.detect, None)))
                for label, rays, nested_in, contacts in sets:
                    for name in grid.variants:
                        score = ScoreTask(contacts, reconstruct_plain(study.variants[name]), study.evaluate)
                        cells.append(Cell(obj.label, arm.label, sim, label, rays, nested_in, seed, name, score))
    return cells


def study_cells(study: Study) -> list[Cell]:
    """Every cell of the study once, in the study file's order (grids that overlap share their cells)."""
    seen: dict[str, Cell] = {}
    for grid in study.grids:
        for cell in _grid_cells(study, grid):
            other = seen.setdefault(cell.id, cell)
            if other.score.key != cell.score.key:
                raise ConfigError(
                    f"{study.path}: two different cells are named {cell.id} (objects, arms, plans or sim "
                    "files of the same file name in different folders?): rename one"
                )
    return list(seen.values())


def input_files(study: Study) -> list[InputFile]:
    """Every file the workers need (meshes, arm, plan and sim files), to be put into the store."""
    files: dict[str, InputFile] = {}
    for grid in study.grids:
        for source in (*grid.objects, *grid.arms, *grid.plans):
            if source.file is not None:
                files[source.file.stored] = source.file
        if grid.sim_config is not None:
            files[grid.sim_config.stored] = grid.sim_config
    return list(files.values())
