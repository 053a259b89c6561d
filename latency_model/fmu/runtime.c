/* The rotor-state estimator as an FMI 2.0 co-simulation slave, or FMI 3.0 compiled with -DFMI3 (exported by
 * latency_model).
 *
 * One source for both kinds and both FMI versions; config.h (written per export) says which, how many blades, the value references
 * and, for the sampled kind, the per-sample pattern of a rev from the discrete-event timeline.
 *
 * KIND_SAMPLED 0, "equivalent": each channel delayed by tau (gain K, optional lag T: K e^{-tau s}/(T s + 1)),
 *   the tip-path plane z = beta1c + j beta1s by K_tpp e^{j theta} z(t - tau_tpp). The inputs are kept as a
 *   history of communication points; the delayed input is read from it by interpolation (linear, or cubic
 *   Hermite with the rate input as the angle's derivative), never rounded to whole steps. Past the newest point
 *   (a communication step longer than tau) it is extrapolated from that point with its input derivative (or
 *   the rate input in Hermite mode); an output read after new inputs are set is evaluated again with them.
 * KIND_SAMPLED 1, "sampled": the hub clock locked to the 1/rev pulse (integer division of the rev period in
 *   timer ticks), each sample's instant and latency from the pattern table, the host's time axis from the
 *   sample timer and its rotor speed from the 1/rev toggle, the complementary filter (Tustin) at the measured
 *   interval and speed, and the hold of each estimate until the next.
 *
 * Build: cc -shared -fPIC -O2 -ffp-contract=off -std=c99 -I. latency_fmu.c -o <modelIdentifier>.so -lm
 * (add -DFMI3 for FMI 3.0, with fmi3_stubs.h next to it).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif
#include "config.h"

#define TWO_PI (2.0 * 3.14159265358979323846)
#define TICK_TOL 1e-6 /* latency_model.clock.TICK_TOLERANCE */
#define MAXPEND 16
#define QCAP 8

typedef struct {
    double t_avail, b, bd, psi_s;
    int valid;
} Est;

typedef struct {
    double t_trig, t_s;
    int k;
    long long timer;
} Pend;

#if KIND_SAMPLED
typedef struct {
    /* hub clock (latency_model.components.hub_clock) */
    int locked, next_k, k;
    long long period_ticks, sub_ticks;
    double anchor, last_edge, free_next, next_edge_psi, busy_until;
    int have_edge;
    int npend;
    Pend pend[MAXPEND];
    /* host time axis and rotor speed (latency_model.physics.speed_estimate) */
    int have_timer;
    long long timer_prev;
    double t_host;
    int toggle_prev; /* -1: none yet */
    double tog[2];
    int ntog, fresh, have_tstart;
    double t_start;
    double t_last[SPR + 1];
    int nlast, ilast;
    /* filter of each blade (latency_model.physics.complementary, Tustin) */
    double y1[NB], y2[NB], up1[NB], up2[NB];
    int have_u[NB];
    /* estimates on their way to the host, and the held ones */
    int nq[NB], q0[NB];
    Est q[NB][QCAP];
    Est held[NB];
    unsigned long long rng;
    int have_spare;
    double spare;
} Samp;
#endif

typedef struct {
    const char *name;
#ifdef FMI3
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
#else
    const fmi2CallbackFunctions *cb;
#endif
    double r[NREAL];
    int ints[NINT];
    double der[NREAL]; /* input derivatives (fmi2SetRealInputDerivatives) */
    int have_der;
    double t0, t; /* start, current communication point */
    int initialized, dirty;
    /* history of communication points: times and the channels */
    int cap, head, n;
    double *ht, *hu, *hd; /* hu, hd: cap x NCH values and derivatives */
    double u_now[NCH], d_now[NCH];
#if KIND_SAMPLED
    Samp s;
    Samp quiet; /* only .held is used: the outputs' state on the quick path of samp_eval */
    double t_committed, quiet_s;
#else
    double lag[NOUT_LAG], t_lag; /* LOES lag states at t_lag */
#endif
} Inst;

/* ------------------------------------------------------------------------------------------------ helpers */
#ifdef FMI3
#define ST_ERROR fmi3Error
static void logmsg(Inst *m, fmi3Status st, const char *msg) {
    if (m && m->log) m->log(m->env, st, "logError", msg);
}
#else
#define ST_ERROR fmi2Error
static void logmsg(Inst *m, fmi2Status st, const char *msg) {
    if (m && m->cb && m->cb->logger) m->cb->logger(m->cb->componentEnvironment, m->name, st, "log", msg);
}
#endif

static long long timer_ticks(double t_s, double hz) { return (long long)floor(t_s * hz + TICK_TOL); }

/* Channel values at time t between history points i and i+1 (or extrapolated past the newest). */
static int find_seg(const Inst *m, double t) {
    /* index (0..n-1, relative to head) of the last point with time <= t; -1 before the first */
    int lo = 0, hi = m->n - 1;
    if (m->n == 0 || t < m->ht[m->head]) return -1;
    if (t >= m->ht[(m->head + hi) % m->cap]) return hi;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (m->ht[(m->head + mid) % m->cap] <= t) lo = mid; else hi = mid;
    }
    return lo;
}

static double hermite(double ta, double ya, double da, double tb, double yb, double db, double t) {
    double h = tb - ta, s = (t - ta) / h, s2 = s * s, s3 = s2 * s;
    return (2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * h * da + (-2 * s3 + 3 * s2) * yb + (s3 - s2) * h * db;
}

/* Value of channel c at time t from the history (hermite: use the derivative channel). */
static double hist_value(const Inst *m, int c, double t, int herm) {
    int i = find_seg(m, t);
    if (i < 0) return m->hu[(size_t)m->head * NCH + c]; /* before the first point: its value */
    int a = (m->head + i) % m->cap;
    double ta = m->ht[a], ya = m->hu[(size_t)a * NCH + c], da = m->hd[(size_t)a * NCH + c];
    if (i == m->n - 1) return ya + da * (t - ta); /* past the newest point: extrapolated */
    int b = (a + 1) % m->cap;
    double tb = m->ht[b], yb = m->hu[(size_t)b * NCH + c];
    if (t == tb) return yb;
    if (herm) return hermite(ta, ya, da, tb, yb, m->hd[(size_t)b * NCH + c], t);
    return ya + (yb - ya) * ((t - ta) / (tb - ta));
}

static int hist_grow(Inst *m) {
    int cap = m->cap ? 2 * m->cap : 64;
    double *ht = (double *)calloc((size_t)cap, sizeof(double));
    double *hu = (double *)calloc((size_t)cap * NCH, sizeof(double));
    double *hd = (double *)calloc((size_t)cap * NCH, sizeof(double));
    if (!ht || !hu || !hd) { free(ht); free(hu); free(hd); return 0; }
    for (int i = 0; i < m->n; i++) {
        int a = (m->head + i) % m->cap;
        ht[i] = m->ht[a];
        memcpy(hu + (size_t)i * NCH, m->hu + (size_t)a * NCH, NCH * sizeof(double));
        memcpy(hd + (size_t)i * NCH, m->hd + (size_t)a * NCH, NCH * sizeof(double));
    }
    free(m->ht); free(m->hu); free(m->hd);
    m->ht = ht; m->hu = hu; m->hd = hd; m->cap = cap; m->head = 0;
    return 1;
}

/* Put the channels of the current inputs at time t into the history (replacing a point at the same time). */
static int hist_put(Inst *m, double t) {
    int last = (m->head + m->n - 1) % (m->cap ? m->cap : 1);
    if (!(m->n > 0 && m->ht[last] == t)) {
        if (m->n == m->cap && !hist_grow(m)) return 0;
        last = (m->head + m->n) % m->cap;
        m->n++;
    }
    m->ht[last] = t;
    memcpy(m->hu + (size_t)last * NCH, m->u_now, NCH * sizeof(double));
    memcpy(m->hd + (size_t)last * NCH, m->d_now, NCH * sizeof(double));
    return 1;
}

/* Drop points no evaluation at or after t_keep can need (keep the one at or before it). */
static void hist_trim(Inst *m, double t_keep) {
    while (m->n > 2 && m->ht[(m->head + 1) % m->cap] <= t_keep) {
        m->head = (m->head + 1) % m->cap;
        m->n--;
    }
}

/* The channels from the inputs (and, for the equivalent kind, the true multiblade coordinates). */
static void make_channels(Inst *m) {
    const double *r = m->r;
    for (int j = 0; j < NB; j++) {
        int base = VR_IN0 + j * NIN_BLADE;
        m->u_now[CH_BETA(j)] = r[base];
        m->u_now[CH_BDOT(j)] = r[base + 1];
#if KIND_SAMPLED
        m->u_now[CH_BDDOT(j)] = r[base + 2];
#endif
    }
    /* azimuth, unwrapped against the newest point's prediction */
    double psi = r[VR_PSI];
    if (m->n > 0) {
        int last = (m->head + m->n - 1) % m->cap;
        double pred = m->hu[(size_t)last * NCH + CH_PSI] + m->hu[(size_t)last * NCH + CH_OMEGA] * (m->t - m->ht[last]);
        if (m->ht[last] == m->t && m->n > 1) {
            int prev = (m->head + m->n - 2) % m->cap;
            pred = m->hu[(size_t)prev * NCH + CH_PSI] + m->hu[(size_t)prev * NCH + CH_OMEGA] * (m->t - m->ht[prev]);
        }
        psi += TWO_PI * floor((pred - psi) / TWO_PI + 0.5);
    }
    m->u_now[CH_PSI] = psi;
    m->u_now[CH_OMEGA] = r[VR_OMEGA];
#if !KIND_SAMPLED && HAS_MBC
    {
        double b0 = 0, b1c = 0, b1s = 0, bd = 0;
        for (int j = 0; j < NB; j++) {
            double p = psi + TWO_PI * j / NB, b = r[VR_IN0 + j * NIN_BLADE];
            b0 += b; b1c += b * cos(p); b1s += b * sin(p);
            bd += ((j + 1) % 2 == 0 ? 1.0 : -1.0) * b;
        }
        m->u_now[CH_B0] = b0 / NB;
        m->u_now[CH_B1C] = 2.0 / NB * b1c;
        m->u_now[CH_B1S] = 2.0 / NB * b1s;
        m->u_now[CH_BD] = bd / NB;
    }
#endif
    /* derivatives: the master's input derivatives, else (Hermite mode) the rate inputs, else 0 */
    int herm = m->ints[VI_HERMITE];
    for (int c = 0; c < NCH; c++) m->d_now[c] = 0.0;
    for (int j = 0; j < NB; j++) {
        int base = VR_IN0 + j * NIN_BLADE;
        if (herm) m->d_now[CH_BETA(j)] = r[base + 1];
#if KIND_SAMPLED
        if (herm) m->d_now[CH_BDOT(j)] = r[base + 2];
        if (m->have_der) m->d_now[CH_BDDOT(j)] = m->der[base + 2];
        else if (herm && m->n > 0) {
            /* no derivative of the acceleration from the master: the backward difference to the newest point */
            int last = (m->head + m->n - 1) % m->cap;
            if (m->ht[last] == m->t && m->n > 1) last = (m->head + m->n - 2) % m->cap;
            double dt = m->t - m->ht[last];
            if (dt > 0) m->d_now[CH_BDDOT(j)] = (r[base + 2] - m->hu[(size_t)last * NCH + CH_BDDOT(j)]) / dt;
        }
#endif
        if (m->have_der && !herm) {
            m->d_now[CH_BETA(j)] = m->der[base];
            m->d_now[CH_BDOT(j)] = m->der[base + 1];
        }
    }
    m->d_now[CH_PSI] = r[VR_OMEGA];
    if (m->have_der) m->d_now[CH_OMEGA] = m->der[VR_OMEGA];
#if !KIND_SAMPLED && HAS_MBC
    /* the multiblade channels are extrapolated from the blades' derivatives (held without any) */
    if (herm || m->have_der) {
        double d0 = 0, d1c = 0, d1s = 0, dd = 0, om = r[VR_OMEGA];
        for (int j = 0; j < NB; j++) {
            double p = psi + TWO_PI * j / NB, b = r[VR_IN0 + j * NIN_BLADE], db = m->d_now[CH_BETA(j)];
            d0 += db;
            d1c += db * cos(p) - om * b * sin(p);
            d1s += db * sin(p) + om * b * cos(p);
            dd += ((j + 1) % 2 == 0 ? 1.0 : -1.0) * db;
        }
        m->d_now[CH_B0] = d0 / NB;
        m->d_now[CH_B1C] = 2.0 / NB * d1c;
        m->d_now[CH_B1S] = 2.0 / NB * d1s;
        m->d_now[CH_BD] = dd / NB;
    }
#endif
}

/* ===================================================================================== equivalent kind */
#if !KIND_SAMPLED
/* LOES lag channels: the lag y' = (K u(t - tau) - y) / T over [t_a, t_b], the delayed input piecewise linear
 * between the history points shifted by tau (exact: the particular solution of a ramp). */
static void lag_advance(const Inst *m, double *y, double t_a, double t_b) {
    double T = m->r[VR_P_T], K = m->r[VR_P_K], tau = m->r[VR_P_TAU];
    double t = t_a;
    while (t < t_b) {
        /* the next breakpoint of the delayed input after t */
        int i = find_seg(m, t - tau);
        double t_next = t_b;
        if (i + 1 < m->n) {
            double tb = m->ht[(m->head + i + 1) % m->cap] + tau;
            if (tb < t_next) t_next = tb;
        }
        if (!(t_next > t)) t_next = t_b;
        double dt = t_next - t, a = exp(-dt / T);
        for (int c = 0; c < NOUT_LAG; c++) {
            double u0 = K * hist_value(m, LAG_CH[c], t - tau, 0), u1 = K * hist_value(m, LAG_CH[c], t_next - tau, 0);
            double s = (u1 - u0) / dt;
            y[c] = (u1 - s * T) + (y[c] - (u0 - s * T)) * a;
        }
        t = t_next;
    }
}

static void eq_outputs(Inst *m) {
    double t = m->t, tau = m->r[VR_P_TAU], K = m->r[VR_P_K];
    int herm = m->ints[VI_HERMITE];
    double y[NOUT_LAG > 0 ? NOUT_LAG : 1];
    int loes = m->r[VR_P_T] > 0;
    if (loes) {
        memcpy(y, m->lag, sizeof(double) * NOUT_LAG);
        lag_advance(m, y, m->t_lag, t);
    }
    for (int c = 0; c < NOUT_LAG; c++) {
        double v = loes ? y[c] : K * hist_value(m, LAG_CH[c], t - tau, herm && LAG_HERM[c]);
        m->r[LAG_VR[c]] = v;
    }
#if HAS_MBC
    {
        double tt = t - m->r[VR_P_TPP_TAU], g = m->r[VR_P_TPP_K], th = m->r[VR_P_TPP_TH];
        double zc = hist_value(m, CH_B1C, tt, 0), zs = hist_value(m, CH_B1S, tt, 0);
        m->r[VR_OUT_B1C] = g * (cos(th) * zc - sin(th) * zs);
        m->r[VR_OUT_B1S] = g * (sin(th) * zc + cos(th) * zs);
    }
#endif
    m->ints[VI_STATUS] = 1;
}

/* After a step to t (inputs known to t_known): advance the lag states as far as the inputs are final. */
static void eq_commit(Inst *m, double t_known) {
    double tau = m->r[VR_P_TAU];
    if (m->r[VR_P_T] > 0) {
        double t_safe = t_known + tau < m->t ? t_known + tau : m->t;
        if (t_safe > m->t_lag) {
            lag_advance(m, m->lag, m->t_lag, t_safe);
            m->t_lag = t_safe;
        }
    }
    double tmax = tau;
#if HAS_MBC
    if (m->r[VR_P_TPP_TAU] > tmax) tmax = m->r[VR_P_TPP_TAU];
#endif
    double keep = (m->r[VR_P_T] > 0 ? m->t_lag : m->t) - tmax;
    hist_trim(m, keep);
}
#endif

/* ======================================================================================== sampled kind */
#if KIND_SAMPLED
static double rng_uniform(Samp *s) { /* splitmix64 -> (0, 1) */
    unsigned long long z = (s->rng += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    return ((double)(z >> 11) + 0.5) / 9007199254740992.0;
}

static double rng_normal(Samp *s) {
    if (s->have_spare) { s->have_spare = 0; return s->spare; }
    double u = rng_uniform(s), v = rng_uniform(s), r = sqrt(-2.0 * log(u));
    s->spare = r * sin(TWO_PI * v);
    s->have_spare = 1;
    return r * cos(TWO_PI * v);
}

/* The inputs between two points (ta, ua, da) and (tb, ub, db). */
typedef struct {
    double ta, tb;
    const double *ua, *da, *ub, *db;
} Seg;

static double seg_at(const Seg *g, int c, double t, int herm) {
    if (t >= g->tb) return g->ub[c];
    if (t <= g->ta) return g->ua[c];
    if (herm) return hermite(g->ta, g->ua[c], g->da[c], g->tb, g->ub[c], g->db[c], t);
    return g->ua[c] + (g->ub[c] - g->ua[c]) * ((t - g->ta) / (g->tb - g->ta));
}

/* When in [t_from, tb] the azimuth reaches target (cubic Hermite with psi' = omega), or +inf. */
static double seg_cross(const Seg *g, double t_from, double target) {
    double pb = g->ub[CH_PSI];
    if (pb < target) return INFINITY;
    if (pb == target) return g->tb;
    double pa = seg_at(g, CH_PSI, t_from, 1);
    if (pa >= target) return t_from;
    double t = g->tb - (pb - target) / (pb - pa) * (g->tb - t_from);
    for (int it = 0; it < 4; it++) {
        double f = seg_at(g, CH_PSI, t, 1) - target, d = seg_at(g, CH_OMEGA, t, 0);
        if (!(d > 0) || f == 0.0) break;
        double tn = t - f / d;
        if (tn < t_from) tn = t_from;
        if (tn > g->tb) tn = g->tb;
        if (fabs(tn - t) < 1e-15) { t = tn; break; }
        t = tn;
    }
    return t;
}

static void fire(const Inst *m, Samp *s, double t, int k) {
    if (t < s->busy_until) return; /* the hub is still busy with the last cycle: the trigger is skipped */
    if (s->npend == MAXPEND) return; /* more triggers in flight than a healthy grid has */
    s->busy_until = t + HUB_BUSY_S[k < 0 ? 0 : k];
    Pend *p = &s->pend[s->npend++];
    p->t_trig = t;
    p->k = k;
    p->t_s = t + FRAME_OFFSET_S[k < 0 ? 0 : k];
    p->timer = timer_ticks(t, m->r[VR_P_TIMER_HZ]);
}

static void lock_clock(Samp *s, double edge, long long ticks) {
    s->period_ticks = ticks;
    s->sub_ticks = ticks / SPR;
    s->anchor = edge;
    s->locked = s->sub_ticks > 0;
    s->k = 0;
    s->next_k = 1;
}

static double max_period_ticks(const Inst *m) { return floor(60.0 / m->r[VR_P_MIN_RPM] * m->r[VR_P_TIMER_HZ] + 0.5); }

/* The 1/rev input capture (latency_model.components.hub_clock.HubClock._on_edge). */
static void on_edge(const Inst *m, Samp *s, double t) {
    s->next_edge_psi += TWO_PI;
    double prev = s->last_edge;
    int had = s->have_edge;
    s->last_edge = t;
    s->have_edge = 1;
    if (!had) return;
    long long ticks = timer_ticks(t - prev, m->r[VR_P_TIMER_HZ]);
    if ((double)ticks >= max_period_ticks(m)) { s->locked = 0; return; }
    lock_clock(s, t, ticks);
    if (s->locked) fire(m, s, t, 0);
}

static double next_timer(const Inst *m, const Samp *s) {
    double f = m->r[VR_P_TIMER_HZ];
    if (s->locked && s->next_k < SPR) return s->anchor + (double)(s->next_k * s->sub_ticks) / f;
    if (s->locked) return s->anchor + m->r[VR_P_LOST_FACTOR] * (double)s->period_ticks / f;
    return s->free_next;
}

static void on_timer(const Inst *m, Samp *s, double t) {
    if (s->locked && s->next_k < SPR) {
        int k = s->k = s->next_k;
        s->next_k = k + 1;
        fire(m, s, t, k);
    } else if (s->locked) {
        s->locked = 0; /* no edge within lost_pulse_factor periods: free-running */
        s->free_next = t;
    } else {
        s->free_next += 1.0 / m->r[VR_P_FALLBACK_HZ];
        fire(m, s, t, -1);
    }
}

static double quantise(double x, double q) { return q > 0 ? q * floor(x / q + 0.5) : x; }

/* One frame at the host: its time axis and rotor speed (latency_model.physics.speed_estimate), each blade's
 * filter step (latency_model.physics.complementary, Tustin), the estimates queued until they are available. */
static void on_sample(const Inst *m, Samp *s, const Seg *g, Pend p) {
    const double *r = m->r;
    double f = r[VR_P_TIMER_HZ];
    int bits = m->ints[VI_TIMER_BITS], herm = m->ints[VI_HERMITE];
    long long mod = bits > 0 ? (1LL << bits) : 0;
    long long timer = mod ? (p.timer % mod) : 0;
    double dt;
    if (mod && s->have_timer) {
        dt = (double)(((timer - s->timer_prev) % mod + mod) % mod) / f;
        s->t_host += dt;
    } else if (mod) {
        dt = r[VR_P_NOMINAL_DT];
        s->t_host = (double)timer / f;
    } else {
        dt = r[VR_P_NOMINAL_DT];
        s->t_host = (s->have_timer ? s->t_host : 0.0) + dt;
    }
    s->have_timer = 1;
    s->timer_prev = timer;
    double t_host = s->t_host;
    s->t_last[s->ilast] = t_host;
    s->ilast = (s->ilast + 1) % (SPR + 1);
    if (s->nlast < SPR + 1) s->nlast++;
    /* the 1/rev toggle channel: high on even revs from the pulse azimuth */
    double psi_s = seg_at(g, CH_PSI, p.t_s, 1);
    long long rev = (long long)floor((psi_s - r[VR_P_PULSE_PSI]) / TWO_PI + 1e-12);
    int high = ((rev % 2) + 2) % 2 == 0;
    if (s->toggle_prev >= 0 && high != s->toggle_prev) {
        s->tog[0] = s->tog[1];
        s->tog[1] = t_host;
        if (s->ntog < 2) s->ntog++;
    }
    s->toggle_prev = high;
    if (!s->have_tstart) { s->have_tstart = 1; s->t_start = t_host; }
    double stale = 60.0 / r[VR_P_MIN_RPM], om = 0.0;
    if (s->ntog >= 2) {
        double last = s->tog[1], period = last - s->tog[0], bound = r[VR_P_LOST_REVS] * period;
        if (period > stale) om = 0.0;
        else if (t_host - last > (bound < stale ? bound : stale)) { s->ntog = 0; s->fresh = 0; om = 0.0; }
        else { s->fresh = 1; om = TWO_PI / period; }
    } else if (s->fresh) {
        double last_edge = s->ntog ? s->tog[1] : s->t_start;
        if (t_host - last_edge > stale) om = 0.0;
        else if (s->nlast > SPR && s->t_last[(s->ilast + SPR) % (SPR + 1)] > s->t_last[s->ilast])
            om = TWO_PI / (s->t_last[(s->ilast + SPR) % (SPR + 1)] - s->t_last[s->ilast]);
        else if (dt > 0 && dt < INFINITY) om = TWO_PI / (SPR * dt);
    }
    int kk = p.k < 0 ? 0 : p.k;
    double k1 = r[VR_P_K1], k2 = r[VR_P_K2];
    for (int j = 0; j < NB; j++) {
        Est e;
        double ts = p.t_trig + SAMPLE_OFFSET_S[j][kk];
        e.t_avail = p.t_trig + LATENCY_S[j][kk];
        e.psi_s = seg_at(g, CH_PSI, ts, 1);
        if (!(om > 0 && dt > 0)) { /* no rotation measured: no estimate, the filter restarts from rest */
            s->have_u[j] = 0;
            s->y1[j] = s->y2[j] = 0.0;
            e.valid = 0;
            e.b = e.bd = 0.0;
        } else {
            double beta = seg_at(g, CH_BETA(j), ts, herm), bdd = seg_at(g, CH_BDDOT(j), ts, herm);
            double om_true = seg_at(g, CH_OMEGA, ts, 0);
            if (r[VR_P_NOISE_B] > 0) beta += r[VR_P_NOISE_B] * rng_normal(s);
            if (r[VR_P_NOISE_BDD] > 0) bdd += r[VR_P_NOISE_BDD] * rng_normal(s);
            beta = quantise(beta, r[VR_P_Q_B]);
            bdd = quantise(bdd, r[VR_P_Q_BDD]);
            double om2b = om_true * om_true * beta; /* the reconstruction's Omega^2 beta (true speed) */
            if (!s->have_u[j]) { s->up1[j] = om2b; s->up2[j] = bdd; s->have_u[j] = 1; }
            /* the Tustin matrices of complementary._tustin: the same operations in the same order */
            double K1 = k1 * om, K2 = k2 * om, h = 0.5 * dt;
            double a = 1.0 + h * K1, b = -h * om, c = h * K2, d = 1.0, det = a * d - b * c;
            double l00 = d / det, l01 = -b / det, l10 = -c / det, l11 = a / det;
            double i00 = 1.0 - h * K1, i01 = h * om, i10 = -h * K2, i11 = 1.0;
            double h00 = h * K1, h01 = 0.0, h10 = h * K2, h11 = h * om;
            double p00 = l00 * i00 + l01 * i10, p01 = l00 * i01 + l01 * i11;
            double p10 = l10 * i00 + l11 * i10, p11 = l10 * i01 + l11 * i11;
            double g00 = l00 * h00 + l01 * h10, g01 = l00 * h01 + l01 * h11;
            double g10 = l10 * h00 + l11 * h10, g11 = l10 * h01 + l11 * h11;
            double w1 = om2b + s->up1[j], w2 = bdd + s->up2[j], x1 = s->y1[j], x2 = s->y2[j];
            double y1 = p00 * x1 + p01 * x2 + g00 * w1 + g01 * w2;
            double y2 = p10 * x1 + p11 * x2 + g10 * w1 + g11 * w2;
            s->y1[j] = y1;
            s->y2[j] = y2;
            s->up1[j] = om2b;
            s->up2[j] = bdd;
            e.b = y1 / (om * om);
            e.bd = y2 / om;
            e.valid = 1;
        }
        if (s->nq[j] == QCAP) { s->q0[j] = (s->q0[j] + 1) % QCAP; s->nq[j]--; }
        s->q[j][(s->q0[j] + s->nq[j]) % QCAP] = e;
        s->nq[j]++;
    }
}

/* Everything in [t_from, g->tb]: edges, triggers, samples in time order; then the estimates available by tb. */
static void samp_run(const Inst *m, Samp *s, const Seg *g, double t_from) {
    double t = t_from;
    for (int guard = 0; guard < 10000000; guard++) {
        double te = seg_cross(g, t, s->next_edge_psi), tt = next_timer(m, s), tp = INFINITY, tn = te;
        int ip = -1, what = 0;
        for (int i = 0; i < s->npend; i++)
            if (s->pend[i].t_s < tp) { tp = s->pend[i].t_s; ip = i; }
        if (tt < tn) { tn = tt; what = 1; }
        if (tp < tn) { tn = tp; what = 2; }
        if (!(tn <= g->tb)) break;
        if (tn > t) t = tn;
        if (what == 0) on_edge(m, s, t);
        else if (what == 1) on_timer(m, s, t);
        else {
            Pend p = s->pend[ip];
            s->pend[ip] = s->pend[--s->npend];
            on_sample(m, s, g, p);
        }
    }
    for (int j = 0; j < NB; j++) {
        while (s->nq[j] > 0 && s->q[j][s->q0[j]].t_avail <= g->tb) {
            s->held[j] = s->q[j][s->q0[j]];
            s->q0[j] = (s->q0[j] + 1) % QCAP;
            s->nq[j]--;
        }
    }
}

/* The outputs of a state: each blade's held estimate, the multiblade coordinates as the host forms them. */
static void samp_outputs(Inst *m, const Samp *s, double psi_now) {
    int ok = 1;
    for (int j = 0; j < NB; j++) {
        m->r[VR_OUT0 + 2 * j] = s->held[j].b;
        m->r[VR_OUT0 + 2 * j + 1] = s->held[j].bd;
        ok = ok && s->held[j].valid;
    }
#if HAS_MBC
    {
        double b0 = 0, b1c = 0, b1s = 0, bd = 0;
        int comp = m->ints[VI_MBC_AZ];
        for (int j = 0; j < NB; j++) {
            double p = (comp ? s->held[j].psi_s : psi_now) + TWO_PI * j / NB, b = s->held[j].b;
            b0 += b; b1c += b * cos(p); b1s += b * sin(p);
            bd += ((j + 1) % 2 == 0 ? 1.0 : -1.0) * b;
        }
        m->r[VR_OUT_B0] = b0 / NB;
        m->r[VR_OUT_B1C] = 2.0 / NB * b1c;
        m->r[VR_OUT_B1S] = 2.0 / NB * b1s;
#if NB % 2 == 0
        m->r[VR_OUT_BD] = bd / NB;
#endif
        (void)bd;
    }
#else
    (void)psi_now;
#endif
    m->ints[VI_STATUS] = ok;
}

/* The newest point's Taylor extrapolation to tb (beta, its rate and acceleration; psi with omega). */
static void extrapolate(const Inst *m, double tb, double *ub, double *db) {
    int a = (m->head + m->n - 1) % m->cap;
    const double *ua = m->hu + (size_t)a * NCH, *da = m->hd + (size_t)a * NCH;
    double dt = tb - m->ht[a];
    memcpy(ub, ua, NCH * sizeof(double));
    memcpy(db, da, NCH * sizeof(double));
    for (int j = 0; j < NB; j++) {
        double b = ua[CH_BETA(j)], bd = ua[CH_BDOT(j)], bdd = ua[CH_BDDOT(j)], b3 = da[CH_BDDOT(j)];
        ub[CH_BETA(j)] = b + bd * dt + 0.5 * bdd * dt * dt + b3 * dt * dt * dt / 6.0;
        ub[CH_BDOT(j)] = bd + bdd * dt + 0.5 * b3 * dt * dt;
        ub[CH_BDDOT(j)] = bdd + b3 * dt;
        db[CH_BETA(j)] = ub[CH_BDOT(j)];
        db[CH_BDOT(j)] = ub[CH_BDDOT(j)];
    }
    ub[CH_PSI] = ua[CH_PSI] + ua[CH_OMEGA] * dt + 0.5 * da[CH_OMEGA] * dt * dt;
    ub[CH_OMEGA] = ua[CH_OMEGA] + da[CH_OMEGA] * dt;
    db[CH_PSI] = ub[CH_OMEGA];
}

static void point_seg(const Inst *m, int i_rel, Seg *g) {
    int a = (m->head + i_rel) % m->cap, b = (a + 1) % m->cap;
    g->ta = m->ht[a]; g->ua = m->hu + (size_t)a * NCH; g->da = m->hd + (size_t)a * NCH;
    g->tb = m->ht[b]; g->ub = m->hu + (size_t)b * NCH; g->db = m->hd + (size_t)b * NCH;
}

/* Commit the state through the newest point (its inputs are final once the master steps past it). */
static void samp_commit(Inst *m) {
    int last = m->n - 1;
    double t_new = m->ht[(m->head + last) % m->cap];
    if (t_new > m->t_committed && m->n >= 2) {
        Seg g;
        point_seg(m, last - 1, &g);
        samp_run(m, &m->s, &g, m->t_committed);
        m->t_committed = t_new;
    }
    hist_trim(m, m->t_committed);
}

/* The outputs at m->t: the committed state carried on a copy through the newest point (if not committed yet)
 * and then, past it, on the newest point's extrapolation. */
static double samp_quiet_s(void) {
    /* no trigger after a point gives an estimate within this long of it: latency less the sample offset */
    double q = INFINITY;
    for (int j = 0; j < NB; j++)
        for (int k = 0; k < SPR; k++) {
            double v = LATENCY_S[j][k] - FRAME_OFFSET_S[k];
            if (v < q) q = v;
        }
    return q;
}

static void samp_eval(Inst *m) {
    int newest = (m->head + m->n - 1) % m->cap;
    if (m->ht[newest] <= m->t_committed && m->t - m->t_committed < m->quiet_s) {
        /* nothing after the committed state can be available by m->t: its queue is the answer */
        Est held[NB];
        for (int j = 0; j < NB; j++) {
            const Samp *s = &m->s;
            held[j] = s->held[j];
            for (int i = 0; i < s->nq[j]; i++) {
                const Est *e = &s->q[j][(s->q0[j] + i) % QCAP];
                if (e->t_avail <= m->t) held[j] = *e; else break;
            }
        }
        double dt = m->t - m->ht[newest];
        double psi_now = m->hu[(size_t)newest * NCH + CH_PSI] + m->hu[(size_t)newest * NCH + CH_OMEGA] * dt
                         + 0.5 * m->hd[(size_t)newest * NCH + CH_OMEGA] * dt * dt;
        memcpy(m->quiet.held, held, sizeof(held));
        samp_outputs(m, &m->quiet, psi_now);
        return;
    }
    Samp c = m->s;
    Seg g;
    double ub[NCH], db[NCH], t_from = m->t_committed;
    int last = m->n - 1;
    double t_new = m->ht[(m->head + last) % m->cap], psi_now;
    if (t_new > m->t_committed && m->n >= 2) {
        point_seg(m, last - 1, &g);
        samp_run(m, &c, &g, t_from);
        t_from = t_new;
    }
    if (m->t > t_new) {
        int a = (m->head + last) % m->cap;
        extrapolate(m, m->t, ub, db);
        g.ta = t_new; g.ua = m->hu + (size_t)a * NCH; g.da = m->hd + (size_t)a * NCH;
        g.tb = m->t; g.ub = ub; g.db = db;
        samp_run(m, &c, &g, t_from);
        psi_now = ub[CH_PSI];
    } else {
        psi_now = m->hu[(size_t)((m->head + last) % m->cap) * NCH + CH_PSI];
    }
    samp_outputs(m, &c, psi_now);
}

/* The clock at the start (warm-started as latency_model.hardware does when clock.start_locked: the rev before
 * the first edge at the start speed), then what happens at the start instant itself. */
static void samp_start(Inst *m) {
    Samp *s = &m->s;
    memset(s, 0, sizeof(*s));
    s->toggle_prev = -1;
    s->fresh = 1;
    s->rng = (unsigned long long)(long long)m->ints[VI_SEED];
    for (int j = 0; j < NB; j++) { s->held[j].valid = 0; s->held[j].b = s->held[j].bd = 0.0; }
    double psi0 = m->u_now[CH_PSI], om0 = m->u_now[CH_OMEGA], f = m->r[VR_P_TIMER_HZ], pulse = m->r[VR_P_PULSE_PSI];
    double n0 = ceil((psi0 - pulse) / TWO_PI - 1e-12);
    s->next_edge_psi = pulse + n0 * TWO_PI;
    s->free_next = m->t0;
    s->busy_until = -INFINITY;
    if (m->ints[VI_START_LOCKED] && om0 > 0) {
        double period = TWO_PI / om0, t_first = m->t0 + (s->next_edge_psi - psi0) / om0;
        if (period <= 60.0 / m->r[VR_P_MIN_RPM]) {
            s->last_edge = t_first - period;
            s->have_edge = 1;
            long long ticks = timer_ticks(period, f);
            if ((double)ticks < max_period_ticks(m)) {
                lock_clock(s, s->last_edge, ticks);
                if (s->locked) {
                    double nk = ceil((m->t0 - s->last_edge) / ((double)s->sub_ticks / f) - 1e-9);
                    s->next_k = (int)(nk < 1 ? 1 : (nk > SPR ? SPR : nk));
                }
            }
        }
    }
    m->t_committed = m->t0;
    Seg g;
    int a = m->head;
    g.ta = g.tb = m->t0;
    g.ua = g.ub = m->hu + (size_t)a * NCH;
    g.da = g.db = m->hd + (size_t)a * NCH;
    if (fabs(s->next_edge_psi - psi0) <= 1e-12 * TWO_PI) {
        /* the pulse at the start instant itself */
        on_edge(m, s, m->t0);
    }
    samp_run(m, s, &g, m->t0);
}
#endif

/* ============================================================================ shared by the FMI 2 and 3 APIs */
static void set_defaults(Inst *m) {
    memcpy(m->r, REAL_START, sizeof(m->r));
    memcpy(m->ints, INT_START, sizeof(m->ints));
    memset(m->der, 0, sizeof(m->der));
    m->have_der = 0;
}

static void free_hist(Inst *m) {
    free(m->ht); free(m->hu); free(m->hd);
    m->ht = m->hu = m->hd = NULL;
    m->cap = m->n = m->head = 0;
}

/* 0: ok; 1: bad parameters; 2: out of memory */
static int exit_init(Inst *m) {
#if !KIND_SAMPLED
    if (!(m->r[VR_P_TAU] >= 0) || !(m->r[VR_P_T] >= 0)) {
        logmsg(m, ST_ERROR, "tau_s and T_s must be >= 0");
        return 1;
    }
#if HAS_MBC
    if (!(m->r[VR_P_TPP_TAU] >= 0)) {
        logmsg(m, ST_ERROR, "tpp_tau_s must be >= 0");
        return 1;
    }
#endif
#else
    if (!(m->r[VR_P_TIMER_HZ] > 0) || !(m->r[VR_P_MIN_RPM] > 0) || !(m->r[VR_P_FALLBACK_HZ] > 0)) {
        logmsg(m, ST_ERROR, "timer_hz, min_rpm and fallback_hz must be > 0");
        return 1;
    }
#endif
    free_hist(m);
    make_channels(m);
    if (!hist_put(m, m->t)) return 2;
    m->initialized = 1;
#if KIND_SAMPLED
    m->quiet_s = samp_quiet_s();
    samp_start(m);
    samp_eval(m);
#else
    for (int c2 = 0; c2 < NOUT_LAG; c2++) m->lag[c2] = m->r[VR_P_K] * m->u_now[LAG_CH[c2]]; /* at rest */
    m->t_lag = m->t;
    eq_outputs(m);
#endif
    m->dirty = 0;
    return 0;
}

static void eval_if_dirty(Inst *m) {
    if (m->dirty && m->initialized) {
#if KIND_SAMPLED
        samp_eval(m);
#else
        eq_outputs(m);
#endif
        m->dirty = 0;
    }
}

/* 0: ok; 1: not settable */
static int set_reals(Inst *m, const unsigned int vr[], size_t n, const double value[]) {
    int inputs = 0;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= VR_OUT0) return 1;
        if (vr[i] >= VR_IN0) inputs = 1;
        else if (m->initialized) return 1; /* parameters are fixed after initialisation */
        m->r[vr[i]] = value[i];
    }
    if (inputs && m->initialized) {
        make_channels(m);
        if (!hist_put(m, m->t)) return 1;
        m->dirty = 1;
    }
    return 0;
}

static int do_step(Inst *m, double t, double h) {
    if (!m->initialized || !(h >= 0)) return 1;
    m->t = t;
#if KIND_SAMPLED
    {
        /* the inputs at t are final now: no point there (the master set none) is its extrapolation */
        int a = (m->head + m->n - 1) % m->cap;
        if (m->ht[a] < t) {
            double ub[NCH], db[NCH];
            extrapolate(m, t, ub, db);
            memcpy(m->u_now, ub, sizeof(ub));
            memcpy(m->d_now, db, sizeof(db));
            if (!hist_put(m, t)) return 1;
        }
        samp_commit(m);
        m->t = t + h;
        samp_eval(m);
    }
#else
    {
        double t_known = m->ht[(m->head + m->n - 1) % m->cap];
        m->t = t + h;
        eq_commit(m, t_known);
        eq_outputs(m);
    }
#endif
    m->dirty = 0;
    return 0;
}

#ifndef FMI3
/* ============================================================================================ FMI 2.0 API */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "error", "co-simulation only");
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "error", "wrong GUID");
        return NULL;
    }
    Inst *m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    m->name = name;
    m->cb = cb;
    set_defaults(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return;
    free_hist(m);
    free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Inst *m = (Inst *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    m->t0 = m->t = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return exit_init((Inst *)c) ? fmi2Error : fmi2OK; }

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Inst *m = (Inst *)c;
    free_hist(m);
    set_defaults(m);
    m->initialized = 0;
    m->t = m->t0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Inst *m = (Inst *)c;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= NREAL) return fmi2Error;
    eval_if_dirty(m);
    for (size_t i = 0; i < n; i++) value[i] = m->r[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Inst *m = (Inst *)c;
    eval_if_dirty(m);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= NINT) return fmi2Error;
        value[i] = m->ints[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    return set_reals((Inst *)c, vr, n, value) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Inst *m = (Inst *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= NINT || vr[i] == VI_STATUS || m->initialized) return fmi2Error;
        m->ints[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Inst *m = (Inst *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < VR_IN0 || vr[i] >= VR_OUT0 || order[i] < 1) return fmi2Error;
        if (order[i] == 1) m->der[vr[i]] = value[i];
    }
    m->have_der = 1;
    if (m->initialized) {
        make_channels(m);
        if (!hist_put(m, m->t)) return fmi2Error;
        m->dirty = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return do_step((Inst *)c, t, h) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k;
    *v = fmi2OK;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    Inst *m = (Inst *)c;
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = m->t;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c;
    if (k != fmi2Terminated) return fmi2Discard;
    *v = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

#else
/* ============================================================================================ FMI 3.0 API
 * Value references are unique over all types in FMI 3: the Float64 ones are 0 .. NREAL-1, the Int32 ones
 * NREAL + (their FMI 2 reference). The functions co-simulation without event mode needs are below; every other
 * function of the standard is in fmi3_stubs.h (written from the headers) and returns fmi3Error. */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean earlyReturn,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)resources; (void)visible; (void)logging; (void)earlyReturn; (void)required; (void)nRequired; (void)update;
    if (!token || strcmp(token, MODEL_GUID) != 0 || eventMode) {
        if (log) log(env, fmi3Error, "logError", eventMode ? "no event mode" : "wrong instantiation token");
        return NULL;
    }
    Inst *m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    m->name = name;
    m->env = env;
    m->log = log;
    set_defaults(m);
    return m;
}

void fmi3FreeInstance(fmi3Instance c) {
    Inst *m = (Inst *)c;
    if (!m) return;
    free_hist(m);
    free(m);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop) {
    Inst *m = (Inst *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    m->t0 = m->t = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return exit_init((Inst *)c) ? fmi3Error : fmi3OK; }

fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance c) {
    Inst *m = (Inst *)c;
    free_hist(m);
    set_defaults(m);
    m->initialized = 0;
    m->t = m->t0;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst *m = (Inst *)c;
    if (nv < n) return fmi3Error;
    for (size_t i = 0; i < n; i++)
        if (vr[i] >= NREAL && vr[i] != NREAL + NINT) return fmi3Error; /* NREAL + NINT: the time */
    eval_if_dirty(m);
    for (size_t i = 0; i < n; i++) v[i] = vr[i] == NREAL + NINT ? m->t : m->r[vr[i]];
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) {
    if (nv < n) return fmi3Error;
    return set_reals((Inst *)c, vr, n, v) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    Inst *m = (Inst *)c;
    if (nv < n) return fmi3Error;
    eval_if_dirty(m);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < NREAL || vr[i] >= NREAL + NINT) return fmi3Error;
        v[i] = m->ints[vr[i] - NREAL];
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    Inst *m = (Inst *)c;
    if (nv < n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < NREAL || vr[i] >= NREAL + NINT || vr[i] - NREAL == VI_STATUS || m->initialized) return fmi3Error;
        m->ints[vr[i] - NREAL] = v[i];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Inst *m = (Inst *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    int bad = do_step(m, t, h);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = m->t;
    return bad ? fmi3Error : fmi3OK;
}

#include "fmi3_stubs.h"
#endif
