"""The GPIS's hyperparameters: one place for their defaults, their meaning and their checks.

The CLI builds its options from these fields (their metadata carries the help text and the choices), so
a default or a range is written once. Errors name the parameter as the library spells it (`margin`),
the CLI turns that into its flag.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

from hapticli.errors import InputError

log = logging.getLogger(__name__)

MIN_SAFE_MARGIN = 1.25  # below this the thin-plate covariance was indefinite in GPIS.md's measurements
PRIORS = ("sphere", "none")
KERNELS = ("thin-plate", "matern52", "squared-exponential")  # gpis/kernels.py implements them


def option(
    default: Any, help: str, choices: tuple[str, ...] | None = None, flag: str | None = None, length: bool = False
) -> Any:
    """A dataclass field that is also a command-line option (help text, the choices of a string, the flag
    where it is not the field's name, and whether it is a length in metres, which the CLI reads with units)."""
    return dataclasses.field(
        default=default, metadata={"help": help, "choices": choices, "flag": flag, "length": length}
    )


def check_positive(name: str, value: float | None, optional: bool = False) -> None:
    """A finite number > 0 (or None where the parameter is optional); the error names the parameter."""
    if value is None and optional:
        return
    if value is None or not math.isfinite(value) or value <= 0:
        raise InputError.naming(f"{{{name}}} must be a finite number > 0, got {value}")


def check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise InputError.naming(f"{{{name}}}: unknown value {value!r} (choose {', '.join(choices)})")


@dataclass(frozen=True)
class Hyper:
    """What fixes the model besides the data: kernel, R margin, noise, prior mean."""

    kernel: str = option("thin-plate", "Covariance of the implicit function.", KERNELS)
    margin: float = option(
        1.5, f"Thin-plate R as a multiple of the largest distance between observations (>= {MIN_SAFE_MARGIN} is safe)."
    )
    length_scale: float | None = option(None, "Length scale of matern52/squared-exponential [m].", length=True)
    value_noise: float = option(1e-3, "Std of contact positions [m].", length=True)
    normal_noise: float = option(0.05, "Std of each normal component.")
    prior: str = option("sphere", "Prior mean: a sphere through the contacts, or zero (the paper's choice).", PRIORS)

    def check(self) -> None:
        check_choice("kernel", self.kernel, KERNELS)
        check_choice("prior", self.prior, PRIORS)
        if not math.isfinite(self.margin) or (self.kernel == "thin-plate" and self.margin <= 1.0):
            raise InputError.naming(
                f"{{margin}} must be a finite number > 1 for the thin-plate kernel, got {self.margin}"
            )
        if self.kernel == "thin-plate" and self.margin < MIN_SAFE_MARGIN:
            log.warning("margin %.3g < %.2f: the thin-plate covariance may be indefinite", self.margin, MIN_SAFE_MARGIN)
        check_positive("length_scale", self.length_scale, optional=True)
        check_positive("value_noise", self.value_noise)
        check_positive("normal_noise", self.normal_noise)
