/* Host harness of the generated mrd_policy.c (tests/c_export.rs): reads records from stdin,
 * each a kind byte then MRD_POLICY_N_INPUTS values (kind 0: float32 little-endian, the float
 * API; kind 1: int16 little-endian, the integer API), and writes for each the level byte and
 * the status byte (the int status cast to int8). Exits 2 on a short or unknown record. */
#include <stdio.h>
#include <string.h>
#include "mrd_policy.h"

int main(void)
{
    unsigned char kind;
    while (fread(&kind, 1, 1, stdin) == 1) {
        uint8_t level = 255;
        int status;
        unsigned char out[2];
        if (kind == 0) {
            float obs[MRD_POLICY_N_INPUTS];
            if (fread(obs, sizeof obs, 1, stdin) != 1) {
                return 2;
            }
            status = mrd_policy_decide(obs, &level);
        } else if (kind == 1) {
            int16_t obs_q[MRD_POLICY_N_INPUTS];
            if (fread(obs_q, sizeof obs_q, 1, stdin) != 1) {
                return 2;
            }
            status = mrd_policy_decide_q(obs_q, &level);
        } else if (kind == 2) {
            status = mrd_policy_decide(0, &level);
        } else if (kind == 3) {
            float obs[MRD_POLICY_N_INPUTS];
            memset(obs, 0, sizeof obs);
            status = mrd_policy_decide(obs, 0);
        } else {
            return 2;
        }
        out[0] = level;
        out[1] = (unsigned char)(signed char)status;
        if (fwrite(out, 2, 1, stdout) != 1) {
            return 3;
        }
    }
    return 0;
}
