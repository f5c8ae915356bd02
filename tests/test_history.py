"""flonon_ti.history: the delay roots on known cubics, every passage code, the monotonicity certificate."""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.backend import ti
from flonon_ti.history import (
    PASSAGE_AHEAD, PASSAGE_FOUND, PASSAGE_TOO_OLD, RESYNC_STEPS, Past, certified_monotone, cos_sin_near, find_passage,
    latest_root_in_piece, monotone_root, ring_base, turn_by_step,
)

vec6 = ti.types.vector(6, ti.f64)


@pytest.fixture(scope="module", autouse=True)
def taichi_cpu():
    fl.init("cpu")


@ti.kernel
def piece(x0: ti.f64, u0: ti.f64, x1: ti.f64, u1: ti.f64, h: ti.f64, x: ti.f64,
          out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    for _ in range(1):    # the functions' own loops must not be the kernel's outermost
        out[0] = monotone_root(x0, u0, x1, u1, h, x)
        out[1] = latest_root_in_piece(x0, u0, x1, u1, h, x)
        out[2] = certified_monotone(x0, u0, x1, u1, h)


@ti.kernel
def passage(knots: ti.types.ndarray(dtype=vec6, ndim=1), x: ti.f64, newest: ti.i32, guess: ti.i32,
            last_uncertified: ti.i32, h: ti.f64, out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    hist = ti.static(Past(knots=knots, flyers=1, length=knots.shape[0]))
    for _ in range(1):
        length = knots.shape[0]
        code, j, sigma, k0, k1 = find_passage(hist, 0, 0, x, newest, newest - length + 1, guess, last_uncertified, length,
                                              ring_base(newest, length), h)
        out[0] = code
        out[1] = j
        out[2] = sigma


@ti.kernel
def rotate(c0: ti.f64, s0: ti.f64, theta0: ti.f64, theta: ti.f64, out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    out[0], out[1] = cos_sin_near(c0, s0, theta0, theta)


@ti.kernel
def turn_steadily(theta0: ti.f64, step: ti.f64, steps: ti.i32, out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    for _ in range(1):
        theta, c, s = theta0, ti.cos(theta0), ti.sin(theta0)
        cos_step, sin_step = ti.cos(step), ti.sin(step)
        for _step in range(steps):
            theta_next = theta + step
            c, s = turn_by_step(c, s, theta, theta_next, step, cos_step, sin_step)
            theta = theta_next
        out[0], out[1], out[2] = theta, c, s


def on_piece(x_of, v_of, h, x):
    out = ti.ndarray(ti.f64, shape=(3,))
    piece(x_of(0.0), v_of(0.0), x_of(h), v_of(h), h, x, out)
    return out.to_numpy()


def test_monotone_root_on_a_cubic_with_known_roots():
    # A cubic's Hermite interpolant is the cubic itself: the root is known exactly.
    h = 0.02
    x_of = lambda t: 3.0 + 2.0 * t + 40.0 * t ** 3              # noqa: E731
    v_of = lambda t: 2.0 + 120.0 * t ** 2                       # noqa: E731
    for s in (0.0, 1e-9, 0.137, 0.5, 0.999, 1.0):
        got = on_piece(x_of, v_of, h, x_of(s * h))
        assert got[2] == 1                                      # certified increasing
        assert abs(got[0] - s) < 1e-13
        assert abs(got[1] - s) < 1e-13


def test_latest_root_of_a_cubic_with_three_roots():
    # X(t) = (t - 0.2)(t - 0.5)(t - 0.9) on [0, 1]: three roots of X = 0, the latest 0.9.
    x_of = lambda t: (t - 0.2) * (t - 0.5) * (t - 0.9)           # noqa: E731
    v_of = lambda t: (t - 0.5) * (t - 0.9) + (t - 0.2) * (t - 0.9) + (t - 0.2) * (t - 0.5)   # noqa: E731
    got = on_piece(x_of, v_of, 1.0, 0.0)
    assert got[2] == 0
    assert abs(got[1] - 0.9) < 1e-14
    # Above the local maximum only the last branch crosses; below every value, no root.
    level = x_of(0.95)
    assert level > x_of(np.linspace(0, 0.9, 1001)).max()
    assert abs(on_piece(x_of, v_of, 1.0, level)[1] - 0.95) < 1e-14
    assert on_piece(x_of, v_of, 1.0, x_of(0.0) - 1.0)[1] == -1.0


def test_monotonicity_certificate_is_fritsch_carlson():
    h, d = 0.5, 1.0
    edge = 3.0 * d / (h * np.sqrt(2.0))            # (h u0)^2 + (h u1)^2 = 9 d^2
    cases = [((0.0, 1.0, d, 1.0), 1), ((0.0, edge * (1 - 1e-9), d, edge * (1 - 1e-9)), 1),
             ((0.0, edge * 1.001, d, edge * 1.001), 0), ((0.0, -0.1, d, 1.0), 0), ((0.0, 1.0, 0.0, 1.0), 0),
             ((0.0, 1.0, -d, 1.0), 0)]
    out = ti.ndarray(ti.f64, shape=(3,))
    for (x0, u0, x1, u1), want in cases:
        piece(x0, u0, x1, u1, h, 0.5 * (x0 + x1), out)
        assert out.to_numpy()[2] == want, (x0, u0, x1, u1)
        if want == 1:   # independently: the cubic's slope stays >= 0 on the piece
            s = np.linspace(0, 1, 2001)
            c2 = 3 * (x1 - x0) - 2 * h * u0 - h * u1
            c3 = -2 * (x1 - x0) + h * u0 + h * u1
            assert np.all(h * u0 + 2 * c2 * s + 3 * c3 * s ** 2 >= -1e-12)


def ring(positions, speeds, length):
    """Knots j = 0 .. len-1 in ring slots j mod length (newest last)."""
    knots = np.zeros((length, 6))      # one flyer's ring (history.Past's flat layout)
    for j, (x, u) in enumerate(zip(positions, speeds)):
        knots[j % length, :2] = x, u
    arr = ti.Vector.ndarray(6, ti.f64, shape=(length,))
    arr.from_numpy(knots)
    return arr


def find(hist, x, newest, guess, last_uncertified, h):
    out = ti.ndarray(ti.f64, shape=(3,))
    passage(hist, x, newest, guess, last_uncertified, h, out)
    code, j, sigma = out.to_numpy()
    return int(code), int(j), sigma


def test_every_passage_code_on_a_steady_flyer():
    h, length = 0.1, 20
    t = np.arange(length) * h
    hist = ring(2.0 * t, np.full(length, 2.0), length)         # X = 2 t: passage at x / 2
    code, j, sigma = find(hist, 2.0 * 0.73, length - 1, 3, -1, h)
    assert code == PASSAGE_FOUND and j == 7 and abs(sigma - 0.3) < 1e-12
    assert find(hist, 2.0 * t[-1] + 1e-6, length - 1, 3, -1, h)[0] == PASSAGE_AHEAD
    assert find(hist, -1e-6, length - 1, 3, -1, h)[0] == PASSAGE_TOO_OLD


def test_the_latest_passage_when_the_flyer_moved_backwards():
    # Forward, back, forward again: x = 1.2 is passed three times; the latest
    # lies on the certified tail, an older one only before it.
    h = 0.1
    t = np.arange(30) * h
    x = t + 0.6 * np.sin(2.5 * t)
    u = 1.0 + 1.5 * np.cos(2.5 * t)
    hist = ring(x, u, 30)
    dense = np.linspace(0, t[-1], 300001)
    xd = dense + 0.6 * np.sin(2.5 * dense)
    crossings = dense[1:][np.diff(np.sign(xd - 1.2)) != 0]
    assert len(crossings) >= 2                               # it did pass x more than once
    back = int(np.max(np.nonzero(u < 0)[0]))                  # the newest knot moving backwards
    code, j, sigma = find(hist, 1.2, 29, 0, back, h)
    assert code == PASSAGE_FOUND
    # Against the dense crossing (the Hermite past is within ~1e-4 of the curve here).
    assert abs((j + sigma) * h - crossings[-1]) < 2e-3
    # A level only reached before the reversal: found on the non-monotone pieces.
    level = xd[dense < back * h].max() - 1e-3
    code, j, sigma = find(hist, level, 29, 0, back, h)
    assert code == PASSAGE_FOUND and (j + sigma) * h >= crossings[0] - 1e-9


def test_rotation_matches_cos_and_sin():
    out = ti.ndarray(ti.f64, shape=(2,))
    for theta0, d in ((0.3, 0.0), (1.0, 0.063), (-2.0, -0.25), (5.0, 0.5), (0.1, 0.9)):
        rotate(np.cos(theta0), np.sin(theta0), theta0, theta0 + d, out)
        c, s = out.to_numpy()
        assert abs(c - np.cos(theta0 + d)) < 4e-16 and abs(s - np.sin(theta0 + d)) < 4e-16


def test_a_steady_phase_keeps_the_cosine_of_its_stored_phase():
    # A steady phase of ~600 rad (100 periods) turned by a tabulated step for
    # as many steps as lie between fresh cosines: each theta + step rounds by
    # up to 5.7e-14, which turning by the step alone would accumulate (~1e-12).
    out = ti.ndarray(ti.f64, shape=(3,))
    for theta0, step in ((600.3, 2 * np.pi * 0.01), (-3.0, 2 * np.pi * 0.025 * 1.05), (0.0, 0.5)):
        turn_steadily(theta0, step, RESYNC_STEPS, out)
        theta, c, s = out.to_numpy()
        assert abs(theta - (theta0 + RESYNC_STEPS * step)) < 1e-11      # the phase advanced by steps
        assert abs(c - np.cos(theta)) < 1e-14 and abs(s - np.sin(theta)) < 1e-14
