"""Exact float32 arithmetic shared by every stage: products rounded where XLA would fuse them,
the gap and distance to a unit square (the native kernels include the C++ twin,
``jaxplan/native/f32.h``)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Float

# --------------------------------------------------------------------------------------
# Exact float32 arithmetic helpers
# --------------------------------------------------------------------------------------


def rounded(x: Array) -> Array:
    """Return ``x`` unchanged but force it to be rounded to float32 here.

    XLA contracts ``a * b + c`` into a fused multiply-add, which rounds once instead of
    twice; the result then differs in the last bit from a NumPy or Python reference. Passing
    the product through an integer bit-or with an opaque zero (``x != x`` is ``False`` for
    every non-NaN ``x``) stops the contraction at no measurable cost, so search keys equal
    the reference's ``fl(fl(w * g) + fl((1 - w) * h))`` exactly.

    Args:
        x: a float32 array (a product that feeds an add).

    Returns:
        ``x``, the same shape and value.
    """
    x = jnp.asarray(x, jnp.float32)
    bits = lax.bitcast_convert_type(x, jnp.int32) | (x != x).astype(jnp.int32)
    return lax.bitcast_convert_type(bits, jnp.float32)


def square_gap(
    q: Float[Array, "... 2"], centres: Float[Array, "... 2"] | float = 0.0
) -> Float[Array, "... 2"]:
    """Signed per-axis gap from points ``q`` to the closed unit squares centred on
    ``centres`` (cell ``(r, c)`` is the square centred on ``(r, c)``); 0 inside or on a
    square. ``|square_gap|`` is the vector from the square's nearest point to ``q``. With
    ``centres = 0``, ``q`` is the offset from the centre (any shape).

    Args:
        q: ``(..., 2)`` points.
        centres: ``(..., 2)`` square centres (broadcast against ``q``), or 0.

    Returns:
        ``(..., 2)`` float32 gaps.

    >>> square_gap(jnp.array([2.0, 0.2]), jnp.array([0.0, 0.0])).tolist()
    [1.5, 0.0]
    """
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):  # integer cells: float32; float64 stays float64
        q = q.astype(jnp.float32)
    x = q - centres
    return x - jnp.clip(x, -0.5, 0.5)


def square_distance(p: Float[Array, "... 2"], centres: Float[Array, "... 2"]) -> Float[Array, "..."]:
    """Euclidean distance from ``p`` to the closed unit squares centred on ``centres`` (the
    norm of :func:`square_gap`): zero inside or on a square, not clamped (the APF clamps it,
    :func:`jaxplan.apf.obstacle_distance`).

    Args:
        p: ``(..., 2)`` points.
        centres: ``(..., 2)`` square centres (broadcast against ``p``).

    Returns:
        ``(...)`` float32 distances.

    >>> float(square_distance(jnp.array([2.0, 0.0]), jnp.array([0.0, 0.0])))
    1.5
    """
    d = square_gap(p, centres)
    # each square rounded on its own: XLA versions differ in whether a reduce over the pair
    # fuses a multiply-add (the native path kernel computes these bits too)
    return jnp.sqrt(rounded(d[..., 0] * d[..., 0]) + rounded(d[..., 1] * d[..., 1]))
