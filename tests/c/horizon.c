/* A noise-free horizon sensor in C99 for tests/ffi.rs: at the sensor's
 * instants (horizon.rate_hz) roll and pitch of B relative to O plus
 * horizon.bias_deg, as the Rust model computes them when horizon.noise_deg
 * is 0; an empty step marker between. */
#include <math.h>

#include "atitude.h"
#include "instants.h"

typedef struct horizon {
    uint64_t period_ns, next_ns;
    double bias_rad[2];
} horizon;

static int init(void *user, const atitude_ctx *ctx) {
    horizon *h = (horizon *)user;
    double hz = 0.0, bias_deg[2] = {0.0, 0.0};
    const double deg = 3.14159265358979323846 / 180.0;
    if (atitude_param_f64(ctx, "horizon.rate_hz", &hz) != ATITUDE_OK ||
        atitude_param_f64_array(ctx, "horizon.bias_deg", bias_deg, 2) != ATITUDE_OK)
        return 1;
    h->period_ns = (uint64_t)llround(1e9 / hz);
    h->next_ns = 0;
    h->bias_rad[0] = bias_deg[0] * deg;
    h->bias_rad[1] = bias_deg[1] * deg;
    atitude_log(2, "C horizon: noise-free, tests/c/horizon.c");
    return 0;
}

static int step(void *user, const atitude_truth *t, atitude_horizon *out) {
    horizon *h = (horizon *)user;
    if (!is_instant(&h->next_ns, h->period_ns, t->header.t_sim_ns)) return 0;
    /* the Rust model adds a zero noise sample after the bias */
    out->roll_rad = t->angles_bo_rad[0] + h->bias_rad[0] + 0.0;
    out->pitch_rad = t->angles_bo_rad[1] + h->bias_rad[1] + 0.0;
    out->valid = 1;
    return 1;
}

int main(int argc, char **argv) {
    static horizon h;
    return atitude_horizon_main(argc, argv, init, step, &h);
}
