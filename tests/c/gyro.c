/* A noise-free gyro block in C99 for tests/ffi.rs: the body rate plus a
 * constant drift (gyro.initial_drift_deg_h), as the Rust model computes
 * them when gyro.arw_rad_sqrt_s and gyro.drift_rw_rad_s15 are 0; the true
 * drift on gyro_truth. */
#include "atitude.h"

typedef struct gyro {
    double drift_rps[3];
} gyro;

static int init(void *user, const atitude_ctx *ctx) {
    gyro *g = (gyro *)user;
    double deg_h[3];
    const double deg_per_h = 3.14159265358979323846 / 180.0 / 3600.0;
    int i;
    if (atitude_param_f64_array(ctx, "gyro.initial_drift_deg_h", deg_h, 3) != ATITUDE_OK) {
        atitude_log(0, "C gyro: needs gyro.initial_drift_deg_h");
        return 1;
    }
    for (i = 0; i < 3; i++) g->drift_rps[i] = deg_h[i] * deg_per_h;
    atitude_log(2, "C gyro: noise-free, tests/c/gyro.c");
    return 0;
}

static int step(void *user, const atitude_truth *t, atitude_gyro *out, atitude_gyro_truth *truth) {
    const gyro *g = (const gyro *)user;
    int i;
    for (i = 0; i < 3; i++) {
        out->rate_b_rps[i] = t->omega_bi_b_rps[i] + g->drift_rps[i];
        truth->drift_b_rps[i] = g->drift_rps[i];
    }
    return 0;
}

int main(int argc, char **argv) {
    static gyro g;
    return atitude_gyro_main(argc, argv, init, step, &g);
}
