"""Why ABM6's step cannot grow at error 1e-7: stability and error of one-evaluation Adams pairs.

The kernel's ABM6 is PEC: an AB6 prediction, one evaluation there, the AM6
correction, and the evaluation at the prediction kept as the slope.  This
script computes, for predictors AB3..AB6 and correctors AM4..AM6 in that mode:

1. the stability interval on the negative real axis: the largest -h lambda for
   which the spectral radius of the pair's step matrix on y' = lambda y stays
   at or below 1 (and the same on the imaginary axis, oscillating modes);
2. the position error of the leader alone (an ODE, no delay: dU/dt =
   a cos^2(2 pi t) - b |U|^(1/2) U from U*, the benchmark's M* = 0.16,
   Re_f = 1500, A* = 0.375) over 100 periods, as the benchmark measures it
   (largest |X - X_ref| at whole periods over the largest |X_ref|), in a
   NumPy replica of the kernel's arithmetic with five RK4 start steps,
   against SciPy's DOP853 at tolerance 1e-13.

The leader's drag gives lambda = -(3/2) b sqrt(U*) = -1.21 per period, so a
pair with interval r is stable only below dt = r / 1.21.

    python benchmarks/adams_pairs.py

Measured 2026-12-22: ABM6 (AB6 + AM6) has the interval 0.046, so dt < 0.038;
its leader error is 5.0e-8 at dt = 0.025 (the kernel's leader: 5.01e-8,
``error_budget.py``) and 6.8e-2 at dt = 0.04.  AB5 + AM6, still of order 6,
doubles the interval (0.088) but has 2.4e-7 at dt = 0.025; AB4 + AM6 (0.172)
5.5e-7; AB3 + AM6 (0.355) 3.5e-6.  No pair here reaches 1e-7 at a longer step
than ABM6's: a larger interval costs accuracy at this step.
"""

import numpy as np
from numpy.polynomial import polynomial as P
from scipy.integrate import solve_ivp

A_COEF = np.pi ** 2 * 0.375 / (2 * 0.16)              # a = C_T pi^2 A* / (2 M*)
B_COEF = 10.0 * 0.375 / (2 * 0.16 * np.sqrt(1500.0))  # b = C_D A* / (2 M* sqrt(Re_f))
U_STAR = (A_COEF / (2 * B_COEF)) ** (2 / 3)
PERIODS = 100.0
STEPS = (0.0125, 0.02, 0.025, 1 / 32, 1 / 28, 0.04)


def adams_weights(nodes):
    """Integrals over [0, 1] of the Lagrange basis on ``nodes`` (in steps, 0 = t_k)."""
    weights = []
    for j, node in enumerate(nodes):
        basis = np.array([1.0])
        for i, other in enumerate(nodes):
            if i != j:
                basis = P.polymul(basis, np.array([-other, 1.0]) / (node - other))
        integral = P.polyint(basis)
        weights.append(P.polyval(1.0, integral) - P.polyval(0.0, integral))
    return np.array(weights)


def predictor(p):
    return adams_weights([0, -1, -2, -3, -4, -5, -6][:p])


def corrector(q):
    return adams_weights([1, 0, -1, -2, -3, -4, -5][:q])


def spectral_radius(z, ab, am):
    """PEC on y' = lambda y, z = h lambda; state (y_k, p_k, p_{k-1}, ...), p the predictions."""
    size = max(len(ab), len(am) - 1) + 1
    step = np.zeros((size, size), complex)
    predict = np.zeros(size, complex)
    predict[0] = 1.0
    predict[1:1 + len(ab)] += z * ab
    correct = np.zeros(size, complex)
    correct[0] = 1.0
    correct += z * am[0] * predict
    correct[1:len(am)] += z * am[1:]
    step[0], step[1] = correct, predict
    for i in range(2, size):
        step[i, i - 1] = 1.0
    return max(abs(np.linalg.eigvals(step)))


def interval(ab, am, direction):
    for x in np.arange(0.001, 2.0, 0.001):
        z = direction * x
        if spectral_radius(z, ab, am) > max(1.0, abs(np.exp(z))) + 1e-9:
            return x
    return 2.0


def leader_rate(t, u):
    return A_COEF * np.cos(2 * np.pi * t) ** 2 - B_COEF * np.sqrt(abs(u)) * u


def leader_error(h, ab, am, reference):
    n = int(round(PERIODS / h))
    x, u = 0.0, U_STAR
    speeds, slopes, positions = [u], [leader_rate(0.0, u)], [x]
    start = max(len(ab), len(am) - 1) - 1
    for i in range(n):
        t = i * h
        if i < start:   # RK4, as the kernel's start
            def rates(tt, y):
                return np.array([y[1], leader_rate(tt, y[1])])
            y = np.array([x, u])
            k1 = rates(t, y)
            k2 = rates(t + h / 2, y + h / 2 * k1)
            k3 = rates(t + h / 2, y + h / 2 * k2)
            k4 = rates(t + h, y + h * k3)
            x, u = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            slope = leader_rate(t + h, u)
        else:
            u_predicted = u + h * sum(ab[j] * slopes[-1 - j] for j in range(len(ab)))
            slope = leader_rate(t + h, u_predicted)          # PEC: this stands for f_{k+1}
            x = x + h * (am[0] * u_predicted + sum(am[j] * speeds[-j] for j in range(1, len(am))))
            u = u + h * (am[0] * slope + sum(am[j] * slopes[-j] for j in range(1, len(am))))
        positions.append(x)
        speeds.append(u)
        slopes.append(slope)
    whole = np.array(positions)[::int(round(1 / h))]
    if not np.all(np.isfinite(whole)):
        return np.inf
    return float(np.max(np.abs(whole - reference)) / np.max(np.abs(reference)))


def main():
    print(f"leader: a = {A_COEF:.4f}, b = {B_COEF:.4f}, U* = {U_STAR:.4f}, "
          f"lambda = -(3/2) b sqrt(U*) = {-1.5 * B_COEF * np.sqrt(U_STAR):.4f} per period")
    lam = 1.5 * B_COEF * np.sqrt(U_STAR)
    reference = solve_ivp(lambda t, y: [y[1], leader_rate(t, y[1])], (0.0, PERIODS), [0.0, U_STAR], method="DOP853",
                          rtol=1e-13, atol=1e-13, t_eval=np.arange(0.0, PERIODS + 0.5, 1.0)).y[0]
    print("pair (PEC)   real interval  dt limit  imaginary  | leader position error at dt = "
          + ", ".join(f"{h:.4g}" for h in STEPS))
    with np.errstate(all="ignore"):
        for p, q in ((6, 6), (5, 6), (4, 6), (5, 5), (4, 5), (3, 6)):
            ab, am = predictor(p), corrector(q)
            real, imaginary = interval(ab, am, -1.0), interval(ab, am, 1j)
            errors = [leader_error(h, ab, am, reference) for h in STEPS]
            print(f"AB{p} + AM{q}     {real:6.3f}        {real / lam:6.3f}    {imaginary:6.3f}    | "
                  + ", ".join(f"{err:.1e}" for err in errors))


if __name__ == "__main__":
    main()
