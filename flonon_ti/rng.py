"""A counter-based random stream: Philox4x64-10, as Taichi functions and in plain Python.

A counter-based generator is a keyed bijection of its counter: the numbers of
a draw depend only on the key and the counter, never on the order in which
draws are made, the thread that makes them or what other formations draw.
The kernels key the stream with the formation's seed and count (step, flyer,
forcing term, purpose), so a formation's random forces are the same alone or
in any batch, chunking or thread count.

The generator is Philox4x64-10 (Salmon et al., "Parallel random numbers: as
easy as 1, 2, 3", SC 2011): a 256-bit counter and a 128-bit key give 256
random bits, in ten rounds of two 64 x 64 -> 128-bit products.  It is the
generator of ``numpy.random.Philox``, and equal to it bit for bit: block
``philox(counter, key)`` is what ``numpy.random.Philox(key=k, counter=c - 1)
.random_raw(4)`` returns, with ``k = key[0] + 2**64 key[1]`` and
``c = counter[0] + 2**64 counter[1] + 2**128 counter[2] + 2**192 counter[3]``
(NumPy increments its counter before each block).  Taichi's CPU integers go
to 64 bits, so the high half of each product is built from 32-bit halves.

Bits to normals (:func:`normal_from_bits`): two words give two uniforms on 53
bits, ``u1 = (w0 >> 11 + 1) 2**-53`` in (0, 1] and ``u2 = (w1 >> 11) 2**-53``
in [0, 1), and the normal is Box-Muller's ``sqrt(-2 ln u1) cos(2 pi u2)``;
words 2 and 3 of a block are not used.
"""

import math

from .backend import ti

__all__ = ["PHILOX_M", "PHILOX_W", "ROUNDS", "STREAM_GUST", "philox", "normal_from_bits", "gauss",
           "ti_philox", "ti_gauss", "ti_normal_from_bits"]

MASK64 = (1 << 64) - 1
# Philox4x64's multipliers and Weyl key increments (Random123).
PHILOX_M = (0xD2E7470EE14C6C93, 0xCA5A826395121157)
PHILOX_W = (0x9E3779B97F4A7C15, 0xBB67AE8584CAA73B)
ROUNDS = 10
# Counter word 3: what the draw is for, so that later uses of randomness
# never meet the gusts' numbers (and the counter is never 0, which NumPy's
# pre-incrementing counter cannot reach).
STREAM_GUST = 1
TWO_POW_M53 = 2.0 ** -53
TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------- plain Python (the twin, the tests)

def philox(counter, key):
    """Philox4x64-10 of ``counter`` (4 words) under ``key`` (2 words): 4 words, Python ints < 2**64."""
    c = [int(v) & MASK64 for v in counter]
    k = [int(v) & MASK64 for v in key]
    for r in range(ROUNDS):
        if r:
            k = [(k[0] + PHILOX_W[0]) & MASK64, (k[1] + PHILOX_W[1]) & MASK64]
        p0, p1 = PHILOX_M[0] * c[0], PHILOX_M[1] * c[2]
        c = [(p1 >> 64) ^ c[1] ^ k[0], p1 & MASK64, (p0 >> 64) ^ c[3] ^ k[1], p0 & MASK64]
    return c


def normal_from_bits(w0, w1):
    """A standard normal from two 64-bit words (Box-Muller on 53-bit uniforms, the cosine branch)."""
    u1 = ((w0 >> 11) + 1) * TWO_POW_M53
    u2 = (w1 >> 11) * TWO_POW_M53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


def gauss(seed, step, flyer, term, stream=STREAM_GUST):
    """The standard normal of counter (step, flyer, term, stream) under key (seed, 0)."""
    words = philox((step, flyer, term, stream), (seed, 0))
    return normal_from_bits(words[0], words[1])


# ----------------------------------------------------------------- Taichi

@ti.func
def mul_hi_lo(a, b):
    """(high, low) 64-bit halves of the 128-bit product of two u64, from 32-bit halves."""
    lo_mask = ti.u64(0xFFFFFFFF)
    a_lo, a_hi = a & lo_mask, a >> ti.u64(32)
    b_lo, b_hi = b & lo_mask, b >> ti.u64(32)
    ll = a_lo * b_lo
    lh = a_lo * b_hi
    hl = a_hi * b_lo
    hh = a_hi * b_hi
    # The middle column, with its carry out of 64 bits kept in the high word.
    middle = (ll >> ti.u64(32)) + (lh & lo_mask) + (hl & lo_mask)
    hi = hh + (lh >> ti.u64(32)) + (hl >> ti.u64(32)) + (middle >> ti.u64(32))
    return hi, a * b


@ti.func
def ti_philox(c0, c1, c2, c3, k0, k1):
    """Philox4x64-10 of the counter (c0, c1, c2, c3) under the key (k0, k1), all u64: a 4-vector of u64."""
    m0 = ti.u64(PHILOX_M[0])
    m1 = ti.u64(PHILOX_M[1])
    w0 = ti.u64(PHILOX_W[0])
    w1 = ti.u64(PHILOX_W[1])
    x0, x1, x2, x3 = c0, c1, c2, c3
    key0, key1 = k0, k1
    for r in ti.static(range(ROUNDS)):
        if ti.static(r > 0):
            key0 += w0
            key1 += w1
        hi0, lo0 = mul_hi_lo(m0, x0)
        hi1, lo1 = mul_hi_lo(m1, x2)
        x0, x1, x2, x3 = hi1 ^ x1 ^ key0, lo1, hi0 ^ x3 ^ key1, lo0
    return ti.Vector([x0, x1, x2, x3], dt=ti.u64)


@ti.func
def ti_normal_from_bits(w0, w1):
    """:func:`normal_from_bits` in Taichi (u64 words)."""
    u1 = ti.cast(ti.cast((w0 >> ti.u64(11)) + ti.u64(1), ti.i64), ti.f64) * TWO_POW_M53
    u2 = ti.cast(ti.cast(w1 >> ti.u64(11), ti.i64), ti.f64) * TWO_POW_M53
    return ti.sqrt(-2.0 * ti.log(u1)) * ti.cos(TWO_PI * u2)


@ti.func
def ti_gauss(seed, step, flyer, term, stream: ti.template()):
    """:func:`gauss` in Taichi: ``seed`` u64, ``step``, ``flyer``, ``term`` non-negative integers."""
    words = ti_philox(ti.cast(step, ti.u64), ti.cast(flyer, ti.u64), ti.cast(term, ti.u64), ti.u64(stream),
                      seed, ti.u64(0))
    return ti_normal_from_bits(words[0], words[1])
