/* A noise-free Sun sensor in C99 for tests/ffi.rs: at the sensor's instants
 * (sun.rate_hz) the yaw of B relative to O and the Sun vector in B, invalid
 * (zeros) in eclipse, as the Rust model computes them when sun.noise_deg is
 * 0; an empty step marker between. */
#include <math.h>

#include "atitude.h"
#include "instants.h"

typedef struct sun {
    uint64_t period_ns, next_ns;
} sun;

static int init(void *user, const atitude_ctx *ctx) {
    sun *s = (sun *)user;
    double hz = 0.0;
    if (atitude_param_f64(ctx, "sun.rate_hz", &hz) != ATITUDE_OK) return 1;
    s->period_ns = (uint64_t)llround(1e9 / hz);
    s->next_ns = 0;
    atitude_log(2, "C sun: noise-free, tests/c/sun.c");
    return 0;
}

static int step(void *user, const atitude_truth *t, atitude_sun *out) {
    sun *s = (sun *)user;
    int i;
    if (!is_instant(&s->next_ns, s->period_ns, t->header.t_sim_ns)) return 0;
    out->valid = !t->in_eclipse;
    if (out->valid) {
        /* the Rust model adds a zero noise sample */
        out->yaw_rad = t->angles_bo_rad[2] + 0.0;
        for (i = 0; i < 3; i++) out->sun_b[i] = t->sun_b[i];
    }
    return 1;
}

int main(int argc, char **argv) {
    static sun s;
    return atitude_sun_main(argc, argv, init, step, &s);
}
