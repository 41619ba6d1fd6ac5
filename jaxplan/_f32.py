"""The float32 formulas shared by every stage, written once: a product rounded on its own
(:func:`rounded`, :func:`mul`), a norm with each square rounded (:func:`norm`), the gap and the
distance to a unit square (:func:`square_gap`, :func:`square_distance`), the turning angle
(:func:`turn_atan2`), the three-point curvature (:func:`menger`) and the fixed order of a
running sum (:func:`prefix_sums`).

The native kernels include their C++ twin, ``jaxplan/native/f32.h``: the same operations in the
same order (compiled with ``-ffp-contract=off``), so both sides give the same bits. A formula
that both sides compute goes here and there, nowhere else."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Float

from jaxplan.native import layout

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
    s = gap_square(p, centres)
    return jnp.sqrt(s[..., 0] + s[..., 1])


def gap_square(q: Float[Array, "..."], centres: Float[Array, "..."] | float = 0.0) -> Float[Array, "..."]:
    """The square of :func:`square_gap`, element by element, each rounded on its own: one
    axis's term of :func:`square_distance` (XLA versions differ in whether a reduce over the
    pair fuses a multiply-add; the native path kernel computes these bits too). Offsets of one
    axis alone (``centres = 0``) give the terms a separable computation adds per point.

    >>> gap_square(jnp.array([2.0, 0.2, -1.0])).tolist()
    [2.25, 0.0, 0.25]
    """
    d = square_gap(q, centres)
    return rounded(d * d)


def mul(a: Float[ArrayLike, "..."], b: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``a * b`` rounded to float32 on its own (:func:`rounded`): never fused with a following
    add into a multiply-add, which XLA does differently for different batch sizes.

    Args:
        a: float32, any shape.
        b: float32, broadcast against ``a``.

    Returns:
        The product, float32.
    """
    return rounded(a * b)


def sqrt(x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``sqrt(x)`` rounded on its own: XLA would otherwise turn ``a / sqrt(b)`` into
    ``a * rsqrt(b)``, which rounds twice.

    Args:
        x: float32, any shape.

    Returns:
        The square root, float32.
    """
    return rounded(jnp.sqrt(x))


def norm(x: Float[ArrayLike, "..."], y: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``sqrt(x^2 + y^2)`` with each square rounded on its own (``Norm`` in the C++ header).

    Args:
        x: float32, any shape.
        y: float32, the same shape.

    Returns:
        The norm, float32.
    """
    return sqrt(mul(x, x) + mul(y, y))


_TAN_PI_8 = np.float32(layout.TAN_PI_8)


@jax.jit
def turn_atan2(y: Float[ArrayLike, "..."], x: Float[ArrayLike, "..."]) -> Float[Array, "..."]:
    """``arctan2(y, x)`` for ``y >= 0`` (the turning angle between two steps), in float32
    operations that the native kernel repeats one for one, so both give the same bits: the
    ratio of the smaller to the larger of ``|x|, y``, one reduction by ``pi / 4`` above
    ``tan(pi / 8)``, a degree-7 odd polynomial (:data:`jaxplan.native.layout.ATAN_COEFFS`),
    then the octant. Within 3 float32 ulps of ``arctan2`` (tests); 0 at ``(0, 0)``.

    Args:
        y: float32, ``>= 0``.
        x: float32, the same shape.

    Returns:
        The angle in ``[0, pi]``, float32.

    >>> float(turn_atan2(jnp.float32(1.0), jnp.float32(1.0))) == float(np.float32(np.pi / 4))
    True
    """
    ax = jnp.abs(x)
    hi = jnp.maximum(ax, y)
    lo = jnp.minimum(ax, y)
    a = lo / jnp.where(hi > 0, hi, 1.0)
    big = a > _TAN_PI_8
    u = jnp.where(big, (a - 1.0) / (a + 1.0), a)
    z = mul(u, u)
    c0, c1, c2, c3 = (np.float32(c) for c in layout.ATAN_COEFFS)
    poly = mul(mul(mul(c3, z) + c2, z) + c1, z) + c0
    r = u + mul(mul(u, z), poly)
    r = jnp.where(big, r + np.float32(layout.PI / 4), r)
    r = jnp.where(y > ax, np.float32(layout.PI / 2) - r, r)
    return jnp.where(x < 0, np.float32(layout.PI) - r, r)


def menger(a_r: Array, a_c: Array, b_r: Array, b_c: Array, c_r: Array, c_c: Array) -> Array:
    """The three-point (Menger) curvature ``4 * area / (|ab| |bc| |ca|)`` at ``b`` of the
    triangle ``a, b, c`` (``1 / radius`` of the circle through them), 0 for a degenerate
    triple: the rollouts' curvature metric and :func:`jaxplan.path.menger_curvature`.

    Args:
        a_r: row of ``a``, float32, any shape.
        a_c: column of ``a``.
        b_r: row of ``b``.
        b_c: column of ``b``.
        c_r: row of ``c``.
        c_c: column of ``c``.

    Returns:
        The curvature, float32, of the inputs' shape.

    >>> round(float(menger(*(jnp.float32(v) for v in (0.0, 0.0, 1.0, 1.0, 0.0, 2.0)))), 6)
    1.0
    """
    ab_r, ab_c = b_r - a_r, b_c - a_c
    bc_r, bc_c = c_r - b_r, c_c - b_c
    ca_r, ca_c = a_r - c_r, a_c - c_c
    cross = jnp.abs(mul(ab_r, bc_c) - mul(ab_c, bc_r))
    den = norm(ab_r, ab_c) * norm(bc_r, bc_c)
    den = den * norm(ca_r, ca_c)
    return jnp.where(den > 1e-12, 2.0 * cross / jnp.where(den > 1e-12, den, 1.0), 0.0)


PREFIX_BLOCK = 16
"""Block length of :func:`prefix_sums`' summation order."""


def prefix_sums(x: Float[Array, "*B N"]) -> Float[Array, "*B N"]:
    """Inclusive prefix sums along the last axis, in one fixed order of float32 additions.

    The order: blocks of :data:`PREFIX_BLOCK` elements are summed left to right on their own;
    the blocks' totals get the same prefix sums (recursively, until at most one block is
    left); each element's sum is the sum of the blocks before its own plus its running sum in
    its block (``0 + s`` in the first block). It is written out as array operations, so every
    device and the native path kernel add in this order, whatever ``jnp.cumsum`` lowers to
    (about half its time on XLA's CPU backend).

    Args:
        x: ``(..., N)`` float32 values.

    Returns:
        ``(..., N)`` float32 prefix sums.

    >>> import jax.numpy as jnp
    >>> prefix_sums(jnp.arange(20.0))[-3:].tolist()
    [153.0, 171.0, 190.0]
    """
    x = jnp.asarray(x, jnp.float32)
    n = x.shape[-1]
    k = PREFIX_BLOCK
    if n <= k:
        out = [x[..., 0]]
        for i in range(1, n):
            out.append(out[-1] + x[..., i])
        return jnp.stack(out, axis=-1)
    nb = -(-n // k)
    pad = [(0, 0)] * (x.ndim - 1) + [(0, nb * k - n)]
    run = prefix_sums(jnp.pad(x, pad).reshape(*x.shape[:-1], nb, k))  # within each block
    before = prefix_sums(run[..., -1])
    before = jnp.concatenate([jnp.zeros_like(before[..., :1]), before[..., :-1]], axis=-1)
    return (before[..., None] + run).reshape(*x.shape[:-1], nb * k)[..., :n]


def block_sum(x: Float[Array, "*B N"]) -> Float[Array, "*B"]:
    """The sum along the last axis in one fixed order of float32 additions: for at most
    :data:`PREFIX_BLOCK` elements, left to right; for more, each block of
    :data:`PREFIX_BLOCK` elements (the last one padded with zeros) left to right, then the
    blocks' totals in the same way. Trailing zeros change nothing, so the native kernels sum
    only the valid elements in this order (``BlockSum`` in ``jaxplan/native/trajectory.cc``).

    Args:
        x: ``(..., N)`` float32 values, ``N >= 1``.

    Returns:
        ``(...)`` float32 sums.

    >>> float(block_sum(jnp.arange(40.0)))
    780.0
    """
    x = jnp.asarray(x, jnp.float32)
    n = x.shape[-1]
    k = PREFIX_BLOCK
    if n <= k:
        total = x[..., 0]
        for i in range(1, n):
            total = total + x[..., i]
        return total
    nb = -(-n // k)
    pad = [(0, 0)] * (x.ndim - 1) + [(0, nb * k - n)]
    return block_sum(block_sum(jnp.pad(x, pad).reshape(*x.shape[:-1], nb, k)))
