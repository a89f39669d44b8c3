/* The dry friction pass of dem.kernels.friction (linear spring, Cundall-Strack), written as
 * a straightforward compiled loop, the way a pair style of a C/C++ DEM code is written: per
 * row of the half list one loop over its entries, a branch for the entries out of contact,
 * the pair's forces added to i and subtracted from j at once. Same arithmetic in the same
 * order as _half_rows_friction, and the rows in the order of _pair_forces_half_friction_rows
 * at one thread (phase 0's chunks, then phase 1's), so that with -ffp-contract=off its
 * results are those of the numba reference bit for bit (benchmarks/friction_pass.py checks).
 *
 * Built and called by benchmarks/friction_pass.py (cc -O3 -march=native -ffp-contract=off
 * -shared -fPIC); not part of the package. Arrays C-contiguous: x, v, w, f, tq (n, 3)
 * [m, m/s, 1/s, N, N m]; r, inv2r, maxov (n,); hstart (n + 1,), hnbr, damp, valid (M,);
 * hist (M, 3) [m]; chunk (2 n_groups + 1,) and groups (2, n_tasks + 1) as the engine's. */
#include <math.h>
#include <stdint.h>
#include <string.h>

static void rows(int64_t i0, int64_t i1, const double *restrict x, const double *restrict v,
                 const double *restrict w, const double *restrict r,
                 const double *restrict inv2r, const int64_t *restrict hstart,
                 const int64_t *restrict hnbr, const double *restrict damp, double kn,
                 double kt_ratio, double mu, double dt, double *restrict hist,
                 uint8_t *restrict valid, double *restrict f, double *restrict tq,
                 double *restrict maxov)
{
    for (int64_t i = i0; i < i1; i++) {
        const double xi0 = x[3 * i], xi1 = x[3 * i + 1], xi2 = x[3 * i + 2], ri = r[i];
        double f0 = 0, f1 = 0, f2 = 0, t0 = 0, t1 = 0, t2 = 0, mo = maxov[i];
        for (int64_t p = hstart[i]; p < hstart[i + 1]; p++) {
            const int64_t j = hnbr[p];
            const double d0 = x[3 * j] - xi0, d1 = x[3 * j + 1] - xi1, d2 = x[3 * j + 2] - xi2;
            const double rs = ri + r[j];
            const double dd = d0 * d0 + d1 * d1 + d2 * d2;
            if (!(dd < rs * rs)) { /* out of contact: the spring is dropped */
                valid[p] = 0;
                continue;
            }
            const double dist = sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv = 1.0 / dist;
            const double delta = rs - dist, n0 = d0 * inv, n1 = d1 * inv, n2 = d2 * inv;
            const double vn = (v[3 * j] - v[3 * i]) * n0 + (v[3 * j + 1] - v[3 * i + 1]) * n1
                              + (v[3 * j + 2] - v[3 * i + 2]) * n2;
            const double dp = damp[p];
            const double fn = kn * delta - dp * vn;
            const double eta_t = 0.5 * dp * 1.0, kt = kt_ratio * kn;
            const double li = ri - 0.5 * delta, lj = r[j] - 0.5 * delta;
            const double a0 = li * w[3 * i] + lj * w[3 * j];
            const double a1 = li * w[3 * i + 1] + lj * w[3 * j + 1];
            const double a2 = li * w[3 * i + 2] + lj * w[3 * j + 2];
            const double vc0 = v[3 * i] - v[3 * j] + (a1 * n2 - a2 * n1);
            const double vc1 = v[3 * i + 1] - v[3 * j + 1] + (a2 * n0 - a0 * n2);
            const double vc2 = v[3 * i + 2] - v[3 * j + 2] + (a0 * n1 - a1 * n0);
            double s0 = 0, s1 = 0, s2 = 0;
            if (valid[p] & 1) {
                s0 = hist[3 * p];
                s1 = hist[3 * p + 1];
                s2 = hist[3 * p + 2];
            } else {
                valid[p] |= 1;
            }
            /* the spring in the tangent plane at its length, then Coulomb (dem.kernels.laws) */
            const double vcn = vc0 * n0 + vc1 * n1 + vc2 * n2;
            const double vt0 = vc0 - vcn * n0, vt1 = vc1 - vcn * n1, vt2 = vc2 - vcn * n2;
            const double old2 = s0 * s0 + s1 * s1 + s2 * s2, sn = s0 * n0 + s1 * n1 + s2 * n2;
            s0 -= sn * n0;
            s1 -= sn * n1;
            s2 -= sn * n2;
            const double new2 = s0 * s0 + s1 * s1 + s2 * s2;
            if (new2 > 0.0) {
                const double q = sqrt(old2 / new2);
                s0 *= q;
                s1 *= q;
                s2 *= q;
            }
            s0 += vt0 * dt;
            s1 += vt1 * dt;
            s2 += vt2 * dt;
            double ft0 = -kt * s0 - eta_t * vt0, ft1 = -kt * s1 - eta_t * vt1;
            double ft2 = -kt * s2 - eta_t * vt2;
            const double ftm2 = ft0 * ft0 + ft1 * ft1 + ft2 * ft2, lim = mu * fabs(fn);
            if (ftm2 > lim * lim) {
                const double q = lim / sqrt(ftm2), ik = -1.0 / kt;
                ft0 *= q;
                ft1 *= q;
                ft2 *= q;
                s0 = ft0 * ik;
                s1 = ft1 * ik;
                s2 = ft2 * ik;
            }
            hist[3 * p] = s0;
            hist[3 * p + 1] = s1;
            hist[3 * p + 2] = s2;
            const double g0 = -fn * n0 + ft0, g1 = -fn * n1 + ft1, g2 = -fn * n2 + ft2;
            f0 += g0;
            f1 += g1;
            f2 += g2;
            f[3 * j] -= g0;
            f[3 * j + 1] -= g1;
            f[3 * j + 2] -= g2;
            const double c0 = n1 * ft2 - n2 * ft1, c1 = n2 * ft0 - n0 * ft2;
            const double c2 = n0 * ft1 - n1 * ft0;
            t0 += li * c0;
            t1 += li * c1;
            t2 += li * c2;
            tq[3 * j] += lj * c0;
            tq[3 * j + 1] += lj * c1;
            tq[3 * j + 2] += lj * c2;
            const double ov = delta * fmax(inv2r[i], inv2r[j]);
            mo = fmax(mo, ov);
            maxov[j] = fmax(maxov[j], ov);
        }
        f[3 * i] += f0;
        f[3 * i + 1] += f1;
        f[3 * i + 2] += f2;
        tq[3 * i] += t0;
        tq[3 * i + 1] += t1;
        tq[3 * i + 2] += t2;
        maxov[i] = mo;
    }
}

void friction_pass(int64_t n, const double *x, const double *v, const double *w,
                   const double *r, const double *inv2r, const int64_t *hstart,
                   const int64_t *hnbr, const double *damp, double kn, double kt_ratio,
                   double mu, double dt, const int64_t *chunk, const int64_t *groups,
                   int64_t n_tasks, double *hist, uint8_t *valid, double *f, double *tq,
                   double *maxov)
{
    memset(f, 0, 3 * n * sizeof(double));
    memset(tq, 0, 3 * n * sizeof(double));
    memset(maxov, 0, n * sizeof(double));
    for (int phase = 0; phase < 2; phase++)
        for (int64_t t = 0; t < n_tasks; t++)
            for (int64_t k = groups[phase * (n_tasks + 1) + t];
                 k < groups[phase * (n_tasks + 1) + t + 1]; k++) {
                const int64_t c = 2 * k + phase;
                rows(chunk[c], chunk[c + 1], x, v, w, r, inv2r, hstart, hnbr, damp, kn,
                     kt_ratio, mu, dt, hist, valid, f, tq, maxov);
            }
}
