"""What a reconstruction depends on besides the contacts, and its checks.

Apart from hapticli.reconstruction and as light as hapticli.gpis.hyper (no numpy at import): the CLI
builds `reconstruct`'s options and their help from these fields, and `--help` must not load the
numerical stack.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Integral
from typing import TYPE_CHECKING

from hapticli.errors import InputError
from hapticli.gpis.hyper import Hyper, check_choice, check_positive, option

if TYPE_CHECKING:
    import numpy as np

    from hapticli.meshing.surface import HalfSpace

METHODS = ("auto", "dense", "local")
HYPER_MODES = ("auto", "fixed")
# contacts: from 300 on, local experts are as accurate as the dense fit (within 0.01 % of the size, 6 shapes)
# and from 600 on faster (2-7x at 600, 10x at 1000, 30x at 2500)
DENSE_LIMIT = 500


@dataclass
class ReconstructOptions:
    """Everything a reconstruction depends on besides the contacts (the CLI's options are built from it)."""

    normals: bool = True
    hyper: Hyper = field(default_factory=Hyper)
    interior: list[np.ndarray] = field(default_factory=list)
    resolution: int = option(128, "Grid cells along the longest side.")
    support: HalfSpace | None = None
    planar: bool | None = None  # None: detect
    depth: float | None = option(
        None, "Extrusion depth of a planar profile [m] (default: half its extent).", length=True
    )
    variance: bool = False
    sharp: bool = True  # creases where contacts show planar faces (meshing/sharp.py)
    hyper_mode: str = option(
        "fixed",
        "auto: value and normal noise from the contacts (marginal likelihood); fixed: as given.",
        HYPER_MODES,
        flag="--hyper",
    )
    method: str = option(
        "auto",
        f"dense: one exact GP; local: blended local experts (for many contacts); auto: dense up to {DENSE_LIMIT}.",
        METHODS,
    )

    def check(self) -> None:
        """Every value finite and in range; errors name the parameter (`resolution`), not a CLI flag."""
        import numpy as np  # only here: the options are read, for --help, without the numerical stack

        self.hyper.check()
        check_choice("method", self.method, METHODS)
        check_choice("hyper_mode", self.hyper_mode, HYPER_MODES)
        if not isinstance(self.resolution, Integral) or self.resolution < 8:
            raise InputError.naming(f"{{resolution}} must be an integer >= 8, got {self.resolution}")
        check_positive("depth", self.depth, optional=True)
        if any(not np.isfinite(p).all() for p in self.interior):
            raise InputError.naming("{interior} must be finite points")
        if self.support is not None and not (
            np.isfinite(self.support.normal).all() and np.isfinite(self.support.offset)
        ):
            raise InputError.naming("{support} must be a finite plane")
