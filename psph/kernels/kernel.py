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


#: exp(-9/32), the centre of the reduced argument's interval in :func:`exp_neg`.
_EXP_CENTRE = math.exp(-0.28125)


@njit(cache=True, fastmath=True, inline="always")
def exp_neg(x):
    """exp(-x) for 0 <= x <= 9 (the Gaussian's support) by a polynomial, without a libm call.

    exp(-x) = (e^(-9/32) exp(-y))^16 with y = x/16 - 9/32, |y| <= 9/32: the degree-10
    Taylor polynomial of exp(-y) has a relative error below 1e-14 there, and the four
    squarings multiply it by 16.  Measured over the interval: at most 5e-13 relative
    (tests/test_kernels.py asks 1e-12), far below the SPH sums' own round-off over about 50
    neighbours, and straight-line code that the pair loops can schedule without a call
    (docs/performance.md).
    """
    y = x * 0.0625 - 0.28125
    p = 1.0 / 3628800.0
    p = p * y - 1.0 / 362880.0
    p = p * y + 1.0 / 40320.0
    p = p * y - 1.0 / 5040.0
    p = p * y + 1.0 / 720.0
    p = p * y - 1.0 / 120.0
    p = p * y + 1.0 / 24.0
    p = p * y - 1.0 / 6.0
    p = p * y + 0.5
    p = p * y - 1.0
    p = (p * y + 1.0) * _EXP_CENTRE
    p = p * p
    p = p * p
    p = p * p
    return p * p


@njit(cache=True, fastmath=True, inline="always")
def gaussian(r2, inv_h2, C):
    """W from the squared distance: C exp(-r^2/h^2) (the caller has checked r < 3h), with
    exp from :func:`exp_neg`.

    The one place the pair loops evaluate the kernel; F = W'/r = -2 W/h^2 follows from it.
    """
    return C * exp_neg(r2 * inv_h2)
