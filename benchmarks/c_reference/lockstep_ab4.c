/* The AB4 lockstep step of flonon_ti (flonon_ti/lockstep.py, step_group), by hand, in AVX-512.
 *
 * Eight formations side by side in one zmm register, the package's arithmetic
 * in the package's order (no fused multiply-adds: build with
 * -ffp-contract=off), on the package's own layout of the knots (history.Past,
 * layout LANES), so that its results are the package's to the bit.  It starts
 * from a state the package wrote (benchmarks/bench_machine_limit.py: the RK4
 * start is the package's) and steps the AB4 phase only.  A lane that leaves the
 * common path (a walk of more than a knot, a rotation beyond its series, a
 * threshold crossed) stops there and is counted: the package would hand it to
 * its scalar code.  OpenMP over groups, schedule(dynamic).
 *
 * Usage: lockstep_ab4 IN OUT N_STEPS THREADS REPEATS
 * Prints one line per repeat: "wall_seconds flyer_steps off_path_lanes uniform_fraction cpu_seconds"
 * (cpu_seconds: the process's CPU time over the stepping, all threads; uniform_fraction: -DSAME_ROW's share
 * of follower-steps whose lanes' roots all lie in one knot).  OUT: the final arrays, as IN has them.
 *
 * Variants, chosen at compile time.  Two are shortcuts the package does not take:
 *   -DSAME_ROW      vector loads of the upstream knots when every lane's delay
 *                   root lies in the same knot, tested at run time (the package gathers lane by lane);
 *   -DSHARED_PHASE  one phase table (theta, rate, cos, sin) per flyer for the
 *                   whole ensemble, valid only when every formation has the same
 *                   kinematics and start phase: the knots then hold X and U only.
 * The others are code generation or layout:
 *   -DSCALAR_GATHER eight scalar loads where the plain code gathers the upstream knots (vgatherdpd);
 *   -DPAIR=2        two groups a thread, their operations side by side: sixteen lanes in two zmm registers,
 *                   two independent chains of dependent operations for the core to overlap;
 *   -DGROUPS=2      two groups a thread, their flyer-steps one after the other;
 *   -DRING=256      a ring of the newest 256 knots instead of the package's (sized for the separation
 *                   threshold's delay): a lane whose delay outgrows it leaves the path;
 *   -DBLEND_STORES  a blend and a whole store where the package's select keeps a lane's old entry (not a
 *                   masked store).
 */
#include <immintrin.h>
#include <math.h>
#include <omp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define LANES 8
#define KNOT 6
#define SLOPE_RING 8
#define RESYNC_STEPS 64
#define NEWTON_ITERATIONS 12
#define ROTATION_LIMIT 0.5
#define RUNAWAY_SPEED 1e12
#define EPS 2.220446049250313e-16

/* Lanes stepped together: PAIR groups of eight (-DPAIR=2: two groups' operations side by side, instruction by
 * instruction, so that the core has two independent chains to overlap).  A lane vector is PAIR zmm registers. */
#ifndef PAIR
#define PAIR 1
#endif
#define W (LANES * PAIR)
typedef double V __attribute__((vector_size(8 * W)));
typedef int32_t I __attribute__((vector_size(4 * W)));
typedef uint32_t M;             /* a bit a lane */
#define ALL ((M)((1u << W) - 1u))
typedef union { V v; __m512d h[PAIR]; double d[W]; } VU;
typedef union { I v; __m256i h[PAIR]; int32_t d[W]; } IU;
#define HALF(m, q) ((__mmask8)((m) >> (8 * (q))))

/* Formation columns the step reads (in this order in the input file). */
enum { F_DT, F_THRUST, F_DRAG, F_COLL_SPACING, F_REF_SPEED, F_COLL_GAP, F_SEP_SPACING, F_STALL, F_COLS };
/* Flyer columns (params.FLYER_COLUMNS). */
enum { P_INV_MASS, P_AMP, P_OMEGA, P_PERIOD_STEPS, P_PHASE_STEP, P_COS_STEP, P_SIN_STEP, P_COLS };

static int64_t E, G, N, L, FIRST;
static double *knots, *slopes, *form, *flyer;
static int32_t *root_interval, *last_uncertified, *active0;
#ifdef SHARED_PHASE
static double *phase;        /* (N, knots, 4): theta, rate, cos, sin of each flyer's knot j at j - FIRST */
static int64_t PHASE_KNOTS;
#endif

static const double TWO_PI = 6.283185307179586;
static double INV_TWO_PI;

/* Lane vectors, PAIR zmm registers each: the operations the arithmetic operators do not cover. */
static inline V vset(double a) { VU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_set1_pd(a); return u.v; }
static inline V vabs(V a) { VU u = {.v = a}; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_abs_pd(u.h[q]); return u.v; }
static inline V vsqrt(V a) { VU u = {.v = a}; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_sqrt_pd(u.h[q]); return u.v; }
static inline V vsel(M m, V yes, V no) {
    VU y = {.v = yes}, n = {.v = no};
    for (int q = 0; q < PAIR; q++) n.h[q] = _mm512_mask_blend_pd(HALF(m, q), n.h[q], y.h[q]);
    return n.v;
}
#define COMPARE(name, pred) static inline M name(V a, V b) { \
    VU x = {.v = a}, y = {.v = b}; M m = 0; \
    for (int q = 0; q < PAIR; q++) m |= (M)_mm512_cmp_pd_mask(x.h[q], y.h[q], pred) << (8 * q); \
    return m; }
COMPARE(LT, _CMP_LT_OQ)
COMPARE(LE, _CMP_LE_OQ)
COMPARE(GT, _CMP_GT_OQ)
COMPARE(GE, _CMP_GE_OQ)
COMPARE(EQ, _CMP_EQ_OQ)
#define ICOMPARE(name, op) static inline M name(I a, I b) { \
    IU x = {.v = a}, y = {.v = b}; M m = 0; \
    for (int q = 0; q < PAIR; q++) m |= (M)op(x.h[q], y.h[q]) << (8 * q); \
    return m; }
ICOMPARE(ILT, _mm256_cmplt_epi32_mask)
ICOMPARE(ILE, _mm256_cmple_epi32_mask)
ICOMPARE(IGE, _mm256_cmpge_epi32_mask)
ICOMPARE(IEQ, _mm256_cmpeq_epi32_mask)
static inline I iset(int32_t a) { IU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm256_set1_epi32(a); return u.v; }
static inline I imax(I a, I b) {
    IU x = {.v = a}, y = {.v = b};
    for (int q = 0; q < PAIR; q++) x.h[q] = _mm256_max_epi32(x.h[q], y.h[q]);
    return x.v;
}
static inline I imin(I a, I b) {
    IU x = {.v = a}, y = {.v = b};
    for (int q = 0; q < PAIR; q++) x.h[q] = _mm256_min_epi32(x.h[q], y.h[q]);
    return x.v;
}
/* a + d in the lanes of m */
static inline I iadd_where(I a, M m, int32_t d) {
    IU x = {.v = a};
    for (int q = 0; q < PAIR; q++) x.h[q] = _mm256_mask_add_epi32(x.h[q], HALF(m, q), x.h[q], _mm256_set1_epi32(d));
    return x.v;
}
static inline V icvt(I a) { IU x = {.v = a}; VU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_cvtepi32_pd(x.h[q]); return u.v; }
/* The lanes' entry at offset off of each group's array (p: one pointer a group). */
static inline V vload(double *const *p, int64_t off) {
    VU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_loadu_pd(p[q] + off); return u.v;
}
static inline V vloadu(const double *p) { VU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm512_loadu_pd(p + 8 * q); return u.v; }
static inline I iload(int32_t *const *p, int64_t off) {
    IU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm256_loadu_si256((__m256i *)(p[q] + off)); return u.v;
}
static inline I iloadu(const int32_t *p) {
    IU u; for (int q = 0; q < PAIR; q++) u.h[q] = _mm256_loadu_si256((const __m256i *)(p + 8 * q)); return u.v;
}

/* A lane off the path keeps its entry.  BLEND_STORES: a blend and a whole store instead of a masked store. */
static inline void put(double *const *p, int64_t off, M ok, V value) {
    VU u = {.v = value};
    for (int q = 0; q < PAIR; q++) {
#ifdef BLEND_STORES
        _mm512_storeu_pd(p[q] + off, _mm512_mask_blend_pd(HALF(ok, q), _mm512_loadu_pd(p[q] + off), u.h[q]));
#else
        _mm512_mask_storeu_pd(p[q] + off, HALF(ok, q), u.h[q]);
#endif
    }
}

static inline void put_i(int32_t *const *p, int64_t off, M ok, I value) {
    IU u = {.v = value};
    for (int q = 0; q < PAIR; q++) {
#ifdef BLEND_STORES
        __m256i *at = (__m256i *)(p[q] + off);
        _mm256_storeu_si256(at, _mm256_mask_blend_epi32(HALF(ok, q), _mm256_loadu_si256(at), u.h[q]));
#else
        _mm256_mask_storeu_epi32(p[q] + off, HALF(ok, q), u.h[q]);
#endif
    }
}

/* Ring slot of knots j (history.ring_slot): j - base, wrapped once. */
static inline I slot_of(I j, int32_t base, int32_t length) {
    I slot = j - base;
    return iadd_where(slot, ILT(slot, iset(0)), length);
}

static inline int32_t slot1(int32_t j, int32_t base, int32_t length) {
    int32_t slot = j - base;
    return slot < 0 ? slot + length : slot;
}

/* Lane m of entry c of each lane's own knot slot of flyer n (history.lane_row): a gather. */
static inline V knot_gather(double *const *k, int64_t n, I slot, int c) {
    const __m256i iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    IU s = {.v = slot};
    VU u;
#ifdef SCALAR_GATHER
    (void)iota;
    for (int m = 0; m < W; m++)
        u.d[m] = k[m / LANES][(n * L + s.d[m]) * KNOT * LANES + c * LANES + m % LANES];
#else
    for (int q = 0; q < PAIR; q++) {
        __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(s.h[q], _mm256_set1_epi32(KNOT * LANES)),
                                       _mm256_add_epi32(_mm256_set1_epi32((int32_t)(n * L * KNOT * LANES + c * LANES)), iota));
        u.h[q] = _mm512_i32gather_pd(idx, k[q], 8);
    }
#endif
    return u.v;
}

#ifdef SHARED_PHASE
/* Entry c of flyer n's phase at the lanes' knots j (absolute). */
static inline V phase_gather(int64_t n, I j, int c) {
    IU s = {.v = j};
    VU u;
    for (int q = 0; q < PAIR; q++) {
        __m256i idx = _mm256_add_epi32(_mm256_slli_epi32(s.h[q], 2),
                                       _mm256_set1_epi32((int32_t)((n * PHASE_KNOTS - FIRST) * 4 + c)));
        u.h[q] = _mm512_i32gather_pd(idx, phase, 8);
    }
    return u.v;
}

/* The one phase table: formation 0's past phase knots, then its steps (history.turn_by_step, the resync). */
static void build_phase(int64_t n_steps) {
    for (int64_t n = 0; n < N; n++) {
        const double *p = flyer + n * P_COLS;
        double *t = phase + n * PHASE_KNOTS * 4;
        for (int64_t j = FIRST; j < FIRST + L; j++)
            for (int c = 0; c < 4; c++) t[(j - FIRST) * 4 + c] = knots[((n * L + j % L) * KNOT + 2 + c) * LANES];
        for (int64_t j = FIRST + L - 1; j < FIRST + L - 1 + n_steps; j++) {
            double *o = t + (j - FIRST) * 4, *q = o + 4;
            double theta = o[0], theta_new = theta + p[P_PHASE_STEP];
            double c = o[2] * p[P_COS_STEP] - o[3] * p[P_SIN_STEP];
            double s = o[3] * p[P_COS_STEP] + o[2] * p[P_SIN_STEP];
            double rounding = (theta_new - theta) - p[P_PHASE_STEP];
            q[0] = theta_new;
            q[1] = o[1];
            q[2] = c - s * rounding;
            q[3] = s + c * rounding;
            if (((j - L + 2) & (RESYNC_STEPS - 1)) == 0) { q[2] = cos(theta_new); q[3] = sin(theta_new); }
        }
    }
}
#endif

/* history.rotation_series: (cos, sin) of an angle d past (c0, s0), Estrin's scheme in d^2. */
static inline V rotation_cos(V c0, V s0, V d) {
    const double S0 = 1.0, S1 = -1.0 / 6.0, S2 = 1.0 / 120.0, S3 = -1.0 / 5040.0, S4 = 1.0 / 362880.0,
                 S5 = -1.0 / 39916800.0, S6 = 1.0 / 6227020800.0;
    const double C0 = 1.0, C1 = -0.5, C2 = 1.0 / 24.0, C3 = -1.0 / 720.0, C4 = 1.0 / 40320.0,
                 C5 = -1.0 / 3628800.0, C6 = 1.0 / 479001600.0, C7 = -1.0 / 87178291200.0;
    V x = d * d, x2 = x * x, x4 = x2 * x2;
    V sin_d = (((vset(S0) + vset(S1) * x) + x2 * (vset(S2) + vset(S3) * x))
               + x4 * ((vset(S4) + vset(S5) * x) + x2 * vset(S6))) * d;
    V cos_d = ((vset(C0) + vset(C1) * x) + x2 * (vset(C2) + vset(C3) * x))
              + x4 * ((vset(C4) + vset(C5) * x) + x2 * (vset(C6) + vset(C7) * x));
    return c0 * cos_d - s0 * sin_d;
}

/* lockstep.delay_root: Halley's root from the secant root, else a Newton step from it, else safeguarded Newton. */
static inline V delay_root(M ok, V x, V x0, V v0, V x1, V v1, V h) {
    /* history.hermite_coefficients, then history.halley_step */
    V d = x1 - x0;
    V a1 = h * v0;
    V a2 = (vset(3.0) * d - vset(2.0) * a1) - h * v1;
    V a3 = (vset(-2.0) * d + a1) + h * v1;
    V c0 = x0 - x;
    V inv_d = vset(1.0) / d;
    V tol = vset(4.0 * EPS) * (vset(1.0) + (vabs(x) + vabs(x0)) * inv_d);
    V t = (-c0) * inv_d;
    V r = (t * (t - vset(1.0))) * (a2 + a3 * (t + vset(1.0)));
    V dr = a1 + t * (vset(2.0) * a2 + (vset(3.0) * a3) * t);
    V ddr = vset(2.0) * a2 + (vset(6.0) * a3) * t;
    V den = (vset(2.0) * dr) * dr - r * ddr;
    V step = ((vset(2.0) * r) * dr) / den;
    V sigma = t - step;
    V size = vabs(step);
    M valid = GT(den, vset(0.0)) & GT(dr, vset(0.0)) & GE(sigma, vset(0.0)) & LE(sigma, vset(1.0));
    M accepted = valid & LE(((((vset(0.25) * ddr) * ddr + vabs(a3) * dr) * size) * size) * size, (tol * dr) * dr);
    M done = accepted | (~ok & ALL);
    if (done == ALL) return sigma;
    {
        /* history.newton_after_halley, for all lanes (about one root in seventy needs it here) */
        V residual = c0 + sigma * (a1 + sigma * (a2 + sigma * a3));
        V slope = a1 + sigma * (vset(2.0) * a2 + (vset(3.0) * sigma) * a3);
        V s_newton = sigma - residual / slope;
        V moved = vabs(s_newton - sigma);
        M newton_accepted = valid & GT(slope, vset(0.0)) & GE(s_newton, vset(0.0)) & LE(s_newton, vset(1.0))
                            & LE((vabs(a2 + (vset(3.0) * a3) * sigma) * moved) * moved, tol * slope);
        M taken = ~done & newton_accepted;
        sigma = vsel(taken, s_newton, sigma);
        done |= taken;
    }
    if (done == ALL) return sigma;
    /* The rarer lanes, one by one, with the masked vector code's arithmetic: the safeguarded Newton. */
    VU A1 = {.v = a1}, A2 = {.v = a2}, A3 = {.v = a3}, CC = {.v = c0}, ID = {.v = inv_d}, TL = {.v = tol};
    VU T = {.v = t}, R = {.v = r}, SG = {.v = sigma};
    for (int m = 0; m < W; m++) {
        if (done >> m & 1) continue;
        double b1 = A1.d[m], b2 = A2.d[m], b3 = A3.d[m], e0 = CC.d[m], tl = TL.d[m];
        double s = fmin(fmax(T.d[m] - R.d[m] * ID.d[m], 0.0), 1.0);
        double lo = 0.0, hi = 1.0;
        for (int it = 0; it < NEWTON_ITERATIONS; it++) {
            double res = e0 + s * (b1 + s * (b2 + s * b3));
            if (res == 0.0) break;
            if (res < 0.0) lo = s; else hi = s;
            double sl = b1 + s * (2.0 * b2 + (3.0 * s) * b3);
            double trial = s - res / sl;
            int newton = sl > 0.0 && trial >= lo && trial <= hi;
            double s_new = newton ? trial : 0.5 * (lo + hi);
            double mv = fabs(s_new - s);
            int converged = mv <= tl || (newton && (fabs(b2 + (3.0 * b3) * s) * mv) * mv <= tl * sl);
            s = s_new;
            if (converged) break;
        }
        SG.d[m] = s;
    }
    return SG.v;
}

/* PAIR consecutive groups' arrays (a pointer each), their tables and the state their step carries from flyer to
 * flyer. */
struct group {
    double *K[PAIR], *S[PAIR];
    int32_t *RI[PAIR], *LU[PAIR];
    double fcol[16][P_COLS][W];
    int32_t period[16][W];
    V h, a, b, w, collision_product, collision_gap, separation_factor, stall_speed;
    V up_x_new, up_rate_new;
    M active;
    int64_t uniform, tried;
};

static void group_init(struct group *q, int64_t g) {
    const int64_t NL = N * L * KNOT * LANES;
    for (int r = 0; r < PAIR; r++) {
        q->K[r] = knots + (g + r) * NL;
        q->S[r] = slopes + (g + r) * N * SLOPE_RING * LANES;
        q->RI[r] = root_interval + (g + r) * N * LANES;
        q->LU[r] = last_uncertified + (g + r) * N * LANES;
    }
    /* The formation and flyer tables per lane (loop-invariant: loaded once); lane m is formation g 8 + m. */
    double col[F_COLS][W];
    for (int m = 0; m < W; m++) {
        int64_t e = g * LANES + m;
        for (int c = 0; c < F_COLS; c++) col[c][m] = form[e * F_COLS + c];
        for (int n = 0; n < N; n++) {
            for (int c = 0; c < P_COLS; c++) q->fcol[n][c][m] = flyer[(e * N + n) * P_COLS + c];
            q->period[n][m] = (int32_t)q->fcol[n][P_PERIOD_STEPS][m];
        }
    }
    q->h = vloadu(col[F_DT]);
    q->a = vloadu(col[F_THRUST]);
    q->b = vloadu(col[F_DRAG]);
    q->collision_product = vloadu(col[F_COLL_SPACING]) * (vset(TWO_PI) * vloadu(col[F_REF_SPEED]));
    q->collision_gap = vloadu(col[F_COLL_GAP]);
    q->separation_factor = vloadu(col[F_SEP_SPACING]) * vset(TWO_PI);
    q->stall_speed = vloadu(col[F_STALL]);
    q->w = q->h / vset(24.0);
    q->active = 0;
    for (int m = 0; m < W; m++) q->active |= (M)(active0[g * LANES + m] != 0) << m;
    q->uniform = q->tried = 0;
}

/* One flyer-step of lockstep.step_group (AB4) for one group: flyer n from step k. */
static inline __attribute__((always_inline)) void flyer_step(struct group *q, int64_t n, int32_t k, int32_t base) {
    const int32_t j_now = k + (int32_t)L - 1, newest = j_now + 1;
    const int32_t slot_now = slot1(j_now, base, L), slot_new = newest - base;
    double *const *K = q->K, *const *S = q->S;
    int32_t *const *RI = q->RI, *const *LU = q->LU;
    double (*fcol)[P_COLS][W] = q->fcol;
    int32_t (*period)[W] = q->period;
    const V h = q->h, a = q->a, b = q->b, w = q->w;
    const V collision_product = q->collision_product, collision_gap = q->collision_gap;
    const V separation_factor = q->separation_factor, stall_speed = q->stall_speed;
    const V up_x_new = q->up_x_new, up_rate_new = q->up_rate_new;
    const M active = q->active;
    const V C0 = vset(55.0), C1 = vset(-59.0), C2 = vset(37.0), C3 = vset(-9.0);

    const int64_t own = (n * L + slot_now) * KNOT * LANES;
    V x = vload(K, own), u = vload(K, own + LANES);
    V inv_mass = vloadu(fcol[n][P_INV_MASS]), amp = vloadu(fcol[n][P_AMP]);
    V omega = vloadu(fcol[n][P_OMEGA]);
    V phase_step = vloadu(fcol[n][P_PHASE_STEP]);
    V cos_step = vloadu(fcol[n][P_COS_STEP]), sin_step = vloadu(fcol[n][P_SIN_STEP]);
    M ok = active;
#ifdef SHARED_PHASE
    double *ph = phase + (n * PHASE_KNOTS + j_now - FIRST) * 4;
    V theta = vset(ph[0]), cos_own = vset(ph[2]), sin_own = vset(ph[3]);
#else
    V theta = vload(K, own + 2 * LANES);
    V cos_own = vload(K, own + 4 * LANES), sin_own = vload(K, own + 5 * LANES);
#endif
#ifdef SHARED_PHASE
    /* The new knot's phase is in the table already. */
    (void)theta; (void)sin_own; (void)phase_step; (void)cos_step; (void)sin_step;
#else
    /* history.turn_by_step */
    V theta_new = theta + phase_step;
    V c = cos_own * cos_step - sin_own * sin_step;
    V s = sin_own * cos_step + cos_own * sin_step;
    V rounding = (theta_new - theta) - phase_step;
    V cos_new = c - s * rounding, sin_new = s + c * rounding;
#endif
    const int64_t ring = n * SLOPE_RING * LANES;
    V f0 = vload(S, ring + ((k - 0) & (SLOPE_RING - 1)) * LANES);
    V f1 = vload(S, ring + ((k - 1) & (SLOPE_RING - 1)) * LANES);
    V f2 = vload(S, ring + ((k - 2) & (SLOPE_RING - 1)) * LANES);
    V sp0 = vload(K, (n * L + slot1(j_now - 1, base, L)) * KNOT * LANES + LANES);
    V sp1 = vload(K, (n * L + slot1(j_now - 2, base, L)) * KNOT * LANES + LANES);
    V sp2 = vload(K, (n * L + slot1(j_now - 3, base, L)) * KNOT * LANES + LANES);
    V wake = vset(0.0);
    I j = iset(0);
    if (n > 0) {
        I lo = imax(iset(newest - (int32_t)L + 1), iload(LU, (n - 1) * LANES) + 1);
        j = imin(imax(iload(RI, n * LANES), lo), iset(newest - 1));
        V x_at_j, x_after;
#ifdef SAME_ROW
        int32_t j_first = ((IU){.v = j}).d[0];
        int same = IEQ(j, iset(j_first)) == ALL;
        if (same) {
            x_at_j = vload(K, ((n - 1) * L + slot1(j_first, base, L)) * KNOT * LANES);
            x_after = vload(K, ((n - 1) * L + slot1(j_first + 1, base, L)) * KNOT * LANES);
        } else
#endif
        {
            x_at_j = knot_gather(K, n - 1, slot_of(j, base, L), 0);
            x_after = knot_gather(K, n - 1, slot_of(j + 1, base, L), 0);
        }
        /* The walk: one knot either way. */
        j = iadd_where(j, LT(x_after, x), 1);
        j = iadd_where(j, GT(x_at_j, x), -1);
        I j1 = j + 1;
        V x0, v0, x1, v1, theta0, rate0, c0, s0, theta1;
#ifdef SAME_ROW
        j_first = ((IU){.v = j}).d[0];
        same = IEQ(j, iset(j_first)) == ALL;
        q->tried++;
        if (same) {
            q->uniform++;
            int32_t q0 = slot1(j_first, base, L), q1 = slot1(j_first + 1, base, L);
            const int64_t k0 = ((n - 1) * L + q0) * KNOT * LANES, k1 = ((n - 1) * L + q1) * KNOT * LANES;
            x0 = vload(K, k0); v0 = vload(K, k0 + LANES);
            x1 = vload(K, k1); v1 = vload(K, k1 + LANES);
#ifdef SHARED_PHASE
            double *p0 = phase + ((n - 1) * PHASE_KNOTS + j_first - FIRST) * 4, *p1 = p0 + 4;
            theta0 = vset(p0[0]); rate0 = vset(p0[1]); c0 = vset(p0[2]); s0 = vset(p0[3]);
            theta1 = vset(p1[0]);
#else
            theta0 = vload(K, k0 + 2 * LANES); rate0 = vload(K, k0 + 3 * LANES);
            c0 = vload(K, k0 + 4 * LANES); s0 = vload(K, k0 + 5 * LANES);
            theta1 = vload(K, k1 + 2 * LANES);
#endif
        } else
#endif
        {
            I q0 = slot_of(j, base, L), q1 = slot_of(j1, base, L);
            x0 = knot_gather(K, n - 1, q0, 0); v0 = knot_gather(K, n - 1, q0, 1);
            x1 = knot_gather(K, n - 1, q1, 0); v1 = knot_gather(K, n - 1, q1, 1);
#ifdef SHARED_PHASE
            theta0 = phase_gather(n - 1, j, 0); rate0 = phase_gather(n - 1, j, 1);
            c0 = phase_gather(n - 1, j, 2); s0 = phase_gather(n - 1, j, 3);
            theta1 = phase_gather(n - 1, j1, 0);
#else
            theta0 = knot_gather(K, n - 1, q0, 2); rate0 = knot_gather(K, n - 1, q0, 3);
            c0 = knot_gather(K, n - 1, q0, 4); s0 = knot_gather(K, n - 1, q0, 5);
            theta1 = knot_gather(K, n - 1, q1, 2);
#endif
        }
        ok &= ILT(lo, iset(newest)) & IGE(j, lo) & ILE(j1, iset(newest)) & LE(x0, x) & GE(x1, x);
        V sigma = delay_root(ok, x, x0, v0, x1, v1, h);
        /* stepper.wake_from_passage: steady phase, no decay */
        V offset = sigma * (theta1 - theta0);
        ok &= LE(vabs(offset), vset(ROTATION_LIMIT));
        V rotated = rotation_cos(c0, s0, offset);
        V cos_up = vsel(EQ(offset, vset(0.0)), c0, rotated);
        wake = ((vloadu(fcol[n - 1][P_AMP]) * rate0) * vset(INV_TWO_PI)) * cos_up;
    }
    V force = vset(0.0);
    /* Physics.heave_speed, Physics.acceleration; then the AB4 sums */
    V own_heave = ((amp * omega) * vset(INV_TWO_PI)) * cos_own;
    V rel = own_heave - wake;
    V accel = (((a * rel) * rel - (b * vsqrt(vabs(u))) * u) + a * force) * inv_mass;
    V x_new = (x + w * ((C1 * sp0 + C2 * sp1) + C3 * sp2)) + (w * C0) * u;
    V u_new = (u + w * ((C1 * f0 + C2 * f1) + C3 * f2)) + (w * C0) * accel;
#ifndef SHARED_PHASE
    if (((k + 1) & (RESYNC_STEPS - 1)) == 0) {
        VU th = {.v = theta_new}, cs, sn;
        for (int m = 0; m < W; m++) { cs.d[m] = cos(th.d[m]); sn.d[m] = sin(th.d[m]); }
        cos_new = cs.v;
        sin_new = sn.v;
    }
#endif
    ok &= LE(vabs(x_new), vset(1e300)) & LE(vabs(u_new), vset(RUNAWAY_SPEED));
    /* stepper.check_events: a threshold crossed leaves the path */
    ok &= GT(u_new, stall_speed);
    if (n > 0) {
        V gap = up_x_new - x_new;
        ok &= GE(gap * up_rate_new, collision_product) & GE(gap, collision_gap);
        I per = iloadu(period[n - 1]);
        V flown = up_x_new - knot_gather(K, n - 1, slot_of(iset(newest) - per, base, L), 0);
        ok &= GT(flown, vset(0.0)) & LE((gap * up_rate_new) * (icvt(per) * h), separation_factor * flown);
    }
    V moved = x_new - x;
    M certified = GT(moved, vset(0.0)) & GE(u, vset(0.0)) & GE(u_new, vset(0.0))
                  & LE((h * u) * (h * u) + (h * u_new) * (h * u_new), (vset(9.0) * moved) * moved);
    /* The new knot, the acceleration, the root's interval: lanes off the path keep theirs. */
    const int64_t nk = (n * L + slot_new) * KNOT * LANES;
    put(K, nk, ok, x_new);
    put(K, nk + LANES, ok, u_new);
#ifndef SHARED_PHASE
    put(K, nk + 2 * LANES, ok, theta_new);
    put(K, nk + 4 * LANES, ok, cos_new);
    put(K, nk + 5 * LANES, ok, sin_new);
#endif
    put(S, ring + ((k + 1) & (SLOPE_RING - 1)) * LANES, ok, accel);
    if (n > 0) put_i(RI, n * LANES, ok, j + 1);
    put_i(LU, n * LANES, ok & ~certified, iset(j_now));
    q->active = ok;
    q->up_x_new = x_new;
    q->up_rate_new = omega;
}

/* lockstep.step_group for AB4 on the groups g .. g + GROUPS - 1 from step FIRST for n_steps steps, their flyer-steps
 * interleaved (GROUPS > 1 gives the core independent work to overlap); the lanes still on the path go to on_path. */
#ifndef GROUPS
#define GROUPS 1
#endif
static void step_groups(int64_t g, int64_t n_steps, __mmask8 *on_path, int64_t *uniform, int64_t *tried) {
    struct group q[GROUPS];
    for (int r = 0; r < GROUPS; r++) group_init(&q[r], g + r * PAIR);
    for (int64_t i = 0; i < n_steps; i++) {
        M any = 0;
        for (int r = 0; r < GROUPS; r++) any |= q[r].active;
        if (!any) break;
        int32_t k = (int32_t)(FIRST + i);
        int32_t newest = k + (int32_t)L;
        int32_t base = newest - newest % (int32_t)L;
        for (int r = 0; r < GROUPS; r++) q[r].up_x_new = q[r].up_rate_new = vset(0.0);
        for (int64_t n = 0; n < N; n++)
            for (int r = 0; r < GROUPS; r++) flyer_step(&q[r], n, k, base);
    }
    for (int r = 0; r < GROUPS; r++) {
        for (int p = 0; p < PAIR; p++) on_path[g + r * PAIR + p] = HALF(q[r].active, p);
        *uniform += q[r].uniform;
        *tried += q[r].tried;
    }
}

static void *read_all(FILE *f, size_t bytes) {
    void *p = aligned_alloc(64, (bytes + 63) / 64 * 64);
    if (!p || fread(p, 1, bytes, f) != bytes) { fprintf(stderr, "short input\n"); exit(2); }
    return p;
}

int main(int argc, char **argv) {
    if (argc != 6) { fprintf(stderr, "usage: %s IN OUT N_STEPS THREADS REPEATS\n", argv[0]); return 2; }
    INV_TWO_PI = 1.0 / TWO_PI;
    int64_t n_steps = atol(argv[3]);
    int threads = atoi(argv[4]), repeats = atoi(argv[5]);
    FILE *f = fopen(argv[1], "rb");
    if (!f) { perror(argv[1]); return 2; }
    int64_t head[6];
    if (fread(head, sizeof head, 1, f) != 1) { fprintf(stderr, "short input\n"); return 2; }
    E = head[0]; G = head[1]; N = head[2]; L = head[3]; FIRST = head[4];
    if (N > 16 || G * LANES > E || G % (GROUPS * PAIR)) {
        fprintf(stderr, "bad header (or groups not a multiple of %d)\n", GROUPS * PAIR);
        return 2;
    }
    size_t n_knots = (size_t)G * N * L * KNOT * LANES, n_slopes = (size_t)G * N * SLOPE_RING * LANES;
    size_t n_flyer = (size_t)G * N * LANES;
    double *knots_in = read_all(f, n_knots * 8), *slopes_in = read_all(f, n_slopes * 8);
    int32_t *ri_in = read_all(f, n_flyer * 4), *lu_in = read_all(f, n_flyer * 4);
    active0 = read_all(f, (size_t)G * LANES * 4);
    form = read_all(f, (size_t)E * F_COLS * 8);
    flyer = read_all(f, (size_t)E * N * P_COLS * 8);
    fclose(f);
    const int64_t L_given = L;
#ifdef RING
    /* The newest RING knots only, in a ring of that length: knot j becomes j + RING - L (an absolute index is
     * the step plus the ring's length), and so do the root intervals and uncertified knots. */
    if (RING > L) { fprintf(stderr, "RING %d is longer than the history (%lld)\n", RING, (long long)L); return 2; }
    const int64_t shift = RING - L;
    double *compact = aligned_alloc(64, (size_t)G * N * RING * KNOT * LANES * 8);
    for (int64_t gn = 0; gn < G * N; gn++)
        for (int64_t j = FIRST + L - RING; j < FIRST + L; j++)
            memcpy(compact + (gn * RING + (j + shift) % RING) * KNOT * LANES,
                   knots_in + (gn * L + j % L) * KNOT * LANES, KNOT * LANES * 8);
    free(knots_in);
    knots_in = compact;
    for (size_t q = 0; q < n_flyer; q++) { ri_in[q] += (int32_t)shift; lu_in[q] += (int32_t)shift; }
    L = RING;
    n_knots = (size_t)G * N * L * KNOT * LANES;
#endif
    knots = aligned_alloc(64, n_knots * 8);
    slopes = aligned_alloc(64, n_slopes * 8);
    root_interval = aligned_alloc(64, (n_flyer * 4 + 63) / 64 * 64);
    last_uncertified = aligned_alloc(64, (n_flyer * 4 + 63) / 64 * 64);
#ifdef SHARED_PHASE
    /* Formation 0's phase stands for all (the caller checked that every formation's is the same). */
    PHASE_KNOTS = L + n_steps;
    phase = malloc((size_t)N * PHASE_KNOTS * 4 * 8);
#endif
    omp_set_num_threads(threads);
    __mmask8 *on_path = malloc(G * sizeof(__mmask8));
    for (int rep = 0; rep < repeats; rep++) {
        memcpy(knots, knots_in, n_knots * 8);
        memcpy(slopes, slopes_in, n_slopes * 8);
        memcpy(root_interval, ri_in, n_flyer * 4);
        memcpy(last_uncertified, lu_in, n_flyer * 4);
        int64_t uniform = 0, tried = 0;
        struct timespec c0, c1;
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
        double t0 = omp_get_wtime();
#ifdef SHARED_PHASE
        build_phase(n_steps);
#endif
        #pragma omp parallel for schedule(dynamic) reduction(+ : uniform, tried)
        for (int64_t g = 0; g < G; g += GROUPS * PAIR) step_groups(g, n_steps, on_path, &uniform, &tried);
        double t1 = omp_get_wtime();
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
        double cpu = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
        int64_t off = 0;
        for (int64_t g = 0; g < G; g++)
            for (int m = 0; m < LANES; m++)
                off += active0[g * LANES + m] && !(on_path[g] >> m & 1);
        printf("%.6f %lld %lld %.6f %.6f\n", t1 - t0, (long long)(G * LANES * N * n_steps), (long long)off,
               tried ? (double)uniform / (double)tried : 0.0, cpu);
        fflush(stdout);
    }
    FILE *o = fopen(argv[2], "wb");
    if (!o) { perror(argv[2]); return 2; }
#ifdef RING
    /* Back in the given ring (only its newest RING knots are known; the rest are zeros). */
    double *full = calloc((size_t)G * N * L_given * KNOT * LANES, 8);
    for (int64_t gn = 0; gn < G * N; gn++)
        for (int64_t j = FIRST + n_steps; j < FIRST + n_steps + RING; j++)
            memcpy(full + (gn * L_given + (j - shift) % L_given) * KNOT * LANES,
                   knots + (gn * RING + j % RING) * KNOT * LANES, KNOT * LANES * 8);
    for (size_t q = 0; q < n_flyer; q++) { root_interval[q] -= (int32_t)shift; last_uncertified[q] -= (int32_t)shift; }
    fwrite(full, 8, (size_t)G * N * L_given * KNOT * LANES, o);
#else
    (void)L_given;
    fwrite(knots, 8, n_knots, o);
#endif
    fwrite(slopes, 8, n_slopes, o);
    fwrite(root_interval, 4, n_flyer, o);
    fwrite(last_uncertified, 4, n_flyer, o);
    for (int64_t g = 0; g < G; g++)
        for (int m = 0; m < LANES; m++) {
            int32_t a = on_path[g] >> m & 1;
            fwrite(&a, 4, 1, o);
        }
    fclose(o);
    return 0;
}
