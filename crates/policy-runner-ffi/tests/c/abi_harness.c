/* Host harness of libmrd_runner.a through include/mrd_runner.h (tests/c_abi.rs).
 *   abi_harness --constants   prints the header's constants and the library's sizes
 *   abi_harness WEIGHTS.bin   inits a runner on the file (exit 4 and the reason on stderr when
 *                             refused), then reads records from stdin, each a kind byte then
 *                             n values (kind 0: float32, the float API; 1: int16, the integer
 *                             API; 2: a null obs; 3: a null level; 4: n+1 floats, a wrong count)
 *                             and writes for each the level byte (255 when not written) and the
 *                             status byte (the int status cast to int8). */
#include <stdio.h>
#include <string.h>
#include "mrd_runner.h"

static mrd_runner runner;
static uint8_t weights[1 << 20];

int main(int argc, char **argv)
{
    size_t n, len;
    FILE *f;
    unsigned char kind;
    if (argc == 2 && strcmp(argv[1], "--constants") == 0) {
        printf("%d %lu %lu %d %d %d %d %d %d %d %d %d %u %d\n", MRD_RUNNER_STORAGE_BYTES,
               (unsigned long)mrd_runner_storage_bytes(), (unsigned long)sizeof(mrd_runner),
               MRD_RUNNER_OK, MRD_RUNNER_NON_FINITE, MRD_RUNNER_OUT_OF_RANGE,
               MRD_RUNNER_INVALID_INPUT, MRD_RUNNER_NULL_POINTER, MRD_RUNNER_BAD_WEIGHTS,
               MRD_RUNNER_NOT_READY, MRD_RUNNER_INPUT_COUNT, MRD_RUNNER_MAX_INPUTS,
               (unsigned)mrd_runner_format_version(), mrd_runner_init(NULL, weights, 0));
        return 0;
    }
    if (argc != 2) {
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (f == NULL) {
        return 2;
    }
    len = fread(weights, 1, sizeof weights, f);
    fclose(f);
    {
        uint8_t level = 255;
        float zero[MRD_RUNNER_MAX_INPUTS] = {0};
        int before = mrd_runner_decide(&runner, zero, 4, &level);
        if (before != MRD_RUNNER_NOT_READY || level != 255) {
            return 5;
        }
    }
    if (mrd_runner_init(&runner, weights, len) != MRD_RUNNER_OK) {
        fprintf(stderr, "%s\n", mrd_runner_error(&runner));
        return 4;
    }
    n = mrd_runner_n_inputs(&runner);
    printf("n_inputs=%lu n_levels=%lu fallback=%u period_us=%lu level0_a=%.3f\n", (unsigned long)n,
           (unsigned long)mrd_runner_n_levels(&runner), (unsigned)mrd_runner_fallback_level(&runner),
           (unsigned long)mrd_runner_control_period_us(&runner),
           (double)mrd_runner_level_current_a(&runner, 0));
    fflush(stdout);
    while (fread(&kind, 1, 1, stdin) == 1) {
        uint8_t level = 255;
        int status;
        unsigned char out[2];
        float obs[MRD_RUNNER_MAX_INPUTS + 1];
        int16_t obs_q[MRD_RUNNER_MAX_INPUTS];
        memset(obs, 0, sizeof obs);
        if (kind == 0) {
            if (fread(obs, sizeof(float), n, stdin) != n) {
                return 2;
            }
            status = mrd_runner_decide(&runner, obs, n, &level);
        } else if (kind == 1) {
            if (fread(obs_q, sizeof(int16_t), n, stdin) != n) {
                return 2;
            }
            status = mrd_runner_decide_q(&runner, obs_q, n, &level);
        } else if (kind == 2) {
            status = mrd_runner_decide(&runner, NULL, n, &level);
        } else if (kind == 3) {
            status = mrd_runner_decide(&runner, obs, n, NULL);
        } else if (kind == 4) {
            status = mrd_runner_decide(&runner, obs, n + 1, &level);
        } else {
            return 2;
        }
        out[0] = level;
        out[1] = (unsigned char)(signed char)status;
        if (fwrite(out, 2, 1, stdout) != 1) {
            return 3;
        }
    }
    fprintf(stderr, "decisions=%lu fallbacks=%lu\n", (unsigned long)mrd_runner_decisions(&runner),
            (unsigned long)mrd_runner_fallbacks(&runner));
    return 0;
}
