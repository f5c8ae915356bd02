"""A counter-based random stream: Philox4x64-10, as Taichi functions and in plain Python.

A counter-based generator is a keyed bijection of its counter: the numbers of
a draw depend only on the key and the counter, never on the order in which
draws are made, the thread that makes them or what other formations draw.
The kernels key the stream with the formation's seed and count (step, flyer
quartet, forcing term, purpose), so a formation's random forces are the same
alone or in any batch, chunking or thread count.

The generator is Philox4x64-10 (Salmon et al., "Parallel random numbers: as
easy as 1, 2, 3", SC 2011): a 256-bit counter and a 128-bit key give 256
random bits, in ten rounds of two 64 x 64 -> 128-bit products.  It is the
generator of ``numpy.random.Philox``, and equal to it bit for bit: block
``philox(counter, key)`` is what ``numpy.random.Philox(key=k, counter=c - 1)
.random_raw(4)`` returns, with ``k = key[0] + 2**64 key[1]`` and
``c = counter[0] + 2**64 counter[1] + 2**128 counter[2] + 2**192 counter[3]``
(NumPy increments its counter before each block).  Taichi's CPU integers go
to 64 bits, so the high half of each product is built from 32-bit halves.

Bits to normals (:func:`box_muller`): two words give two uniforms on 53
bits, ``u1 = (w0 >> 11 + 1) 2**-53`` in (0, 1] and ``u2 = (w1 >> 11) 2**-53``
in [0, 1), and Box-Muller's pair ``sqrt(-2 ln u1) (cos, sin)(2 pi u2)`` two
independent standard normals.  A block of four words is two pairs, four
normals: those of flyers 4q .. 4q + 3 (0-based) at one step and term, in that
order (:func:`gauss`), so a step of a formation costs one block per four
flyers.  The logarithm, cosine and sine are this module's own
(:func:`log_unit`, :func:`cos_sin_turn`: a range reduction that is exact,
then series accurate to a few units of the last place), written once for
Python and once for Taichi with the same operations in the same order, so
that the kernels' normals equal the twin's to the bit and vectorise across
the lockstep kernel's lanes (a library call would not).
"""

import math

from .backend import ti

__all__ = ["PHILOX_M", "PHILOX_W", "ROUNDS", "STREAM_GUST", "philox", "log_unit", "cos_sin_turn", "box_muller",
           "gauss", "block_normals", "path_normals", "ti_philox", "ti_philox_words", "ti_box_muller", "ti_gauss", "ti_block_normals"]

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
LN2 = math.log(2.0)
SQRT_HALF = math.sqrt(0.5)
# 2 atanh(s) / (2 s) = sum z^k / (2k + 1), z = s^2 <= 0.0295: twelve terms (the next is below 1e-18).
LOG_SERIES = tuple(1.0 / (2 * k + 1) for k in range(12))
# sin(x) / x and cos(x) in z = x^2 for |x| <= pi / 4: to x^18 and x^20 (the next terms below 1e-20).
SIN_SERIES = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(10))
COS_SERIES = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(11))
MANTISSA = (1 << 52) - 1
HALF_EXPONENT = 1022 << 52      # the bits of 0.5's exponent
QUARTER_BITS = 51               # u2 = j 2**-53: j >> 51 counts quarter turns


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


def _horner(z, coefficients):
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = c + z * acc
    return acc


def log_unit(x):
    """ln x for x in (0, 1], a normal float: x = m 2**e with m in [sqrt(1/2), sqrt(2)), then 2 atanh((m - 1) / (m + 1))."""
    m, e = math.frexp(x)            # m in [1/2, 1), exactly
    if m < SQRT_HALF:
        m, e = m * 2.0, e - 1
    s = (m - 1.0) / (m + 1.0)
    return e * LN2 + 2.0 * s * _horner(s * s, LOG_SERIES)


def cos_sin_turn(j):
    """(cos, sin)(2 pi u) for u = j 2**-53, j an integer in [0, 2**53): a quarter turn q and the rest, exactly, then series."""
    q = (j + (1 << (QUARTER_BITS - 1))) >> QUARTER_BITS       # the nearest quarter turn, 0..4
    x = TWO_PI * ((j - (q << QUARTER_BITS)) * TWO_POW_M53)    # |x| <= pi / 4
    z = x * x
    c, s = _horner(z, COS_SERIES), x * _horner(z, SIN_SERIES)
    return ((c, s), (-s, c), (-c, -s), (s, -c))[q & 3]


def box_muller(w0, w1):
    """Two independent standard normals from two 64-bit words (Box-Muller on 53-bit uniforms)."""
    u1 = ((w0 >> 11) + 1) * TWO_POW_M53
    r = math.sqrt(-2.0 * log_unit(u1))
    c, s = cos_sin_turn(w1 >> 11)
    return r * c, r * s


def block_normals(seed, step, quartet, term, stream=STREAM_GUST):
    """The four normals of flyers 4 quartet .. 4 quartet + 3 at (step, term): block (step, quartet, term, stream), key (seed, 0)."""
    w = philox((step, quartet, term, stream), (seed, 0))
    return box_muller(w[0], w[1]) + box_muller(w[2], w[3])


def gauss(seed, step, flyer, term, stream=STREAM_GUST):
    """The standard normal of ``flyer`` (0-based) at ``step`` for forcing term ``term``, from ``seed``'s stream."""
    return block_normals(seed, step, flyer >> 2, term, stream)[flyer & 3]


def path_normals(seed, steps, n_flyers, term, stream=STREAM_GUST):
    """(steps, n_flyers) array: the normals :func:`gauss` gives for steps 0 .. steps - 1 and flyers 0 .. n_flyers - 1.

    The same numbers to the bit, for a whole path at once (numpy, for the host's likelihood ratios of
    flonon_ti.rare): the words of consecutive steps are consecutive blocks of ``numpy.random.Philox``
    (the step is the counter's lowest word), and the logarithm and turn are :func:`log_unit` and
    :func:`cos_sin_turn` in the same operations, element by element.
    """
    import numpy as np
    out = np.empty((int(steps), 4 * ((int(n_flyers) + 3) // 4)))
    for quartet in range(out.shape[1] // 4):
        first = quartet * (1 << 64) + int(term) * (1 << 128) + int(stream) * (1 << 192)
        words = np.random.Philox(key=int(seed), counter=first - 1).random_raw(4 * int(steps)).reshape(-1, 4)
        for pair in range(2):
            w0, w1 = words[:, 2 * pair], words[:, 2 * pair + 1]
            u1 = ((w0 >> np.uint64(11)) + np.uint64(1)).astype(np.float64) * TWO_POW_M53
            r = np.sqrt(-2.0 * _np_log_unit(u1))
            c, s = _np_cos_sin_turn(w1 >> np.uint64(11))
            out[:, 4 * quartet + 2 * pair] = r * c
            out[:, 4 * quartet + 2 * pair + 1] = r * s
    return out[:, :int(n_flyers)]


def _np_horner(z, coefficients):
    acc = coefficients[-1] + 0.0 * z
    for c in coefficients[-2::-1]:
        acc = c + z * acc
    return acc


def _np_log_unit(x):
    """:func:`log_unit`, element by element."""
    import numpy as np
    m, e = np.frexp(x)
    low = m < SQRT_HALF
    m, e = np.where(low, m * 2.0, m), np.where(low, e - 1, e)
    s = (m - 1.0) / (m + 1.0)
    return e * LN2 + 2.0 * s * _np_horner(s * s, LOG_SERIES)


def _np_cos_sin_turn(j):
    """:func:`cos_sin_turn`, element by element (``j`` uint64 below 2**53)."""
    import numpy as np
    j = j.astype(np.int64)
    q = (j + (1 << (QUARTER_BITS - 1))) >> QUARTER_BITS
    x = TWO_PI * ((j - (q << QUARTER_BITS)).astype(np.float64) * TWO_POW_M53)
    z = x * x
    c, s = _np_horner(z, COS_SERIES), x * _np_horner(z, SIN_SERIES)
    quarter = q & 3
    cos = np.choose(quarter, (c, -s, -c, s))
    sin = np.choose(quarter, (s, c, -s, -c))
    return cos, sin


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
    # The low word from the same halves: four 32 x 32-bit products in all, which vectorise.
    return hi, (ll & lo_mask) | (middle << ti.u64(32))


@ti.func
def ti_philox(c0, c1, c2, c3, k0, k1):
    """Philox4x64-10 of the counter (c0, c1, c2, c3) under the key (k0, k1), all u64: a 4-vector of u64."""
    x0, x1, x2, x3 = ti_philox_words(c0, c1, c2, c3, k0, k1)
    return ti.Vector([x0, x1, x2, x3], dt=ti.u64)


@ti.func
def ti_philox_words(c0, c1, c2, c3, k0, k1):
    """:func:`ti_philox` as four words; each argument a u64 or a vector of them (lanes), elementwise."""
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
    return x0, x1, x2, x3


@ti.func
def ti_horner(z, coefficients: ti.template()):
    """:func:`_horner` in Taichi (the same order of operations)."""
    n = ti.static(len(coefficients))
    acc = coefficients[n - 2] + z * coefficients[n - 1]
    for i in ti.static(range(n - 3, -1, -1)):
        acc = coefficients[i] + z * acc
    return acc


@ti.func
def bits_of(x):
    """The bits of an f64, or of each lane of a vector of them."""
    if ti.static(isinstance(x, ti.Matrix)):
        return ti.Vector([ti.bit_cast(x[m], ti.u64) for m in ti.static(range(x.n))], dt=ti.u64)
    else:
        return ti.bit_cast(x, ti.u64)


@ti.func
def float_of(bits):
    """:func:`bits_of` undone."""
    if ti.static(isinstance(bits, ti.Matrix)):
        return ti.Vector([ti.bit_cast(bits[m], ti.f64) for m in ti.static(range(bits.n))], dt=ti.f64)
    else:
        return ti.bit_cast(bits, ti.f64)


@ti.func
def ti_log_unit(x):
    """:func:`log_unit` in Taichi (x a normal f64 in (0, 1], or a vector of them)."""
    bits = bits_of(x)
    e = ti.cast(ti.cast((bits >> ti.u64(52)) & ti.u64(0x7FF), ti.i64) - 1022, ti.f64)
    m = float_of((bits & ti.u64(MANTISSA)) | ti.u64(HALF_EXPONENT))
    low = m < SQRT_HALF
    m = ti.select(low, m * 2.0, m)
    e = ti.select(low, e - 1.0, e)
    s = (m - 1.0) / (m + 1.0)
    return e * LN2 + 2.0 * s * ti_horner(s * s, LOG_SERIES)


@ti.func
def ti_cos_sin_turn(j):
    """:func:`cos_sin_turn` in Taichi (j an i64 in [0, 2**53), or a vector of them)."""
    q = (j + ti.i64(1 << (QUARTER_BITS - 1))) >> ti.i64(QUARTER_BITS)
    x = TWO_PI * (ti.cast(j - (q << ti.i64(QUARTER_BITS)), ti.f64) * TWO_POW_M53)
    z = x * x
    c = ti_horner(z, COS_SERIES)
    s = x * ti_horner(z, SIN_SERIES)
    quadrant = q & ti.i64(3)
    odd = (quadrant & ti.i64(1)) == 1
    cos_value = ti.select(odd, s, c)     # before the signs: q 0 (c, s), 1 (s, c), 2 (c, s), 3 (s, c)
    sin_value = ti.select(odd, c, s)
    return (ti.select((quadrant == 1) | (quadrant == 2), -cos_value, cos_value),
            ti.select(quadrant >= 2, -sin_value, sin_value))


@ti.func
def ti_box_muller(w0, w1):
    """:func:`box_muller` in Taichi (u64 words, or vectors of them)."""
    u1 = ti.cast(ti.cast((w0 >> ti.u64(11)) + ti.u64(1), ti.i64), ti.f64) * TWO_POW_M53
    r = ti.sqrt(-2.0 * ti_log_unit(u1))
    c, s = ti_cos_sin_turn(ti.cast(w1 >> ti.u64(11), ti.i64))
    return r * c, r * s


@ti.func
def like(seed, value):
    """``value`` as a u64, or as a vector of them shaped as ``seed`` (lanes)."""
    return (seed & ti.u64(0)) + ti.cast(value, ti.u64)


@ti.func
def ti_block_normals(seed, step, quartet, term, stream: ti.template()):
    """:func:`block_normals` in Taichi: ``seed`` u64 (or a vector of them: lanes); the rest integers."""
    w0, w1, w2, w3 = ti_philox_words(like(seed, step), like(seed, quartet), like(seed, term), like(seed, stream), seed,
                                     like(seed, 0))
    z0, z1 = ti_box_muller(w0, w1)
    z2, z3 = ti_box_muller(w2, w3)
    return z0, z1, z2, z3


@ti.func
def ti_gauss(seed, step, flyer, term, stream: ti.template()):
    """:func:`gauss` in Taichi: ``seed`` u64, ``step``, ``flyer``, ``term`` non-negative integers."""
    z0, z1, z2, z3 = ti_block_normals(seed, step, flyer >> 2, term, stream)
    which = flyer & 3
    return ti.select(which == 0, z0, ti.select(which == 1, z1, ti.select(which == 2, z2, z3)))
