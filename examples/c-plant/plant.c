/* atitude-c-plant: the truth dynamics of atitude in C99, on the C role
 * toolkit (atitude.h, docs/c-api.md): a rigid body with three reaction
 * wheels on its axes, gravity gradient, environmental torques, a circular
 * orbit, the Sun and the eclipse (docs/components/plant.md, method.md §6):
 *
 *   I w' = N_e + N_gg + u - w x (I w + h),   h' = -u,
 *   q_bi' = -1/2 (0, w) (x) q_bi,
 *
 * integrated by RK4 at the base step (sub-stepped as the scenario says),
 * the quaternion renormalised after each sub-step. It is a transcription of
 * crates/model/src/plant.rs, not a wrapper around it: the numbers and the
 * initial state come from atitude_plant_params_get, and every expression is
 * the same IEEE operations in the same order as the Rust plant's, so in
 * lockstep the run is the Rust plant's bit for bit (built with
 * -ffp-contract=off and no fast-math). Declared in a scenario as
 *
 *   [roles.plant]
 *   exec = "../target/c-plant/atitude-c-plant"
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "atitude.h"

typedef struct {
    double v[3];
} vec3;

/* the state of one RK4 stage */
typedef struct {
    double q[4];
    vec3 w;
    vec3 h;
} state;

typedef struct {
    atitude_plant_params p;
    double q_bi[4];
    vec3 omega;
    vec3 h;
    vec3 applied;
    double s_now, c_now; /* sin, cos of w0 t at the current step */
} plant;

static vec3 v3(double x, double y, double z) {
    vec3 r = {{x, y, z}};
    return r;
}

static vec3 add(vec3 a, vec3 b) { return v3(a.v[0] + b.v[0], a.v[1] + b.v[1], a.v[2] + b.v[2]); }
static vec3 sub(vec3 a, vec3 b) { return v3(a.v[0] - b.v[0], a.v[1] - b.v[1], a.v[2] - b.v[2]); }
static vec3 scale(vec3 a, double k) { return v3(a.v[0] * k, a.v[1] * k, a.v[2] * k); }

static vec3 cross(vec3 a, vec3 b) {
    return v3(a.v[1] * b.v[2] - a.v[2] * b.v[1], a.v[2] * b.v[0] - a.v[0] * b.v[2],
              a.v[0] * b.v[1] - a.v[1] * b.v[0]);
}

/* M v for a row-major 3x3 M, each row summed left to right */
static vec3 mv(const double m[9], vec3 x) {
    return v3(m[0] * x.v[0] + m[1] * x.v[1] + m[2] * x.v[2],
              m[3] * x.v[0] + m[4] * x.v[1] + m[5] * x.v[2],
              m[6] * x.v[0] + m[7] * x.v[1] + m[8] * x.v[2]);
}

static double ns_to_s(uint64_t t_ns) { return (double)t_ns * 1e-9; }

/* the environmental torque (without gravity gradient) for sin, cos of w0 t */
static vec3 env_torque(const plant *pl, double s, double c) {
    double a = pl->p.dist_amp_nm;
    const double *k = pl->p.dist_const_b_nm;
    return v3(k[0] + a * s, k[1] + a * 2.0 * s * c, k[2] + a * c);
}

/* the zenith in B: R_BI (sin, 0, cos) */
static vec3 zenith_b(const double q[4], double s, double c) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    vec3 col0 = v3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y));
    vec3 col2 = v3(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y));
    return add(scale(col0, s), scale(col2, c));
}

static state deriv(const plant *pl, const state *st, vec3 u, vec3 env, double s, double c) {
    vec3 torque = add(env, u);
    if (pl->p.gravity_gradient) {
        vec3 n = zenith_b(st->q, s, c);
        torque = add(torque, scale(cross(n, mv(pl->p.inertia_kgm2, n)), pl->p.gg_gain_rps2));
    }
    vec3 hb = add(mv(pl->p.inertia_kgm2, st->w), st->h);
    state d;
    d.w = mv(pl->p.inertia_inv_per_kgm2, sub(torque, cross(st->w, hb)));
    const double *w = st->w.v, *q = st->q;
    d.q[0] = -0.5 * (-(w[0] * q[1]) - w[1] * q[2] - w[2] * q[3]);
    d.q[1] = -0.5 * (w[0] * q[0] + w[1] * q[3] - w[2] * q[2]);
    d.q[2] = -0.5 * (-(w[0] * q[3]) + w[1] * q[0] + w[2] * q[1]);
    d.q[3] = -0.5 * (w[0] * q[2] - w[1] * q[1] + w[2] * q[0]);
    d.h = v3(-u.v[0], -u.v[1], -u.v[2]);
    return d;
}

static state axpy(const state *st, const state *d, double a) {
    state r;
    for (int i = 0; i < 4; i++) r.q[i] = st->q[i] + a * d->q[i];
    r.w = add(st->w, scale(d->w, a));
    r.h = add(st->h, scale(d->h, a));
    return r;
}

static void normalize(double q[4]) {
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double s = q[0] < 0.0 ? -1.0 / n : 1.0 / n;
    for (int i = 0; i < 4; i++) q[i] *= s;
}

/* the actuator limits: clamp to +-max torque, zero an axis whose wheel is
 * at its momentum limit when the command would increase |h|, zero a
 * command that is not a finite number */
static vec3 limit(const plant *pl, const double cmd[3]) {
    vec3 out = v3(0.0, 0.0, 0.0);
    double t = pl->p.max_torque_nm;
    for (int i = 0; i < 3; i++) {
        double u = cmd[i];
        if (!isfinite(u)) continue;
        double v = u < -t ? -t : (u > t ? t : u);
        if (fabs(pl->h.v[i]) >= pl->p.max_momentum_nms && pl->h.v[i] * v < 0.0) v = 0.0;
        out.v[i] = v;
    }
    return out;
}

/* one base step from step k to k + 1 holding cmd */
static void integrate(plant *pl, uint64_t k, const double cmd[3]) {
    vec3 u = limit(pl, cmd);
    uint64_t n = pl->p.substeps;
    uint64_t t0_ns = k * pl->p.step_ns;
    uint64_t sub_ns = pl->p.step_ns / n;
    double h = ns_to_s(sub_ns);
    state st;
    memcpy(st.q, pl->q_bi, sizeof st.q);
    st.w = pl->omega;
    st.h = pl->h;
    double s0 = pl->s_now, c0 = pl->c_now;
    for (uint64_t j = 0; j < n; j++) {
        double tb = ns_to_s(t0_ns + (j + 1) * sub_ns);
        double s1 = sin(pl->p.w0_rps * tb), c1 = cos(pl->p.w0_rps * tb);
        /* the mid-step angle bisects the two ends */
        double ms = s0 + s1, mc = c0 + c1;
        double inv = 1.0 / sqrt(ms * ms + mc * mc);
        double sm = ms * inv, cm = mc * inv;
        vec3 e0 = env_torque(pl, s0, c0), em = env_torque(pl, sm, cm), e1 = env_torque(pl, s1, c1);
        state k1 = deriv(pl, &st, u, e0, s0, c0);
        state a1 = axpy(&st, &k1, 0.5 * h);
        state k2 = deriv(pl, &a1, u, em, sm, cm);
        state a2 = axpy(&st, &k2, 0.5 * h);
        state k3 = deriv(pl, &a2, u, em, sm, cm);
        state a3 = axpy(&st, &k3, h);
        state k4 = deriv(pl, &a3, u, e1, s1, c1);
        double h6 = h / 6.0;
        for (int i = 0; i < 4; i++)
            st.q[i] += h6 * (k1.q[i] + 2.0 * k2.q[i] + 2.0 * k3.q[i] + k4.q[i]);
        for (int i = 0; i < 3; i++)
            st.w.v[i] += (k1.w.v[i] + 2.0 * k2.w.v[i] + 2.0 * k3.w.v[i] + k4.w.v[i]) * h6;
        st.h = sub(st.h, scale(u, h));
        normalize(st.q);
        s0 = s1;
        c0 = c1;
    }
    pl->s_now = s0;
    pl->c_now = c0;
    memcpy(pl->q_bi, st.q, sizeof st.q);
    pl->omega = st.w;
    pl->h = st.h;
    pl->applied = u;
}

/* the truth of the current step */
static void truth(const plant *pl, atitude_truth *t) {
    double s = pl->s_now, c = pl->c_now;
    double w = pl->q_bi[0], x = pl->q_bi[1], y = pl->q_bi[2], z = pl->q_bi[3];
    /* R_BI by columns */
    vec3 b0 = v3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y));
    vec3 b1 = v3(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x));
    vec3 b2 = v3(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y));
    vec3 o0 = sub(scale(b0, c), scale(b2, s));
    vec3 zen_b = add(scale(b0, s), scale(b2, c));
    vec3 dist = env_torque(pl, s, c);
    if (pl->p.gravity_gradient)
        dist = add(dist, scale(cross(zen_b, mv(pl->p.inertia_kgm2, zen_b)), pl->p.gg_gain_rps2));
    vec3 omega_bo = sub(pl->omega, scale(b1, pl->p.w0_rps));
    const double *sun_i = pl->p.sun_i;
    vec3 sun_b = add(scale(b0, sun_i[0]), scale(b2, sun_i[2]));
    double cos_sun = s * sun_i[0] + 0.0 * sun_i[1] + c * sun_i[2];
    int eclipse = pl->p.eclipse && cos_sun < 0.0 &&
                  sqrt(1.0 - cos_sun * cos_sun) < pl->p.shadow_sin;
    memcpy(t->q_bi, pl->q_bi, sizeof t->q_bi);
    memcpy(t->omega_bi_b_rps, pl->omega.v, sizeof t->omega_bi_b_rps);
    memcpy(t->omega_bo_b_rps, omega_bo.v, sizeof t->omega_bo_b_rps);
    /* the antisymmetric part of R_BO */
    t->angles_bo_rad[0] = 0.5 * (zen_b.v[1] - b1.v[2]);
    t->angles_bo_rad[1] = 0.5 * (o0.v[2] - zen_b.v[0]);
    t->angles_bo_rad[2] = 0.5 * (b1.v[0] - o0.v[1]);
    memcpy(t->h_wheel_b_nms, pl->h.v, sizeof t->h_wheel_b_nms);
    memcpy(t->sun_b, sun_b.v, sizeof t->sun_b);
    memcpy(t->torque_dist_b_nm, dist.v, sizeof t->torque_dist_b_nm);
    memcpy(t->torque_applied_b_nm, pl->applied.v, sizeof t->torque_applied_b_nm);
    t->in_eclipse = eclipse ? 1u : 0u;
}

static int init(void *user, const atitude_ctx *ctx) {
    plant *pl = user;
    if (atitude_plant_params_get(ctx, &pl->p) != ATITUDE_OK) return 1;
    if (pl->p.substeps == 0) {
        atitude_log(0, "plant: substeps is 0");
        return 1;
    }
    memcpy(pl->q_bi, pl->p.q_bi, sizeof pl->q_bi);
    memcpy(pl->omega.v, pl->p.omega_bi_b_rps, sizeof pl->omega.v);
    memcpy(pl->h.v, pl->p.h_wheel_b_nms, sizeof pl->h.v);
    pl->applied = v3(0.0, 0.0, 0.0);
    pl->s_now = 0.0;
    pl->c_now = 1.0;
    atitude_log(2, "C plant: the truth dynamics of examples/c-plant (RK4, C99)");
    return 0;
}

static int step(void *user, uint64_t k, const double torque_b_nm[3], atitude_truth *t) {
    plant *pl = user;
    if (k > 0) integrate(pl, k - 1, torque_b_nm);
    truth(pl, t);
    return 0;
}

int main(int argc, char **argv) {
    static plant pl;
    return atitude_plant_main(argc, argv, init, step, &pl);
}
