/* Memory latency as this guest sees it (docs/performance.md, "Changes measured",
 * trace_mesh: eight rays' casts interleaved): one dependent load after another over a
 * buffer of 64-byte lines visited in a random cyclic order, so that neither the hardware
 * prefetchers nor out-of-order execution can overlap the loads. The time a load is the
 * latency of the cache level (or memory) that holds a buffer of that size; where it jumps
 * is how much of each cache this guest gets.
 *   cc -O2 -o mem_latency mem_latency.c && ./mem_latency 256 1024 2048 4096 8192 16384 32768
 * (sizes in KiB; prints one line a size).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

/* xorshift64 (Marsaglia, "Xorshift RNGs", J. Stat. Softw. 8(14), 2003), fixed seed. */
static uint64_t state = 88172645463325252ull;
static uint64_t next_random(void) {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
}

/* Nanoseconds a load, chasing pointers over `bytes` of 64-byte lines. */
static double chase(size_t bytes) {
    size_t lines = bytes / 64;
    size_t *buf = aligned_alloc(64, lines * 64);
    size_t *order = malloc(lines * sizeof(size_t));
    if (!buf || !order) {
        fprintf(stderr, "out of memory\n");
        exit(1);
    }
    for (size_t i = 0; i < lines; i++) order[i] = i;
    /* Fisher-Yates shuffle: one cycle through every line in random order. */
    for (size_t i = lines - 1; i > 0; i--) {
        size_t j = next_random() % (i + 1);
        size_t t = order[i];
        order[i] = order[j];
        order[j] = t;
    }
    for (size_t i = 0; i < lines; i++) buf[order[i] * 8] = order[(i + 1) % lines] * 8;
    size_t p = 0;
    for (size_t i = 0; i < lines; i++) p = buf[p]; /* warm up: one full cycle */
    const size_t steps = 4000000;
    double t0 = now();
    for (size_t i = 0; i < steps; i++) p = buf[p];
    double dt = now() - t0;
    if (p == (size_t)-1) puts(""); /* keeps the chain alive */
    free(buf);
    free(order);
    return dt / steps * 1e9;
}

int main(int argc, char **argv) {
    for (int i = 1; i < argc; i++) {
        size_t kib = (size_t)atol(argv[i]);
        printf("%zu KiB: %.1f ns a load\n", kib, chase(kib << 10));
    }
    return 0;
}
