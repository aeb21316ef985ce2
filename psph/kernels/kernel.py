"""Truncated Gaussian kernel in 2-D.

W(r, h) = C exp(-(r/h)^2) for r < 3h and 0 beyond, with q = r/h (the paper's q = r^2/h is a
misprint, docs/model.md, Fluid).  The constant C makes the truncated kernel integrate to one over
its disc of support:

    int_0^{3h} exp(-(r/h)^2) 2 pi r dr = pi h^2 (1 - exp(-9))  =>  C = 1 / (pi h^2 (1 - e^-9)).

The pair loops use F(r) = W'(r) / r = -2 W / h^2, so that grad_i W_ij = F r_ij.
"""
import math

import numpy as np
from numba import njit

#: Support radius in units of h.
SUPPORT = 3.0
#: Smoothing length in units of dx (docs/model.md, Fluid).
H_OVER_DX = 4.0 / 3.0


@njit(cache=True, fastmath=True)
def kernel_constant(h):
    """Normalisation C of the truncated Gaussian, C = 1 / (pi h^2 (1 - e^-9))."""
    return 1.0 / (math.pi * h * h * (1.0 - math.exp(-SUPPORT * SUPPORT)))


@njit(cache=True, fastmath=True)
def W(r, h):
    """Kernel value W(r, h); zero for r >= 3h."""
    if r >= SUPPORT * h:
        return 0.0
    return kernel_constant(h) * math.exp(-(r * r) / (h * h))


@njit(cache=True, fastmath=True)
def dW(r, h):
    """Radial derivative dW/dr = -2 r W / h^2 (negative inside the support)."""
    if r >= SUPPORT * h:
        return 0.0
    return -2.0 * r / (h * h) * kernel_constant(h) * math.exp(-(r * r) / (h * h))


def W_array(r, h):
    """Vectorised kernel value for NumPy arrays (tests and post-processing)."""
    r = np.asarray(r, dtype=np.float64)
    C = 1.0 / (math.pi * h * h * (1.0 - math.exp(-SUPPORT * SUPPORT)))
    return np.where(r < SUPPORT * h, C * np.exp(-(r / h) ** 2), 0.0)


@njit(cache=True, fastmath=True, inline="always")
def gaussian(r2, inv_h2, C):
    """W from the squared distance: C exp(-r^2/h^2) (the caller has checked r < 3h).

    The one place the pair loops evaluate the kernel; F = W'/r = -2 W/h^2 follows from it.
    """
    return C * math.exp(-r2 * inv_h2)
