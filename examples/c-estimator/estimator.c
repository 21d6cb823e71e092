/* atitude-c-estimator: the paper's 6-state kinematic Kalman filter in C99
 * (docs/components/estimator.md, method.md §4 and §7), on the C role
 * toolkit (atitude.h, docs/c-api.md). Not a wrapper around the Rust filter:
 * it is written from the equations, with the same IEEE operations in the
 * same order as crates/model (kf.rs, discrete.rs, estimator.rs), so that a
 * lockstep run gives the Rust estimator's trajectory bit for bit. Build with
 * -ffp-contract=off and no fast-math (CMakeLists.txt does).
 *
 * State x = [roll, pitch, yaw, bx, by, bz] (rad, rad/s). Propagation with
 * the gyro rate held over the step, x- = Phi6 x + [Gamma; 0](w - D),
 * P- = Phi6 P Phi6' + Qd; update with H = [I3 0] on the observed angles,
 * Joseph form. What the Rust estimator adds beyond the paper and this file
 * does not (the integrity monitor: the windowed NIS and mean tests and the
 * step test) never acts in a nominal run; see README.md. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "atitude.h"

/* ---- the discrete matrices (discrete.rs) ---- */

static double sinc(double y) { return y == 0.0 ? 1.0 : sin(y) / y; }

static double one_minus_cos_over_x2(double x) {
    double s = sinc(0.5 * x);
    return 0.5 * s * s;
}

static double x_minus_sin_over_x3(double x) {
    if (fabs(x) < 0.1) {
        double x2 = x * x;
        return 1.0 / 6.0 +
               x2 * (-1.0 / 120.0 +
                     x2 * (1.0 / 5040.0 + x2 * (-1.0 / 362880.0 + x2 / 39916800.0)));
    }
    return (x - sin(x)) / (x * x * x);
}

/* ---- small dense matrices, products summed in index order from the first
 * term (as nalgebra's gemm does: y = a0*b0, then y = ak*bk + y) ---- */

static void matmul(const double *a, const double *b, double *out, int n, int m, int p) {
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < p; j++) {
            double acc = a[i * m] * b[j];
            for (k = 1; k < m; k++) acc = a[i * m + k] * b[k * p + j] + acc;
            out[i * p + j] = acc;
        }
    }
}

static void transpose(const double *a, double *out, int n, int m) {
    int i, j;
    for (i = 0; i < n; i++)
        for (j = 0; j < m; j++) out[j * n + i] = a[i * m + j];
}

/* ---- the filter (kf.rs) ---- */

typedef struct kf {
    double x[6];
    double p[6][6];
    double phi[3][3];
    double gamma[3][3];
    double qd[6][6];
    double d[3];
    double r_diag[3];
} kf;

typedef struct update {
    double innovation_rad[3];
    double innovation_var_rad2[3];
    double nis;
    uint32_t n_obs;
} update;

static void kf_new(kf *f, const atitude_estimator_params *q) {
    double dt = q->dt_s, w0 = q->w0_rps;
    double x = w0 * dt;
    double s = sin(x), c = cos(x);
    double s_w = dt * sinc(x);
    double omc = one_minus_cos_over_x2(x);
    double omc_w = dt * x * omc;
    double omc_w2 = dt * dt * omc;
    double xms_w2 = dt * dt * x * x_minus_sin_over_x3(x);
    double lambda[3][3] = {{0}};
    double v2, u2, m_xz, m_y;
    int i, j;
    memset(f, 0, sizeof *f);
    f->phi[0][0] = c;
    f->phi[0][2] = -s;
    f->phi[1][1] = 1.0;
    f->phi[2][0] = s;
    f->phi[2][2] = c;
    f->gamma[0][0] = s_w;
    f->gamma[0][2] = -omc_w;
    f->gamma[1][1] = dt;
    f->gamma[2][0] = omc_w;
    f->gamma[2][2] = s_w;
    lambda[0][0] = omc_w2;
    lambda[0][2] = -xms_w2;
    lambda[1][1] = 0.5 * dt * dt;
    lambda[2][0] = xms_w2;
    lambda[2][2] = omc_w2;
    /* the exact Qd of Q = diag(sv^2 I3, su^2 I3) */
    v2 = q->arw_rad_sqrt_s * q->arw_rad_sqrt_s;
    u2 = q->drift_rw_rad_s15 * q->drift_rw_rad_s15;
    m_xz = 2.0 * dt * dt * dt * x_minus_sin_over_x3(x);
    m_y = dt * dt * dt / 3.0;
    f->qd[0][0] = v2 * dt + u2 * m_xz;
    f->qd[1][1] = v2 * dt + u2 * m_y;
    f->qd[2][2] = v2 * dt + u2 * m_xz;
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            f->qd[i][3 + j] = -u2 * lambda[i][j];
            f->qd[3 + j][i] = -u2 * lambda[i][j];
        }
        f->qd[3 + i][3 + i] = u2 * dt;
    }
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) f->qd[i][j] = f->qd[i][j] * q->q_scale;
    f->d[1] = w0;
    for (i = 0; i < 3; i++) f->r_diag[i] = q->r_rad2[i];
    for (i = 0; i < 6; i++) f->p[i][i] = 1.0;
}

static void kf_init(kf *f, const double angles[3], const double p0[6]) {
    int i, j;
    for (i = 0; i < 3; i++) {
        f->x[i] = angles[i];
        f->x[3 + i] = 0.0;
    }
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) f->p[i][j] = i == j ? p0[i] : 0.0;
}

static void kf_propagate(kf *f, const double w[3]) {
    double a1[3], u[3], pa[3], gu[3];
    double p11[3][3], p12[3][3], p21[3][3], p22[3][3], t1[3][3], t2[3][3], n11[3][3];
    double fp = f->phi[0][0], fq = f->phi[2][0], fd = f->phi[1][1];
    double gp = f->gamma[0][0], gq = f->gamma[2][0], gd = f->gamma[1][1];
    int i, j;
    for (i = 0; i < 3; i++) u[i] = w[i] - f->x[3 + i] - f->d[i];
    matmul(&f->phi[0][0], f->x, pa, 3, 3, 1);
    matmul(&f->gamma[0][0], u, gu, 3, 3, 1);
    for (i = 0; i < 3; i++) a1[i] = pa[i] + gu[i];
    for (i = 0; i < 3; i++) f->x[i] = a1[i];
    /* P- = Phi6 P Phi6' + Qd by blocks: T1 = Phi P11 - Gamma P21,
     * T2 = Phi P12 - Gamma P22, P11' = T1 Phi' - T2 Gamma', P12' = T2 */
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            p11[i][j] = f->p[i][j];
            p12[i][j] = f->p[i][3 + j];
            p21[i][j] = f->p[3 + i][j];
            p22[i][j] = f->p[3 + i][3 + j];
        }
    }
    for (j = 0; j < 3; j++) {
        t1[0][j] = fp * p11[0][j] - fq * p11[2][j] - (gp * p21[0][j] - gq * p21[2][j]);
        t1[1][j] = fd * p11[1][j] - gd * p21[1][j];
        t1[2][j] = fq * p11[0][j] + fp * p11[2][j] - (gq * p21[0][j] + gp * p21[2][j]);
        t2[0][j] = fp * p12[0][j] - fq * p12[2][j] - (gp * p22[0][j] - gq * p22[2][j]);
        t2[1][j] = fd * p12[1][j] - gd * p22[1][j];
        t2[2][j] = fq * p12[0][j] + fp * p12[2][j] - (gq * p22[0][j] + gp * p22[2][j]);
    }
    for (i = 0; i < 3; i++) {
        const double *x = t1[i], *y = t2[i];
        n11[i][0] = fp * x[0] - fq * x[2] - (gp * y[0] - gq * y[2]);
        n11[i][1] = fd * x[1] - gd * y[1];
        n11[i][2] = fq * x[0] + fp * x[2] - (gq * y[0] + gp * y[2]);
    }
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            f->p[i][j] = 0.5 * (n11[i][j] + n11[j][i]);
            f->p[i][3 + j] = t2[i][j];
            f->p[3 + j][i] = t2[i][j];
        }
    }
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) f->p[i][j] = f->p[i][j] + f->qd[i][j];
}

static double kf_innovation_test(const kf *f, int i, double y) {
    double nu = y - f->x[i];
    return nu * nu / (f->p[i][i] + f->r_diag[i]);
}

static void kf_inflate(kf *f, int i, double y) {
    double nu = y - f->x[i];
    f->p[i][i] = f->p[i][i] + nu * nu;
}

/* 3x3 inverse by cofactors, in nalgebra's order of operations; 0 if singular */
static int inverse3(double m[3][3], double out[3][3]) {
    double m11 = m[0][0], m12 = m[0][1], m13 = m[0][2];
    double m21 = m[1][0], m22 = m[1][1], m23 = m[1][2];
    double m31 = m[2][0], m32 = m[2][1], m33 = m[2][2];
    double minor_m12_m23 = m22 * m33 - m32 * m23;
    double minor_m11_m23 = m21 * m33 - m31 * m23;
    double minor_m11_m22 = m21 * m32 - m31 * m22;
    double det = m11 * minor_m12_m23 - m12 * minor_m11_m23 + m13 * minor_m11_m22;
    if (det == 0.0) return 0;
    out[0][0] = minor_m12_m23 / det;
    out[0][1] = (m13 * m32 - m33 * m12) / det;
    out[0][2] = (m12 * m23 - m22 * m13) / det;
    out[1][0] = -minor_m11_m23 / det;
    out[1][1] = (m11 * m33 - m31 * m13) / det;
    out[1][2] = (m13 * m21 - m23 * m11) / det;
    out[2][0] = minor_m11_m22 / det;
    out[2][1] = (m12 * m31 - m32 * m11) / det;
    out[2][2] = (m11 * m22 - m21 * m12) / det;
    return 1;
}

static update kf_update(kf *f, const double y[3], const int observed[3]) {
    update out;
    double h[3][6] = {{0}}, ht[6][3], r[3][3] = {{0}}, nu[3] = {0};
    double pht[6][3], hpht[3][3], s[3][3], s_inv[3][3], k[6][3], knu[6];
    double kh[6][6], ikh[6][6], ikh_t[6][6], a[6][6], b[6][6], kr[6][3], kt[3][6], krk[6][6];
    double p[6][6], nut_s[3], nis;
    int i, j;
    memset(&out, 0, sizeof out);
    for (i = 0; i < 3; i++) r[i][i] = 1.0;
    for (i = 0; i < 3; i++) {
        if (observed[i]) {
            h[i][i] = 1.0;
            r[i][i] = f->r_diag[i];
            nu[i] = y[i] - f->x[i];
            out.n_obs += 1;
        }
    }
    if (out.n_obs == 0) return out;
    transpose(&h[0][0], &ht[0][0], 3, 6);
    matmul(&f->p[0][0], &ht[0][0], &pht[0][0], 6, 6, 3);
    matmul(&h[0][0], &pht[0][0], &hpht[0][0], 3, 6, 3);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) s[i][j] = hpht[i][j] + r[i][j];
    if (!inverse3(s, s_inv)) {
        memset(&out, 0, sizeof out);
        return out;
    }
    matmul(&pht[0][0], &s_inv[0][0], &k[0][0], 6, 3, 3);
    matmul(&k[0][0], nu, knu, 6, 3, 1);
    for (i = 0; i < 6; i++) f->x[i] = f->x[i] + knu[i];
    matmul(&k[0][0], &h[0][0], &kh[0][0], 6, 3, 6);
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) ikh[i][j] = (i == j ? 1.0 : 0.0) - kh[i][j];
    transpose(&ikh[0][0], &ikh_t[0][0], 6, 6);
    matmul(&ikh[0][0], &f->p[0][0], &a[0][0], 6, 6, 6);
    matmul(&a[0][0], &ikh_t[0][0], &b[0][0], 6, 6, 6);
    matmul(&k[0][0], &r[0][0], &kr[0][0], 6, 3, 3);
    transpose(&k[0][0], &kt[0][0], 6, 3);
    matmul(&kr[0][0], &kt[0][0], &krk[0][0], 6, 3, 6);
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) p[i][j] = b[i][j] + krk[i][j];
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++) f->p[i][j] = (p[i][j] + p[j][i]) * 0.5;
    matmul(nu, &s_inv[0][0], nut_s, 1, 3, 3);
    matmul(nut_s, nu, &nis, 1, 3, 1);
    out.nis = nis;
    for (i = 0; i < 3; i++) {
        if (observed[i]) {
            out.innovation_rad[i] = nu[i];
            out.innovation_var_rad2[i] = s[i][i];
        }
    }
    return out;
}

/* ---- the estimator: timing, gating, status (estimator.rs) ---- */

typedef struct estimator {
    atitude_estimator_params q;
    kf f;
    int initialised;
    int have_last_gyro;
    double last_gyro[3];
    int have_last_k;
    uint64_t last_k;
    uint64_t last_horizon_ns, last_sun_ns;
    int heard[2];
    uint64_t heard_ns[2];
    int back[2];
    uint32_t gated_in_row[3];
} estimator;

static int angle_ok(const estimator *e, double a) { return isfinite(a) && fabs(a) <= e->q.max_angle_rad; }

static uint64_t since(uint64_t t, uint64_t t0) { return t > t0 ? t - t0 : 0; }

static int init(void *user, const atitude_ctx *ctx) {
    estimator *e = (estimator *)user;
    memset(e, 0, sizeof *e);
    if (atitude_estimator_params_get(ctx, &e->q) != ATITUDE_OK) return 1;
    kf_new(&e->f, &e->q);
    {
        double window = 0.0, step_window = 0.0;
        if ((atitude_param_f64(ctx, "estimator.integrity_window", &window) == ATITUDE_OK && window > 0.0) ||
            (atitude_param_f64(ctx, "estimator.integrity_step_window", &step_window) == ATITUDE_OK &&
             step_window > 0.0))
            atitude_log(1, "C estimator: no integrity monitor (estimator.integrity_* are ignored; README.md)");
    }
    atitude_log(2, "C estimator: the 6-state kinematic filter of examples/c-estimator");
    return 0;
}

static int step(void *user, const atitude_gyro *g, const atitude_horizon *horizon,
                const atitude_sun *sun, atitude_estimate *out) {
    estimator *e = (estimator *)user;
    uint32_t st = 0;
    double rate[3];
    uint64_t k = g->header.step, t = g->header.t_sim_ns, missed = 0, j;
    int gyro_ok = 1, i;
    const atitude_horizon *h;
    const atitude_sun *s;
    update upd;
    memset(&upd, 0, sizeof upd);
    for (i = 0; i < 3; i++)
        gyro_ok &= isfinite(g->rate_b_rps[i]) && fabs(g->rate_b_rps[i]) <= e->q.max_rate_rps;
    if (gyro_ok) {
        memcpy(rate, g->rate_b_rps, sizeof rate);
    } else {
        st |= ATITUDE_STATUS_GYRO_REJECTED;
        for (i = 0; i < 3; i++) rate[i] = e->have_last_gyro ? e->last_gyro[i] : 0.0;
    }
    /* base steps whose gyro sample never came: coast, or start again */
    if (e->have_last_k && k > e->last_k) missed = k - e->last_k - 1;
    e->have_last_k = 1;
    e->last_k = k;
    if (missed > e->q.max_coast_steps && e->initialised) e->initialised = 0;
    if (e->initialised && e->have_last_gyro) {
        double w[3];
        if (missed > 0) {
            st |= ATITUDE_STATUS_GYRO_MISSING;
            for (j = 0; j < missed; j++) kf_propagate(&e->f, e->last_gyro);
        }
        memcpy(w, e->last_gyro, sizeof w);
        if (e->q.trapezoidal)
            for (i = 0; i < 3; i++) w[i] = (w[i] + rate[i]) * 0.5;
        kf_propagate(&e->f, w);
    }
    for (i = 0; i < 2; i++) {
        if ((i == 0 && horizon) || (i == 1 && sun)) {
            if (e->heard[i]) e->back[i] |= since(t, e->heard_ns[i]) > e->q.stale_after_ns;
            e->heard[i] = 1;
            e->heard_ns[i] = t;
        }
    }
    h = horizon && horizon->valid ? horizon : NULL;
    if (h && !(angle_ok(e, h->roll_rad) && angle_ok(e, h->pitch_rad))) {
        st |= ATITUDE_STATUS_HORIZON_REJECTED;
        h = NULL;
    }
    s = sun && sun->valid ? sun : NULL;
    if (s && !angle_ok(e, s->yaw_rad)) {
        st |= ATITUDE_STATUS_SUN_REJECTED;
        s = NULL;
    }
    if (!e->initialised) {
        if (h) {
            double a[3];
            a[0] = h->roll_rad;
            a[1] = h->pitch_rad;
            a[2] = s ? s->yaw_rad : 0.0;
            kf_init(&e->f, a, e->q.p0_diag);
            e->initialised = 1;
            e->back[0] = e->back[1] = 0;
            e->last_horizon_ns = e->last_sun_ns = t;
            st |= ATITUDE_STATUS_HORIZON_USED;
            if (s) st |= ATITUDE_STATUS_SUN_USED;
        }
    } else if (h || s) {
        double y[3];
        int use[3], used[2];
        y[0] = h ? h->roll_rad : 0.0;
        y[1] = h ? h->pitch_rad : 0.0;
        y[2] = s ? s->yaw_rad : 0.0;
        use[0] = use[1] = h != NULL;
        use[2] = s != NULL;
        /* outlier gate, per observed angle, on nu^2/S */
        if (e->q.nis_gate > 0.0) {
            for (i = 0; i < 3; i++) {
                if (!use[i]) continue;
                if (kf_innovation_test(&e->f, i, y[i]) <= e->q.nis_gate) {
                    e->gated_in_row[i] = 0;
                } else if (e->gated_in_row[i] + 1 >= e->q.reacquire_after) {
                    kf_inflate(&e->f, i, y[i]);
                    e->gated_in_row[i] = 0;
                } else {
                    e->gated_in_row[i] += 1;
                    use[i] = 0;
                    st |= i < 2 ? ATITUDE_STATUS_HORIZON_REJECTED : ATITUDE_STATUS_SUN_REJECTED;
                }
            }
        }
        upd = kf_update(&e->f, y, use);
        if (use[0] || use[1]) {
            st |= ATITUDE_STATUS_HORIZON_USED;
            e->last_horizon_ns = t;
        }
        if (use[2]) {
            st |= ATITUDE_STATUS_SUN_USED;
            e->last_sun_ns = t;
        }
        used[0] = use[0] || use[1];
        used[1] = use[2];
        for (i = 0; i < 2; i++) {
            if (used[i] && e->back[i]) st |= ATITUDE_STATUS_REACQUIRED;
            if (used[i]) e->back[i] = 0;
        }
    }
    if (e->initialised) {
        if (since(t, e->last_horizon_ns) > e->q.stale_after_ns) st |= ATITUDE_STATUS_HORIZON_STALE;
        if (since(t, e->last_sun_ns) > e->q.stale_after_ns) st |= ATITUDE_STATUS_SUN_STALE;
        st |= ATITUDE_STATUS_INITIALISED;
    }
    memcpy(e->last_gyro, rate, sizeof rate);
    e->have_last_gyro = 1;
    for (i = 0; i < 3; i++) {
        out->angles_rad[i] = e->f.x[i];
        out->drift_b_rps[i] = e->f.x[3 + i];
        out->rate_cal_b_rps[i] = rate[i] - e->f.x[3 + i];
        out->innovation_rad[i] = upd.innovation_rad[i];
    }
    for (i = 0; i < 36; i++) out->p_row_major[i] = e->f.p[i / 6][i % 6];
    out->nis = upd.nis;
    out->n_obs = upd.n_obs;
    out->status = st;
    return 0;
}

int main(int argc, char **argv) {
    static estimator e;
    return atitude_estimator_main(argc, argv, init, step, &e);
}
