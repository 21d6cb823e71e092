/* A C estimator that misbehaves on purpose, for tests/ffi.rs: it publishes
 * a plain estimate (zero angles, the gyro's rate) until step N, then
 *   error N   its step returns 7;
 *   nan N     its estimate has a NaN pitch;
 *   segv N    it dies of SIGSEGV;
 *   hang N    its step never returns.
 * As a plant (a still body, no dynamics), until step N, then
 *   plant-error N  its step returns 7;
 *   plant-nan N    its truth has a NaN yaw rate.
 * `api` checks the API's answers to bad use (NULL pointers, a missing step
 * function, a second run) and prints one line per check; exit 0 if all hold.
 * Usage: atitude-c-faulty MODE [N] --scenario ... (the role's arguments). */
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "atitude.h"

typedef struct fault {
    const char *mode;
    uint64_t at;
} fault;

static int step(void *user, const atitude_gyro *g, const atitude_horizon *h, const atitude_sun *s,
                atitude_estimate *out) {
    const fault *f = (const fault *)user;
    int i;
    (void)h;
    (void)s;
    for (i = 0; i < 3; i++) out->rate_cal_b_rps[i] = g->rate_b_rps[i];
    for (i = 0; i < 6; i++) out->p_row_major[i * 7] = 1e-6;
    out->status = ATITUDE_STATUS_INITIALISED;
    if (g->header.step < f->at) return 0;
    if (strcmp(f->mode, "error") == 0) return 7;
    if (strcmp(f->mode, "nan") == 0) out->angles_rad[1] = nan("");
    if (strcmp(f->mode, "segv") == 0) raise(SIGSEGV);
    if (strcmp(f->mode, "hang") == 0)
        for (;;) pause();
    return 0;
}

static int plant_step(void *user, uint64_t k, const double torque_b_nm[3], atitude_truth *t) {
    const fault *f = (const fault *)user;
    (void)torque_b_nm;
    t->q_bi[0] = 1.0;
    t->sun_b[2] = 1.0;
    if (k < f->at) return 0;
    if (strcmp(f->mode, "plant-error") == 0) return 7;
    if (strcmp(f->mode, "plant-nan") == 0) t->omega_bi_b_rps[2] = nan("");
    return 0;
}

static int command(void *user, const atitude_estimate *e, atitude_command *c) {
    (void)user;
    (void)e;
    (void)c;
    return 0;
}

static int failures = 0;

static void check(int ok, const char *what) {
    printf("%s: %s\n", ok ? "ok" : "FAILED", what);
    failures += !ok;
}

static int api(int argc, char **argv) {
    double x = 0.0;
    uint64_t k = 0;
    atitude_estimator_params p;
    atitude_plant_params pp;
    check(atitude_param_f64(NULL, "estimator.q_scale", &x) == ATITUDE_ERR_NULL,
          "atitude_param_f64 with a NULL ctx returns ATITUDE_ERR_NULL");
    check(atitude_estimator_params_get(NULL, &p) == ATITUDE_ERR_NULL,
          "atitude_estimator_params_get with a NULL ctx returns ATITUDE_ERR_NULL");
    check(atitude_plant_params_get(NULL, &pp) == ATITUDE_ERR_NULL,
          "atitude_plant_params_get with a NULL ctx returns ATITUDE_ERR_NULL");
    check(atitude_timing(NULL, &k, NULL, NULL) == ATITUDE_ERR_NULL,
          "atitude_timing with a NULL ctx returns ATITUDE_ERR_NULL");
    atitude_log(2, NULL); /* returns; what it says on stderr is checked by tests/ffi.rs */
    check(atitude_estimator_main(argc, argv, NULL, NULL, NULL) == 2,
          "atitude_estimator_main without a step function returns 2");
    check(atitude_controller_main(0, NULL, NULL, NULL, NULL) == 2,
          "atitude_controller_main without a step function returns 2");
    check(atitude_plant_main(argc, argv, NULL, NULL, NULL) == 2,
          "atitude_plant_main without a step function returns 2");
    check(atitude_estimator_main(argc, NULL, NULL, step, NULL) == 2,
          "atitude_estimator_main with a NULL argv returns 2");
    {
        char *help[3];
        help[0] = argv[0];
        help[1] = (char *)"--help";
        help[2] = NULL;
        check(atitude_estimator_main(2, help, NULL, step, NULL) == 0,
              "atitude_estimator_main --help prints the role's help and returns 0");
    }
    check(atitude_estimator_main(argc, argv, NULL, step, NULL) == 2,
          "a call after the role's run returns 2");
    check(atitude_controller_main(argc, argv, NULL, command, NULL) == 2,
          "... and so does any other entry point");
    return failures == 0 ? 0 : 1;
}

int main(int argc, char **argv) {
    static fault f;
    if (argc >= 2 && strcmp(argv[1], "api") == 0) {
        argv[1] = argv[0];
        return api(argc - 1, argv + 1);
    }
    if (argc < 3) {
        fprintf(stderr, "usage: %s error|nan|segv|hang|plant-error|plant-nan N --scenario FILE ...\n", argv[0]);
        return 2;
    }
    f.mode = argv[1];
    f.at = strtoull(argv[2], NULL, 10);
    argv[2] = argv[0];
    if (strncmp(f.mode, "plant-", 6) == 0)
        return atitude_plant_main(argc - 2, argv + 2, NULL, plant_step, &f);
    return atitude_estimator_main(argc - 2, argv + 2, NULL, step, &f);
}
