/* The analytic chain of cpu_peak.c (issue #7's peer scripts, ../shared/peers/): the cone
 * intersection, the reflection, the lens plane with the aperture test, the thin lens and
 * the sensor plane, in float64: scalar, and AVX2 on 4 lanes with and without FMA, one
 * packet or two per step (docs/performance.md, "What would close the gaps"). Measures what the issue's
 * "50 M rays/s per core" means for f64 on this CPU. Same geometry and rays as cpu_peak.c.
 * USE_FMA=1 contracts to fused multiply-adds; USE_RECIP=1 shares the reciprocals as
 * cpu_peak.c does (4 divisions a ray), USE_RECIP=0 divides every quotient (10 a ray).
 *   for f in 0 1; do for r in 0 1; do
 *     cc -O3 -march=native -fno-math-errno -ffp-contract=off -DUSE_FMA=$f -DUSE_RECIP=$r \
 *        -o chain_f64_$f$r chain_f64.c -lm && ./chain_f64_$f$r 2>/dev/null; done; done
 */
#include <immintrin.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

#define HALF_ANGLE_DEG 53.3
#define HEIGHT 0.01
typedef struct { double *ox, *oy, *oz, *dx, *dy, *dz; } Rays;
#define ARGS const double *restrict rox, const double *restrict roy, const double *restrict roz, \
    const double *restrict rdx, const double *restrict rdy, const double *restrict rdz,        \
    double *restrict oa, double *restrict ob, double *restrict oc, long *restrict ohit, long n,  \
    double k, double f, double v, double R

static inline double cone_t(double ox, double oy, double oz, double dx, double dy, double dz, double k) {
    double kdz = k * dz;
    double A = dx * dx + dy * dy - kdz * dz;
    double B = ox * dx + oy * dy - kdz * oz;
    double C = ox * ox + oy * oy - k * oz * oz;
    double disc = B * B - A * C;
    double sq = sqrt(disc > 0 ? disc : 0);
    double q = -(B + copysign(sq, B));
    double t1 = q / A, t2 = C / q;
    double z1 = oz + t1 * dz, z2 = oz + t2 * dz;
    int real = disc >= 0;
    int ok1 = real & (t1 > 0) & (z1 >= 0) & (z1 <= HEIGHT);
    int ok2 = real & (t2 > 0) & (z2 >= 0) & (z2 <= HEIGHT);
    double a1 = ok1 ? t1 : INFINITY, a2 = ok2 ? t2 : INFINITY;
    return a1 < a2 ? a1 : a2;
}

__attribute__((noinline)) static void chain_scalar(ARGS) {
    double inv_f = 1 / f;
    for (long i = 0; i < n; i++) {
        double ox = rox[i], oy = roy[i], oz = roz[i], dx = rdx[i], dy = rdy[i], dz = rdz[i];
        double t = cone_t(ox, oy, oz, dx, dy, dz, k);
        int hit = t < INFINITY;
        t = hit ? t : 0;
        double px = ox + t * dx, py = oy + t * dy, pz = oz + t * dz;
        double nx = px, ny = py, nz = -k * pz;
        double inv = 1 / sqrt(nx * nx + ny * ny + nz * nz);
        nx *= inv; ny *= inv; nz *= inv;
        double s = 2 * (dx * nx + dy * ny + dz * nz);
        double rx = dx - s * nx, ry = dy - s * ny, rz = dz - s * nz;
        double irz = 1 / rz;
        double tl = -pz * irz;
        double lx = px + tl * rx, ly = py + tl * ry;
        int in_ap = lx * lx + ly * ly <= R * R;
        double ux = -rx * irz, uy = -ry * irz;
        ux -= lx * inv_f; uy -= ly * inv_f;
        oa[i] = lx + v * ux; ob[i] = ly + v * uy; oc[i] = tl;
        ohit[i] = hit & in_ap & (rz < 0);
    }
}

typedef __m256d W;
#if USE_FMA
#define MADD(a, b, c) _mm256_fmadd_pd(a, b, c)
#define NMADD(a, b, c) _mm256_fnmadd_pd(a, b, c)
#define MSUB(a, b, c) _mm256_fmsub_pd(a, b, c)
#else
#define MADD(a, b, c) _mm256_add_pd(_mm256_mul_pd(a, b), c)
#define NMADD(a, b, c) _mm256_sub_pd(c, _mm256_mul_pd(a, b))
#define MSUB(a, b, c) _mm256_sub_pd(_mm256_mul_pd(a, b), c)
#endif

/* one 4-lane packet of the chain */
static inline void packet(const double *rox, const double *roy, const double *roz, const double *rdx,
                          const double *rdy, const double *rdz, double *oa, double *ob, double *oc,
                          long *ohit, long i, W k, W inv_f, W v, W R2) {
    const W zero = _mm256_setzero_pd(), h = _mm256_set1_pd(HEIGHT);
    const W sign = _mm256_set1_pd(-0.0), inf = _mm256_set1_pd(INFINITY);
    W ox = _mm256_loadu_pd(rox + i), oy = _mm256_loadu_pd(roy + i), oz = _mm256_loadu_pd(roz + i);
    W dx = _mm256_loadu_pd(rdx + i), dy = _mm256_loadu_pd(rdy + i), dz = _mm256_loadu_pd(rdz + i);
    W kdz = _mm256_mul_pd(k, dz), koz = _mm256_mul_pd(k, oz);
    W A = NMADD(kdz, dz, MADD(dy, dy, _mm256_mul_pd(dx, dx)));
    W B = NMADD(kdz, oz, MADD(oy, dy, _mm256_mul_pd(ox, dx)));
    W C = NMADD(koz, oz, MADD(oy, oy, _mm256_mul_pd(ox, ox)));
    W disc = MSUB(B, B, _mm256_mul_pd(A, C));
    W real = _mm256_cmp_pd(disc, zero, _CMP_GE_OQ);
    W sq = _mm256_sqrt_pd(_mm256_max_pd(disc, zero));
    W q = _mm256_xor_pd(_mm256_add_pd(B, _mm256_or_pd(sq, _mm256_and_pd(B, sign))), sign);
    W t1 = _mm256_div_pd(q, A), t2 = _mm256_div_pd(C, q);
    W z1 = MADD(t1, dz, oz), z2 = MADD(t2, dz, oz);
    W ok1 = _mm256_and_pd(_mm256_and_pd(real, _mm256_cmp_pd(t1, zero, _CMP_GT_OQ)),
                          _mm256_and_pd(_mm256_cmp_pd(z1, zero, _CMP_GE_OQ), _mm256_cmp_pd(z1, h, _CMP_LE_OQ)));
    W ok2 = _mm256_and_pd(_mm256_and_pd(real, _mm256_cmp_pd(t2, zero, _CMP_GT_OQ)),
                          _mm256_and_pd(_mm256_cmp_pd(z2, zero, _CMP_GE_OQ), _mm256_cmp_pd(z2, h, _CMP_LE_OQ)));
    W t = _mm256_min_pd(_mm256_blendv_pd(inf, t1, ok1), _mm256_blendv_pd(inf, t2, ok2));
    W hit = _mm256_cmp_pd(t, inf, _CMP_LT_OQ);
    t = _mm256_and_pd(t, hit);
    W px = MADD(t, dx, ox), py = MADD(t, dy, oy), pz = MADD(t, dz, oz);
    W nx = px, ny = py, nz = _mm256_xor_pd(_mm256_mul_pd(k, pz), sign);
    W nn = MADD(nz, nz, MADD(ny, ny, _mm256_mul_pd(nx, nx)));
#if USE_RECIP
    W inv = _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(nn));
    nx = _mm256_mul_pd(nx, inv); ny = _mm256_mul_pd(ny, inv); nz = _mm256_mul_pd(nz, inv);
#else
    W len = _mm256_sqrt_pd(nn);
    nx = _mm256_div_pd(nx, len); ny = _mm256_div_pd(ny, len); nz = _mm256_div_pd(nz, len);
#endif
    W dn = MADD(dz, nz, MADD(dy, ny, _mm256_mul_pd(dx, nx)));
    W s2 = _mm256_add_pd(dn, dn);
    W rx = NMADD(s2, nx, dx), ry = NMADD(s2, ny, dy), rz = NMADD(s2, nz, dz);
#if USE_RECIP
    W irz = _mm256_div_pd(_mm256_set1_pd(1.0), rz);
    W tl = _mm256_xor_pd(_mm256_mul_pd(pz, irz), sign);
    W lx = MADD(tl, rx, px), ly = MADD(tl, ry, py);
    W in_ap = _mm256_cmp_pd(MADD(ly, ly, _mm256_mul_pd(lx, lx)), R2, _CMP_LE_OQ);
    W ux = NMADD(lx, inv_f, _mm256_xor_pd(_mm256_mul_pd(rx, irz), sign));
    W uy = NMADD(ly, inv_f, _mm256_xor_pd(_mm256_mul_pd(ry, irz), sign));
#else
    /* every quotient its own division, as a chain that must give a one-ray path's bits */
    W tl = _mm256_xor_pd(_mm256_div_pd(pz, rz), sign);
    W lx = MADD(tl, rx, px), ly = MADD(tl, ry, py);
    W in_ap = _mm256_cmp_pd(MADD(ly, ly, _mm256_mul_pd(lx, lx)), R2, _CMP_LE_OQ);
    W ff = _mm256_set1_pd(1.0 / inv_f[0]);
    W ux = _mm256_sub_pd(_mm256_xor_pd(_mm256_div_pd(rx, rz), sign), _mm256_div_pd(lx, ff));
    W uy = _mm256_sub_pd(_mm256_xor_pd(_mm256_div_pd(ry, rz), sign), _mm256_div_pd(ly, ff));
#endif
    _mm256_storeu_pd(oa + i, MADD(v, ux, lx));
    _mm256_storeu_pd(ob + i, MADD(v, uy, ly));
    _mm256_storeu_pd(oc + i, tl);
    W m = _mm256_and_pd(_mm256_and_pd(hit, in_ap), _mm256_cmp_pd(rz, zero, _CMP_LT_OQ));
    _mm256_storeu_si256((__m256i *)(ohit + i), _mm256_and_si256(_mm256_castpd_si256(m), _mm256_set1_epi64x(1)));
}

#define CONSTS W kk = _mm256_set1_pd(k), inv_f = _mm256_set1_pd(1 / f), vv = _mm256_set1_pd(v), R2 = _mm256_set1_pd(R * R)
__attribute__((noinline)) static void chain_avx2(ARGS) {
    CONSTS;
    for (long i = 0; i < n; i += 4) packet(rox, roy, roz, rdx, rdy, rdz, oa, ob, oc, ohit, i, kk, inv_f, vv, R2);
}
/* two packets per step: the compiler may interleave the two inlined bodies */
__attribute__((noinline)) static void chain_avx2_x2(ARGS) {
    CONSTS;
    for (long i = 0; i < n; i += 8) {
        packet(rox, roy, roz, rdx, rdy, rdz, oa, ob, oc, ohit, i, kk, inv_f, vv, R2);
        packet(rox, roy, roz, rdx, rdy, rdz, oa, ob, oc, ohit, i + 4, kk, inv_f, vv, R2);
    }
}

static double frand(uint64_t *s) {
    *s ^= *s >> 12; *s ^= *s << 25; *s ^= *s >> 27;
    return (double)((*s * 2685821657736338717ULL) >> 11) / 9007199254740992.0;
}
static void make_rays(Rays r, long n) {
    uint64_t s = 88172645463325252ULL;
    double tf = tan(33.0 / 2 * M_PI / 180), ap = 0.25e-3;
    for (long i = 0; i < n; i++) {
        double u = 2 * frand(&s) - 1, w = 2 * frand(&s) - 1;
        double rad = ap * sqrt(frand(&s)), ang = 2 * M_PI * frand(&s);
        double ox = rad * cos(ang), oy = rad * sin(ang);
        double fx = u * tf - ox, fy = w * tf - oy, fz = 1;
        double l = sqrt(fx * fx + fy * fy + fz * fz);
        r.ox[i] = ox; r.oy[i] = oy; r.oz[i] = 0;
        r.dx[i] = fx / l; r.dy[i] = fy / l; r.dz[i] = fz / l;
    }
}
static void *alloc(long n) { return aligned_alloc(64, ((n * 8 + 63) / 64) * 64); }
typedef void (*Kernel)(ARGS);
static double bench(Kernel kern, long n, long reps, double k) {
    Rays r = {alloc(n), alloc(n), alloc(n), alloc(n), alloc(n), alloc(n)};
    double *a = alloc(n), *b = alloc(n), *c = alloc(n);
    long *hit = alloc(n);
    make_rays(r, n);
    double best = 1e30;
    for (int trial = 0; trial < 7; trial++) {
        double t0 = now();
        for (long j = 0; j < reps; j++) {
            kern(r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, a, b, c, hit, n, k, 6e-3, 6.036e-3, 0.25e-3);
            __asm__ volatile("" ::: "memory");
        }
        double dt = now() - t0;
        if (dt < best) best = dt;
    }
    long hits = 0;
    for (long i = 0; i < n; i++) hits += hit[i];
    fprintf(stderr, "  (%ld of %ld rays landed)\n", hits, n);
    free(r.ox); free(r.oy); free(r.oz); free(r.dx); free(r.dy); free(r.dz); free(a); free(b); free(c); free(hit);
    return n * (double)reps / best;
}
int main(void) {
    double k = pow(tan(HALF_ANGLE_DEG * M_PI / 180), 2);
    struct { const char *name; Kernel f; } ks[] = {
        {"f64 scalar", chain_scalar}, {"f64 AVX2 1 packet", chain_avx2}, {"f64 AVX2 2 packets", chain_avx2_x2}};
    for (int w = 0; w < 3; w++) {
        double c = bench(ks[w].f, 8192, 2000, k), s = bench(ks[w].f, 4000000, 3, k);
        printf("%-20s %s %s  %6.1f M rays/s in cache, %6.1f streaming 4M rays\n", ks[w].name,
               USE_FMA ? "fma   " : "no fma", USE_RECIP ? "shared reciprocals" : "all divisions     ", c / 1e6, s / 1e6);
    }
    return 0;
}
