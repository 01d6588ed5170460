/* mrd_runner.h: the C ABI of the Rust policy runner's integer path (crate policy-runner-ffi,
 * static library libmrd_runner.a). For ECUs whose firmware links Rust; firmware in plain C
 * can use the generated mrd_policy.c instead (`mrd export --c DIR`), which gives the same
 * levels bit for bit.
 *
 * The runner reads a weights file of format v2 (integer-only; docs/weights-format.md) in place:
 * the bytes stay where they are (flash, say) and must stay valid and unchanged for as long as
 * the runner is used. Nothing is allocated: the runner lives in caller storage of
 * MRD_RUNNER_STORAGE_BYTES, e.g. a zero-initialised static. Each decision quantises the
 * observation to int16 and runs int8 weights with int32 accumulators; the only float is the
 * input check and quantisation of mrd_runner_decide (mrd_runner_decide_q uses none).
 *
 * Fail-safe: a NaN, infinite or out-of-range input (or an int16 input of -32768) gives the
 * file's fallback level and a non-zero status, as in policy-runner and mrd_policy.c.
 *
 * Link: libmrd_runner.a links Rust's std; on Linux also -lpthread -ldl -lm.
 * A test (crates/policy-runner-ffi/tests/c_abi.rs) compiles this header with
 * cc -std=c99 -Wall -Wextra -Werror -pedantic and checks every constant against the library. */
#ifndef MRD_RUNNER_H
#define MRD_RUNNER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Bytes of caller storage one runner needs (checked against mrd_runner_storage_bytes()). */
#define MRD_RUNNER_STORAGE_BYTES 2560

/* Largest observation length a weights file may declare. */
#define MRD_RUNNER_MAX_INPUTS 16

/* Status codes (the same values as mrd_policy.h). */
#define MRD_RUNNER_OK 0            /* the network decided */
#define MRD_RUNNER_NON_FINITE 1    /* a float input was NaN or infinite: fallback level */
#define MRD_RUNNER_OUT_OF_RANGE 2  /* a float input was beyond its limit: fallback level */
#define MRD_RUNNER_INVALID_INPUT 3 /* an int16 input was -32768: fallback level */
#define MRD_RUNNER_NULL_POINTER (-1)   /* a null pointer; *level is not written when it is null */
#define MRD_RUNNER_BAD_WEIGHTS (-2)    /* mrd_runner_init: the file was refused (see mrd_runner_error) */
#define MRD_RUNNER_NOT_READY (-3)      /* the runner was not initialised by a successful mrd_runner_init */
#define MRD_RUNNER_INPUT_COUNT (-4)    /* n_inputs differs from the file's */

/* Caller storage of one runner; declare it static (zero-initialised) or memset it to 0 before
 * mrd_runner_init. The union gives it 8-byte alignment. Do not copy it after init. */
typedef union mrd_runner {
    uint64_t align_u64;
    double align_f64;
    unsigned char bytes[MRD_RUNNER_STORAGE_BYTES];
} mrd_runner;

/* Parses and checks the v2 file weights[0..weights_len) (magic, version, sizes, CRC-32, every
 * value's range) into *runner. Returns MRD_RUNNER_OK, MRD_RUNNER_BAD_WEIGHTS (the reason, which
 * names the field, layer and byte offset, is then in mrd_runner_error) or
 * MRD_RUNNER_NULL_POINTER. The bytes must outlive the runner and stay unchanged. */
int mrd_runner_init(mrd_runner *runner, const uint8_t *weights, size_t weights_len);

/* The current level for the raw (unscaled) observation obs[0..n_inputs), in the units of the
 * closed-loop log (m/s², m/s, m/s, m; for 5 and 6 inputs also A and m/s²). Returns the status
 * and writes *level: the network's level on MRD_RUNNER_OK; the fallback level on NON_FINITE,
 * OUT_OF_RANGE, INVALID_INPUT, INPUT_COUNT and a null obs; nothing on NOT_READY (there is no
 * file to take a fallback from) or a null level. */
int mrd_runner_decide(mrd_runner *runner, const float *obs, size_t n_inputs, uint8_t *level);

/* The same with the int16 observation of the file's quantiser (no float at all). */
int mrd_runner_decide_q(mrd_runner *runner, const int16_t *obs_q, size_t n_inputs, uint8_t *level);

/* Observation length of the loaded file (0 when not ready). */
size_t mrd_runner_n_inputs(const mrd_runner *runner);

/* Current levels of the loaded file (0 when not ready). */
size_t mrd_runner_n_levels(const mrd_runner *runner);

/* The current of level `level` in A (a negative value when not ready or out of range). */
float mrd_runner_level_current_a(const mrd_runner *runner, size_t level);

/* The file's fallback level (0 when not ready). */
uint8_t mrd_runner_fallback_level(const mrd_runner *runner);

/* The control period the policy was trained at, in µs, rounded (0 when not ready). */
uint32_t mrd_runner_control_period_us(const mrd_runner *runner);

/* Decisions and fallbacks since mrd_runner_init. */
uint64_t mrd_runner_decisions(const mrd_runner *runner);
uint64_t mrd_runner_fallbacks(const mrd_runner *runner);

/* NUL-terminated reason of the last failed mrd_runner_init on this storage ("" otherwise; a
 * static string for a null runner). Valid until the next call on the runner. */
const char *mrd_runner_error(const mrd_runner *runner);

/* sizeof the library's runner state (at most MRD_RUNNER_STORAGE_BYTES). */
size_t mrd_runner_storage_bytes(void);

/* Weights format version this library reads (2). */
uint16_t mrd_runner_format_version(void);

#ifdef __cplusplus
}
#endif

#endif /* MRD_RUNNER_H */
