"""Radial kernels k(u, v) = phi(|u - v|) and the derivative blocks needed for gradient observations.

For d = u - v and r = |d|, every block follows from two radial functions (see shared/design/GPIS.md):

    psi1(r) = phi'(r) / r                      psi2(r) = (phi''(r) - phi'(r) / r) / r^2
    cov(f(u),    f(v))    = phi(r)
    cov(df/du_a, f(v))    =  psi1 d_a
    cov(f(u),    df/dv_b) = -psi1 d_b
    cov(df/du_a, df/dv_b) = -(psi1 delta_ab + psi2 d_a d_b)

Writing each kernel as (phi, psi1, psi2) keeps the block algebra in one place (covariance.py) and makes
every kernel usable in 2-D and 3-D alike. psi1 and psi2 must stay finite as r -> 0 (twice differentiable).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Kernel(ABC):
    """A stationary, isotropic covariance given by its radial profile phi and the derived psi1, psi2."""

    name: str

    @abstractmethod
    def phi(self, r: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def psi1(self, r: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def psi2(self, r: np.ndarray) -> np.ndarray: ...

    @property
    def variance(self) -> float:
        """Prior variance of f at any point, phi(0)."""
        return float(self.phi(np.zeros(1))[0])


class ThinPlate(Kernel):
    """Williams & Fitzgibbon's thin-plate kernel 2 r^3 - 3 R r^2 + R^3 (the paper's Eq. 3, corrected).

    Positive definite only on point sets whose diameter is well below R: use R >= 1.25 x the largest
    pairwise distance (GPIS.md measured indefinite matrices at R = 1.0 x in every draw).
    """

    name = "thin-plate"

    def __init__(self, R: float) -> None:
        if not R > 0:
            raise ValueError("thin-plate kernel needs R > 0")
        self.R = float(R)

    def phi(self, r: np.ndarray) -> np.ndarray:
        return (2.0 * r - 3.0 * self.R) * r * r + self.R**3

    def psi1(self, r: np.ndarray) -> np.ndarray:
        return 6.0 * (r - self.R)

    def psi2(self, r: np.ndarray) -> np.ndarray:
        # 6 / r, but it only ever multiplies d_a d_b (|d|^2 = r^2), so 0 at r = 0 is the right limit.
        with np.errstate(divide="ignore"):
            return np.where(r > 0, 6.0 / np.where(r > 0, r, 1.0), 0.0)


class SquaredExponential(Kernel):
    """sigma^2 exp(-r^2 / 2 l^2): positive definite for any point set, infinitely smooth."""

    name = "squared-exponential"

    def __init__(self, length_scale: float, sigma: float = 1.0) -> None:
        if not length_scale > 0:
            raise ValueError("length scale must be positive")
        self.l2 = float(length_scale) ** 2
        self.s2 = float(sigma) ** 2

    def phi(self, r: np.ndarray) -> np.ndarray:
        return self.s2 * np.exp(-0.5 * r * r / self.l2)

    def psi1(self, r: np.ndarray) -> np.ndarray:
        return -self.phi(r) / self.l2

    def psi2(self, r: np.ndarray) -> np.ndarray:
        return self.phi(r) / (self.l2 * self.l2)


class Matern52(Kernel):
    """Matern 5/2: positive definite for any point set, twice differentiable, less smooth than SE."""

    name = "matern52"

    def __init__(self, length_scale: float, sigma: float = 1.0) -> None:
        if not length_scale > 0:
            raise ValueError("length scale must be positive")
        self.l = float(length_scale)
        self.s2 = float(sigma) ** 2

    def phi(self, r: np.ndarray) -> np.ndarray:
        a = np.sqrt(5.0) * r / self.l
        return self.s2 * (1.0 + a + a * a / 3.0) * np.exp(-a)

    def psi1(self, r: np.ndarray) -> np.ndarray:
        a = np.sqrt(5.0) * r / self.l
        return -self.s2 * 5.0 / (3.0 * self.l**2) * (1.0 + a) * np.exp(-a)

    def psi2(self, r: np.ndarray) -> np.ndarray:
        a = np.sqrt(5.0) * r / self.l
        return self.s2 * 25.0 / (3.0 * self.l**4) * np.exp(-a)
