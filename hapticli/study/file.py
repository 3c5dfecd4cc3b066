"""The study file: which objects, arms, plans, seeds and reconstruction variants, and how to score them.

The format is described, with an example, in docs/study.md. Without [[grid]] the top level is the one grid;
top-level grid keys are the defaults of every [[grid]]. Unknown keys, unknown objects and empty grids are
errors, before any work; so is every file the study names that cannot be read.
"""

from __future__ import annotations

import glob
import hashlib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from hapticli.config.arm import SHIPPED_ARMS, load_arm
from hapticli.config.toml import read_toml
from hapticli.errors import ConfigError, InputError
from hapticli.evaluation.metrics import FScore, SurfaceMetrics
from hapticli.evaluation.profile import ProfileMetrics
from hapticli.evaluation.volume import VolumeIoU
from hapticli.io.meshes import MESH_SUFFIXES
from hapticli.record.plan import load_plan
from hapticli.sim.config import load_sim_config
from hapticli.sim.objects import GENERATED, object_mesh
from hapticli.study.options import DETECT, EVALUATE, checked, checked_variant, unknown_key

GRID_KEYS = ("objects", "arms", "seeds", "contacts", "plans", "nested", "variants", "sim_config")
TOP_KEYS = (*GRID_KEYS, "name", "variant", "detect", "evaluate", "summary", "grid")
SUMMARY_KEYS = ("metrics", "plot")
METRIC_GROUPS = {
    "surface": SurfaceMetrics,
    "fscore_absolute": FScore,
    "fscore_relative": FScore,
    "volume": VolumeIoU,
    "profile": ProfileMetrics,
}
DEFAULT_ARM = "planar4"  # as `hapticli record`


@dataclass(frozen=True)
class InputFile:
    """A file the study refers to (mesh, arm, plan, sim file), known by its content."""

    path: Path
    sha256: str

    @classmethod
    def of(cls, path: Path) -> InputFile:
        return cls(path, _sha256(path.read_bytes()))

    @property
    def stored(self) -> str:
        """Its name in the artefact store (inputs/ by content), where every worker finds it."""
        return f"inputs/{self.sha256}{self.path.suffix.lower()}"


@dataclass(frozen=True)
class Source:
    """An object, arm or plan: a name hapticli ships, or a file."""

    label: str
    name: str | None = None  # shipped name ('stairs', 'planar4'), None for a file
    file: InputFile | None = None
    shipped_sha256: str = ""  # what a shipped name stands for: its arm file, its generated mesh

    @property
    def identity(self) -> dict[str, str]:
        if self.file is None:
            return {"name": str(self.name), "sha256": self.shipped_sha256}
        return {"sha256": self.file.sha256}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Grid:
    """One block of the grid: every combination of objects x arms x explorations x seeds x variants."""

    objects: tuple[Source, ...]
    arms: tuple[Source, ...]
    seeds: tuple[int, ...]
    contacts: tuple[int, ...]
    plans: tuple[Source, ...]
    nested: bool
    variants: tuple[str, ...]
    sim_config: InputFile | None


@dataclass(frozen=True)
class Study:
    name: str
    path: Path
    grids: tuple[Grid, ...]
    variants: dict[str, dict[str, Any]]  # name -> checked ReconstructOptions fields
    detect: dict[str, Any]
    evaluate: dict[str, Any]
    metrics: tuple[str, ...]  # summary columns: evaluate --json keys, e.g. "surface.chamfer_l1"
    plot_metric: str


def metric_names() -> list[str]:
    """Every scalar metric of `evaluate --json`, as 'group.field'."""
    names = []
    for group, cls in METRIC_GROUPS.items():
        names += [f"{group}.{f.name}" for f in fields(cls) if f.type in ("float", "float | None")]
    return names


def _list(value: Any, kind: type, where: str) -> list:
    if not isinstance(value, list) or not all(isinstance(v, kind) and not isinstance(v, bool) for v in value):
        raise ConfigError(f"{where}: expected a list of {kind.__name__}, got {value!r}")
    return value


def _file(text: str, base: Path, where: str) -> InputFile:
    path = (base / text).resolve()
    if not path.is_file():
        raise ConfigError(f"{where}: {text}: no such file")
    return InputFile.of(path)


def _objects(value: Any, base: Path, where: str) -> tuple[Source, ...]:
    out = []
    for text in _list(value, str, where):
        if text in GENERATED:
            mesh = object_mesh(text)
            out.append(Source(text, name=text, shipped_sha256=_sha256(mesh.vertices.tobytes() + mesh.faces.tobytes())))
            continue
        paths = sorted(p for p in glob.glob(str(base / text)) if Path(p).suffix.lower() in MESH_SUFFIXES)
        if not paths:
            raise ConfigError(
                f"{where}: unknown object '{text}': neither {' nor '.join(GENERATED)} nor a mesh file "
                f"({', '.join(MESH_SUFFIXES)}) relative to {base}"
            )
        for p in paths:
            try:
                object_mesh(p)
            except InputError as exc:
                raise ConfigError(f"{where}: {exc}") from None
            out.append(Source(Path(p).stem, file=InputFile.of(Path(p).resolve())))
    labels = [o.label for o in out]
    if len(set(labels)) < len(labels):
        raise ConfigError(f"{where}: two objects with the same name: {', '.join(labels)}")
    return tuple(out)


def _arms(value: Any, base: Path, where: str) -> tuple[Source, ...]:
    out = []
    for text in _list(value, str, where):
        if text in SHIPPED_ARMS:
            out.append(Source(text, name=text, shipped_sha256=_sha256(load_arm(text).source.encode())))
            continue
        file = _file(text, base, where)
        load_arm(file.path)  # a bad arm file fails here, before any work
        out.append(Source(file.path.stem, file=file))
    return tuple(out)


def _plans(value: Any, base: Path, where: str) -> tuple[Source, ...]:
    out = []
    for text in _list(value, str, where):
        file = _file(text, base, where)
        load_plan(file.path)
        out.append(Source(file.path.name, file=file))
    return tuple(out)


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 0:
            raise ConfigError(f"{where}: a number of seeds must not be negative, got {value}")
        return tuple(range(value))
    seeds = _list(value, int, where)
    if any(s < 0 for s in seeds) or len(set(seeds)) < len(seeds):
        raise ConfigError(f"{where}: seeds must be distinct non-negative integers, got {seeds}")
    return tuple(seeds)


def _grid(table: dict[str, Any], variants: dict[str, dict], base: Path, where: str) -> Grid:
    for key in table:
        if key not in GRID_KEYS:
            raise unknown_key(key, list(GRID_KEYS), where)
    contacts = _list(table.get("contacts", []), int, f"{where}.contacts")
    if any(n < 1 for n in contacts):
        raise ConfigError(f"{where}.contacts: contact counts must be at least 1, got {contacts}")
    chosen = _list(table.get("variants", list(variants)), str, f"{where}.variants")
    for name in chosen:
        if name not in variants:
            raise ConfigError(f"{where}.variants: no [variant.{name}] in the study (have: {', '.join(variants)})")
    nested = table.get("nested", False)
    if not isinstance(nested, bool):
        raise ConfigError(f"{where}.nested: expected true or false, got {nested!r}")
    sim = table.get("sim_config")
    sim_file = None if sim is None else _file(sim, base, f"{where}.sim_config")
    if sim_file is not None:
        load_sim_config(sim_file.path)
    grid = Grid(
        objects=_objects(table.get("objects", []), base, f"{where}.objects"),
        arms=_arms(table.get("arms", [DEFAULT_ARM]), base, f"{where}.arms"),
        seeds=_seeds(table.get("seeds", [0]), f"{where}.seeds"),
        contacts=tuple(sorted(set(contacts))),
        plans=_plans(table.get("plans", []), base, f"{where}.plans"),
        nested=nested,
        variants=tuple(chosen),
        sim_config=sim_file,
    )
    empty = [axis for axis in ("objects", "arms", "seeds", "variants") if not getattr(grid, axis)]
    if not grid.contacts and not grid.plans:
        empty.append("contacts or plans")
    if empty:
        raise ConfigError(f"{where}: empty grid: no {', no '.join(empty)}")
    return grid


def _summary(table: Any, evaluate: dict[str, Any], where: str) -> tuple[tuple[str, ...], str]:
    table = table if table is not None else {}
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table")
    for key in table:
        if key not in SUMMARY_KEYS:
            raise unknown_key(key, list(SUMMARY_KEYS), where)
    fscore = "fscore_absolute.fscore" if "tau" in evaluate else "fscore_relative.fscore"
    default = ["surface.chamfer_l1", "surface.hausdorff", fscore, "surface.normal_consistency", "volume.iou"]
    metrics = _list(table.get("metrics", default), str, f"{where}.metrics")
    plot = table.get("plot", metrics[0] if metrics else "surface.chamfer_l1")
    known = metric_names()
    for name in [*metrics, plot]:
        if name not in known:
            raise unknown_key(name, known, f"{where} metric")
    return tuple(metrics), plot


def load_study(path: str | Path) -> Study:
    """Read and check a study file; every referenced file is read (and hashed) here."""
    path = Path(path)
    table, _ = read_toml(path)
    where, base = str(path), path.resolve().parent
    for key in table:
        if key not in TOP_KEYS:
            raise unknown_key(key, list(TOP_KEYS), where)
    defined = table.get("variant", {"default": {}})
    if not isinstance(defined, dict) or not defined:
        raise ConfigError(f"{where}: [variant.NAME] tables expected")
    variants = {name: checked_variant(t, f"{where}: variant.{name}") for name, t in defined.items()}
    evaluate = checked(table.get("evaluate", {}), EVALUATE, f"{where}: evaluate")
    defaults = {k: table[k] for k in GRID_KEYS if k in table}
    blocks = table.get("grid", [{}])
    if not isinstance(blocks, list) or not blocks:
        raise ConfigError(f"{where}: grid: expected [[grid]] tables")
    grids = tuple(_grid(defaults | block, variants, base, f"{where}: grid[{i}]") for i, block in enumerate(blocks))
    metrics, plot = _summary(table.get("summary"), evaluate, f"{where}: summary")
    name = table.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: name: expected a non-empty string")
    return Study(
        name=name,
        path=path,
        grids=grids,
        variants=variants,
        detect=checked(table.get("detect", {}), DETECT, f"{where}: detect"),
        evaluate=evaluate,
        metrics=metrics,
        plot_metric=plot,
    )
