/* Eigenvalues of a stack of small real matrices: the closed loops' verdicts of the linear
 * analysis (hcsynth.analysis.eigen). Host-side tool code, not firmware.
 *
 * Each matrix: balanced by powers of two (exact), reduced to upper Hessenberg form by
 * Householder reflections, then the Francis double-shift QR iteration with the deflation
 * test, the shifts and the exceptional shifts of LAPACK's DLAHQR (eigenvalues only) and the
 * 2 x 2 blocks' eigenvalues as LAPACK's DLANV2 computes them (LAPACK 3.12, modified BSD
 * licence: the algorithms, rewritten here for one matrix in a fixed workspace without BLAS
 * calls). A matrix whose iteration does not converge within DLAHQR's bound is flagged
 * (status 1) and left to the caller. */
#include <math.h>
#include <float.h>

#define HCSYNTH_EIG_MAX 96 /* the largest order handled (the caller takes larger ones elsewhere) */

typedef struct {
    double a[HCSYNTH_EIG_MAX * HCSYNTH_EIG_MAX];
} hcsynth_eig_work;

#define H(i, j) (w->a[(i) * n + (j)]) /* row-major, 0-based */

static double hcsynth_sign(double a, double b) /* |a| with the sign of b (Fortran SIGN) */
{
    return (b >= 0.0) ? fabs(a) : -fabs(a);
}

/* Parlett and Reinsch's balancing (EISPACK's BALANC, radix 2): row i / f and column i * f,
 * f a power of two (exact), until no sweep changes a row and column's norms by 5 % (rows or
 * columns of zeros off the diagonal are left as they are). */
static void hcsynth_balance(hcsynth_eig_work *w, int n)
{
    int done = 0, sweeps = 0;
    while (!done && sweeps < 100) {
        int i;
        done = 1;
        ++sweeps;
        for (i = 0; i < n; ++i) {
            double c = 0.0, r = 0.0, f = 1.0, g, s;
            int j, steps = 0;
            for (j = 0; j < n; ++j) {
                if (j != i) {
                    c += fabs(H(j, i));
                    r += fabs(H(i, j));
                }
            }
            if (c == 0.0 || r == 0.0) {
                continue;
            }
            g = r / 2.0;
            s = c + r;
            while (c < g && steps < 1000) { /* (bounded: the exponent range) */
                f *= 2.0;
                c *= 4.0;
                ++steps;
            }
            g = r * 2.0;
            while (c >= g && steps < 2000) {
                f /= 2.0;
                c /= 4.0;
                ++steps;
            }
            if ((c + r) / f < 0.95 * s) {
                done = 0;
                g = 1.0 / f;
                for (j = 0; j < n; ++j) {
                    H(i, j) *= g;
                }
                for (j = 0; j < n; ++j) {
                    H(j, i) *= f;
                }
            }
        }
    }
}

/* DLARFG: the reflector I - tau v v^T (v[0] = 1) with (I - tau v v^T) [alpha; x] = [beta; 0];
 * returns tau, overwrites alpha with beta and x with v[1..]. */
static double hcsynth_reflector(int m, double *alpha, double *x)
{
    double big = 0.0, xnorm, beta, tau;
    int j;
    if (m <= 1) {
        return 0.0;
    }
    for (j = 0; j < m - 1; ++j) {
        big = fmax(big, fabs(x[j]));
    }
    if (big == 0.0) {
        return 0.0;
    }
    big = fmax(big, fabs(*alpha));
    if (big > 1e-150 && big < 1e150) { /* no square below underflow or above overflow */
        double ssq = *alpha * *alpha;
        for (j = 0; j < m - 1; ++j) {
            ssq += x[j] * x[j];
        }
        xnorm = sqrt(ssq); /* here the norm of [alpha; x] */
    } else { /* scaled by the largest entry */
        double ssq = (*alpha / big) * (*alpha / big);
        for (j = 0; j < m - 1; ++j) {
            ssq += (x[j] / big) * (x[j] / big);
        }
        xnorm = big * sqrt(ssq);
    }
    beta = -hcsynth_sign(xnorm, *alpha);
    tau = (beta - *alpha) / beta;
    {
        const double g = 1.0 / (*alpha - beta);
        for (j = 0; j < m - 1; ++j) {
            x[j] *= g;
        }
    }
    *alpha = beta;
    return tau;
}

/* Upper Hessenberg form by Householder reflections from both sides (DGEHD2). */
static void hcsynth_hessenberg(hcsynth_eig_work *w, int n)
{
    double v[HCSYNTH_EIG_MAX];
    int k, i, j;
    for (k = 0; k + 2 < n; ++k) {
        const int m = n - k - 1; /* rows k+1 .. n-1 */
        double alpha = H(k + 1, k), tau;
        for (i = 1; i < m; ++i) {
            v[i] = H(k + 1 + i, k);
        }
        tau = hcsynth_reflector(m, &alpha, v + 1);
        v[0] = 1.0;
        H(k + 1, k) = alpha;
        for (i = 1; i < m; ++i) {
            H(k + 1 + i, k) = 0.0;
        }
        if (tau == 0.0) {
            continue;
        }
        for (i = 0; i < n; ++i) { /* from the right: every row, columns k+1.. */
            double sum = 0.0;
            for (j = 0; j < m; ++j) {
                sum += H(i, k + 1 + j) * v[j];
            }
            sum *= tau;
            for (j = 0; j < m; ++j) {
                H(i, k + 1 + j) -= sum * v[j];
            }
        }
        for (j = k + 1; j < n; ++j) { /* then from the left: rows k+1.., columns k+1.. */
            double sum = 0.0;
            for (i = 0; i < m; ++i) {
                sum += v[i] * H(k + 1 + i, j);
            }
            sum *= tau;
            for (i = 0; i < m; ++i) {
                H(k + 1 + i, j) -= sum * v[i];
            }
        }
    }
}

/* DLANV2's eigenvalues of the 2 x 2 block [a b; c d]. */
static void hcsynth_block(double a, double b, double c, double d, double *r1, double *i1, double *r2, double *i2)
{
    const double eps = DBL_EPSILON;
    if (c == 0.0) {
        /* upper triangular already */
    } else if (b == 0.0) { /* swap rows and columns */
        const double t = d;
        d = a;
        a = t;
        b = -c;
        c = 0.0;
    } else if ((a - d) == 0.0 && hcsynth_sign(1.0, b) != hcsynth_sign(1.0, c)) {
        /* a complex pair in standard form */
    } else {
        double temp = a - d, p = 0.5 * temp;
        const double bcmax = fmax(fabs(b), fabs(c));
        const double bcmis = fmin(fabs(b), fabs(c)) * hcsynth_sign(1.0, b) * hcsynth_sign(1.0, c);
        double scale = fmax(fabs(p), bcmax);
        double z = (p / scale) * p + (bcmax / scale) * bcmis;
        if (z >= 4.0 * eps) { /* real eigenvalues */
            z = p + hcsynth_sign(sqrt(scale) * sqrt(z), p);
            a = d + z;
            d = d - (bcmax / z) * bcmis;
            b = b - c;
            c = 0.0;
        } else { /* complex, or real and (almost) equal: make the diagonal equal */
            const double sigma = b + c;
            const double tau = hypot(sigma, temp);
            const double cs = sqrt(0.5 * (1.0 + fabs(sigma) / tau));
            const double sn = -(p / (tau * cs)) * hcsynth_sign(1.0, sigma);
            const double aa = a * cs + b * sn, bb = -a * sn + b * cs, cc = c * cs + d * sn, dd = -c * sn + d * cs;
            a = aa * cs + cc * sn;
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            d = -bb * sn + dd * cs;
            temp = 0.5 * (a + d);
            a = temp;
            d = temp;
            if (c != 0.0) {
                if (b != 0.0) {
                    if (hcsynth_sign(1.0, b) == hcsynth_sign(1.0, c)) { /* real: upper triangular */
                        const double sab = sqrt(fabs(b)), sac = sqrt(fabs(c));
                        p = hcsynth_sign(sab * sac, c);
                        a = temp + p;
                        d = temp - p;
                        b = b - c;
                        c = 0.0;
                    }
                } else {
                    b = -c;
                    c = 0.0;
                }
            }
        }
    }
    *r1 = a;
    *r2 = d;
    if (c == 0.0) {
        *i1 = 0.0;
        *i2 = 0.0;
    } else {
        *i1 = sqrt(fabs(b)) * sqrt(fabs(c));
        *i2 = -*i1;
    }
}

/* DLAHQR (WANTT = WANTZ = false, ILO = 1, IHI = n): the eigenvalues of the Hessenberg matrix
 * in w into wr, wi; 0, or 1 when the iteration did not converge. */
static int hcsynth_hqr(hcsynth_eig_work *w, int n, double *wr, double *wi)
{
    const double ulp = DBL_EPSILON, safmin = DBL_MIN;
    const double smlnum = safmin * ((double)n / ulp);
    const double dat1 = 0.75, dat2 = -0.4375;
    const int kexsh = 10, itmax = 30 * (n > 10 ? n : 10);
    int i = n - 1, kdefl = 0, j;
    if (n == 1) {
        wr[0] = H(0, 0);
        wi[0] = 0.0;
        return 0;
    }
    for (j = 0; j + 3 < n; ++j) { /* clear out the trash below the subdiagonal */
        H(j + 2, j) = 0.0;
        H(j + 3, j) = 0.0;
    }
    if (n >= 3) {
        H(n - 1, n - 3) = 0.0;
    }
    while (i >= 0) {
        int l = 0, its, converged = 0;
        for (its = 0; its <= itmax; ++its) {
            int k, m, i1, i2;
            double h11, h12, h21, h22, s, rt1r, rt1i, rt2r, rt2i, v[3];
            for (k = i; k > l; --k) { /* a single small subdiagonal element */
                double tst;
                if (fabs(H(k, k - 1)) <= smlnum) {
                    break;
                }
                tst = fabs(H(k - 1, k - 1)) + fabs(H(k, k));
                if (tst == 0.0) {
                    if (k - 2 >= 0) {
                        tst += fabs(H(k - 1, k - 2));
                    }
                    if (k + 1 <= n - 1) {
                        tst += fabs(H(k + 1, k));
                    }
                }
                if (fabs(H(k, k - 1)) <= ulp * tst) { /* Ahues and Tisseur's conservative test */
                    const double ab = fmax(fabs(H(k, k - 1)), fabs(H(k - 1, k)));
                    const double ba = fmin(fabs(H(k, k - 1)), fabs(H(k - 1, k)));
                    const double aa = fmax(fabs(H(k, k)), fabs(H(k - 1, k - 1) - H(k, k)));
                    const double bb = fmin(fabs(H(k, k)), fabs(H(k - 1, k - 1) - H(k, k)));
                    const double ss = aa + ab;
                    if (ba * (ab / ss) <= fmax(smlnum, ulp * (bb * (aa / ss)))) {
                        break;
                    }
                }
            }
            l = k;
            if (l > 0) {
                H(l, l - 1) = 0.0;
            }
            if (l >= i - 1) { /* a block of order 1 or 2 has split off */
                converged = 1;
                break;
            }
            ++kdefl;
            i1 = l;
            i2 = i;
            if (kdefl % (2 * kexsh) == 0) { /* exceptional shift */
                s = fabs(H(i, i - 1)) + fabs(H(i - 1, i - 2));
                h11 = dat1 * s + H(i, i);
                h12 = dat2 * s;
                h21 = s;
                h22 = h11;
            } else if (kdefl % kexsh == 0) {
                s = fabs(H(l + 1, l)) + fabs(H(l + 2, l + 1));
                h11 = dat1 * s + H(l, l);
                h12 = dat2 * s;
                h21 = s;
                h22 = h11;
            } else { /* Francis' double shift */
                h11 = H(i - 1, i - 1);
                h21 = H(i, i - 1);
                h12 = H(i - 1, i);
                h22 = H(i, i);
            }
            s = fabs(h11) + fabs(h12) + fabs(h21) + fabs(h22);
            if (s == 0.0) {
                rt1r = 0.0;
                rt1i = 0.0;
                rt2r = 0.0;
                rt2i = 0.0;
            } else {
                double tr, det, rtdisc;
                h11 /= s;
                h21 /= s;
                h12 /= s;
                h22 /= s;
                tr = (h11 + h22) / 2.0;
                det = (h11 - tr) * (h22 - tr) - h12 * h21;
                rtdisc = sqrt(fabs(det));
                if (det >= 0.0) { /* a complex conjugate pair */
                    rt1r = tr * s;
                    rt2r = rt1r;
                    rt1i = rtdisc * s;
                    rt2i = -rt1i;
                } else { /* real: the one nearer h22, twice */
                    rt1r = tr + rtdisc;
                    rt2r = tr - rtdisc;
                    if (fabs(rt1r - h22) <= fabs(rt2r - h22)) {
                        rt1r *= s;
                        rt2r = rt1r;
                    } else {
                        rt2r *= s;
                        rt1r = rt2r;
                    }
                    rt1i = 0.0;
                    rt2i = 0.0;
                }
            }
            for (m = i - 2; m >= l; --m) { /* two consecutive small subdiagonal elements */
                double h21s = H(m + 1, m), h00, h01;
                s = fabs(H(m, m) - rt2r) + fabs(rt2i) + fabs(h21s);
                h21s = H(m + 1, m) / s;
                v[0] = h21s * H(m, m + 1) + (H(m, m) - rt1r) * ((H(m, m) - rt2r) / s) - rt1i * (rt2i / s);
                v[1] = h21s * (H(m, m) + H(m + 1, m + 1) - rt1r - rt2r);
                v[2] = h21s * H(m + 2, m + 1);
                s = fabs(v[0]) + fabs(v[1]) + fabs(v[2]);
                v[0] /= s;
                v[1] /= s;
                v[2] /= s;
                if (m == l) {
                    break;
                }
                h00 = fabs(H(m, m - 1)) * (fabs(v[1]) + fabs(v[2]));
                h01 = fabs(v[0]) * (fabs(H(m - 1, m - 1)) + fabs(H(m, m)) + fabs(H(m + 1, m + 1)));
                if (h00 <= ulp * h01) {
                    break;
                }
            }
            for (k = m; k <= i - 1; ++k) { /* the double-shift QR step */
                const int nr = (i - k + 1) < 3 ? (i - k + 1) : 3;
                double t1, v2, t2;
                int jj;
                if (k > m) {
                    v[0] = H(k, k - 1);
                    v[1] = H(k + 1, k - 1);
                    if (nr == 3) {
                        v[2] = H(k + 2, k - 1);
                    }
                }
                t1 = hcsynth_reflector(nr, &v[0], &v[1]);
                if (k > m) {
                    H(k, k - 1) = v[0];
                    H(k + 1, k - 1) = 0.0;
                    if (k < i - 1) {
                        H(k + 2, k - 1) = 0.0;
                    }
                } else if (m > l) {
                    H(k, k - 1) = H(k, k - 1) * (1.0 - t1);
                }
                v2 = v[1];
                t2 = t1 * v2;
                if (nr == 3) {
                    const double v3 = v[2], t3 = t1 * v3;
                    const int top = (k + 3 < i) ? k + 3 : i;
                    for (jj = k; jj <= i2; ++jj) {
                        const double sum = H(k, jj) + v2 * H(k + 1, jj) + v3 * H(k + 2, jj);
                        H(k, jj) -= sum * t1;
                        H(k + 1, jj) -= sum * t2;
                        H(k + 2, jj) -= sum * t3;
                    }
                    for (jj = i1; jj <= top; ++jj) {
                        const double sum = H(jj, k) + v2 * H(jj, k + 1) + v3 * H(jj, k + 2);
                        H(jj, k) -= sum * t1;
                        H(jj, k + 1) -= sum * t2;
                        H(jj, k + 2) -= sum * t3;
                    }
                } else if (nr == 2) {
                    for (jj = k; jj <= i2; ++jj) {
                        const double sum = H(k, jj) + v2 * H(k + 1, jj);
                        H(k, jj) -= sum * t1;
                        H(k + 1, jj) -= sum * t2;
                    }
                    for (jj = i1; jj <= i; ++jj) {
                        const double sum = H(jj, k) + v2 * H(jj, k + 1);
                        H(jj, k) -= sum * t1;
                        H(jj, k + 1) -= sum * t2;
                    }
                }
            }
        }
        if (!converged) {
            return 1;
        }
        if (l == i) { /* one eigenvalue */
            wr[i] = H(i, i);
            wi[i] = 0.0;
        } else { /* a pair: the 2 x 2 block's */
            hcsynth_block(H(i - 1, i - 1), H(i - 1, i), H(i, i - 1), H(i, i), &wr[i - 1], &wi[i - 1], &wr[i], &wi[i]);
        }
        kdefl = 0;
        i = l - 1;
    }
    return 0;
}

/* The eigenvalues of N row-major n x n matrices A (finite entries) into wr, wi (N x n);
 * status[q] 0, or 1 where the iteration did not converge, a result is not finite or n is out of range (wr, wi
 * undefined there). Returns the number of matrices with status 1. */
long hcsynth_eigenvalues(long N, int n, const double *A, double *wr, double *wi, int *status)
{
    hcsynth_eig_work w;
    long q, bad = 0;
    int j;
    for (q = 0; q < N; ++q) {
        if (n < 1 || n > HCSYNTH_EIG_MAX) {
            status[q] = 1;
            ++bad;
            continue;
        }
        for (j = 0; j < n * n; ++j) {
            w.a[j] = A[q * n * n + j];
        }
        hcsynth_balance(&w, n);
        hcsynth_hessenberg(&w, n);
        status[q] = hcsynth_hqr(&w, n, wr + q * n, wi + q * n);
        for (j = 0; j < n && status[q] == 0; ++j) { /* an overflow on the way: the caller's */
            if (!(wr[q * n + j] - wr[q * n + j] == 0.0) || !(wi[q * n + j] - wi[q * n + j] == 0.0)) {
                status[q] = 1;
            }
        }
        bad += status[q];
    }
    return bad;
}
