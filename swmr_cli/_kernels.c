/*
 * _kernels: compiled numerics of the planner's step, outside the solver (optional).
 *
 * Each function here is the compiled twin of a Python function that stays the reference and
 * the fallback (swmr_cli/kernels.py says which; the package works without this module):
 *
 *   rollout      motion._rollout_small: the SE(2) (or Euler) rollout of a twist sequence;
 *   decision     program.iteration.decision_vector, exact prediction: x = (nu, e);
 *   relinearise  program.iteration.relinearise's numbers: the dynamics rows of A and b
 *                linearised about an iterate (motion._linearised_small inside);
 *   finite_sum   is_feasible's first test: numpy's sum of the plan is finite;
 *   steer_ok     planner.feasibility.is_feasible's steering cones (eq. 12) from the wheel
 *                velocities Z, with the stopped-wheel rule of _only_stopped_fail;
 *   max_hypot    the largest wheel speed (constraints/wheel_speed.py's satisfied);
 *   within       planner.states.check_window's physical bounds;
 *   first_changed errors.Inputs.changed: which guarded input a plugin changed in place;
 *   wedge_qp     planner.starts.wedge._wedge_qp: the QP over the wedge, by its candidates.
 *
 * Same numbers as the Python: every formula is evaluated in the order the Python writes it
 * (Python floats and numpy's element-wise operations are IEEE double operations, one
 * rounding each), with the same libm (sin, cos, hypot), and built with -ffp-contract=off
 * (setup.py) so that no multiply-add is fused. rollout, decision and relinearise therefore
 * give the Python's results bit for bit, and so does wedge_qp (its Python twin writes every
 * product as element-wise operations in a fixed order, never a matmul). steer_ok evaluates the products (R_i a)'b with two
 * roundings per dot product where numpy's matmul (BLAS) may fuse them: the products agree
 * to about 1e-16 relative, so the verdict can differ only for a product within rounding of
 * zero (tests/test_kernels.py).
 *
 * Inputs are C-contiguous float64 buffers (int64 for positions), checked for size; anything
 * else raises ValueError or TypeError and the Python wrapper falls back. No numpy headers:
 * the buffer protocol only, so numpy is not a build dependency. Nothing here keeps state or
 * calls back into Python.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef Py_ssize_t idx;

/* -- buffers ------------------------------------------------------------------------------ */

/* A C-contiguous buffer of float64 ("d") or int64 ("q"/"l", 8 bytes) of exactly len items
 * (len < 0: any length, returned in *got). */
static int get_buffer(PyObject *obj, Py_buffer *view, idx len, int is_float, int writable,
                      const char *name, idx *got) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) != 0) return 0;
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    int ok = is_float ? strcmp(fmt, "d") == 0 : (strcmp(fmt, "q") == 0 || strcmp(fmt, "l") == 0);
    idx items = view->len / 8;
    if (!ok || view->itemsize != 8 || (len >= 0 && items != len)) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd %s values", name, len,
                     is_float ? "float64" : "int64");
        PyBuffer_Release(view);
        return 0;
    }
    if (got) *got = items;
    return 1;
}

/* -- the motion model (motion.py) -------------------------------------------------------- */

/* motion._arc1: a = sin t / t, b = (1 - cos t) / t = 2 sin^2(t/2) / t. */
static void arc1(double t, double *a, double *b) {
    if (t == 0.0) {
        *a = 1.0;
        *b = 0.0;
        return;
    }
    if (!isfinite(t)) {
        *a = NAN;
        *b = NAN;
        return;
    }
    double half = sin(0.5 * t);
    *a = sin(t) / t;
    *b = 2.0 * half * half / t;
}

/* motion._arc_slope1: (da/dt, db/dt), the series below |t| < 0.05 (motion._SLOPE_SERIES). */
static void arc_slope1(double t, double *da, double *db) {
    if (fabs(t) < 0.05) {
        double u = t * t;
        *da = t * (-1.0 / 3.0 + u * (1.0 / 30.0 + u * (-1.0 / 840.0 + u / 45360.0)));
        *db = 0.5 + u * (-1.0 / 8.0 + u * (1.0 / 144.0 - u / 5760.0));
        return;
    }
    double c = cos(t), s = sin(t);
    double half = sin(0.5 * t);
    double t2 = t * t;
    *da = (t * c - s) / t2;
    *db = (t * s - 2.0 * half * half) / t2;
}

/* motion._rollout_small: poses after each of the L twists nus (L x 3), from pose0, into out
 * (L x 3). Returns 0, or 1 where Python's math.cos would raise (an infinite heading: the
 * Python then takes numpy's path, so the caller must too). */
static int rollout_core(const double *pose0, const double *nus, idx L, double tau, int exact,
                        double *out) {
    double x0 = pose0[0], y0 = pose0[1], psi0 = pose0[2];
    double dx = 0.0, dy = 0.0, turned = 0.0;
    for (idx l = 0; l < L; l++) {
        double vx = nus[3 * l], vy = nus[3 * l + 1], om = nus[3 * l + 2];
        double psi = psi0 + tau * turned;
        if (isinf(psi)) return 1;
        if (exact) {
            double a, b;
            arc1(om * tau, &a, &b);
            double wx = a * vx - b * vy, wy = b * vx + a * vy;
            vx = wx;
            vy = wy;
        }
        double c = cos(psi), s = sin(psi);
        dx += tau * (c * vx - s * vy);
        dy += tau * (s * vx + c * vy);
        turned += om;
        out[3 * l] = x0 + dx;
        out[3 * l + 1] = y0 + dy;
        out[3 * l + 2] = psi0 + tau * turned;
    }
    return 0;
}

/* rollout(out, pose0, nus, tau, exact) -> bool: motion._rollout_small into out (L x 3);
 * False (out partly written) where the Python would take numpy's path instead. */
static PyObject *k_rollout(PyObject *self, PyObject *args) {
    PyObject *po, *pp, *pn;
    double tau;
    int exact;
    if (!PyArg_ParseTuple(args, "OOOdp", &po, &pp, &pn, &tau, &exact)) return NULL;
    Py_buffer vo, vp, vn;
    idx n3;
    if (!get_buffer(pn, &vn, -1, 1, 0, "nus", &n3)) return NULL;
    if (n3 % 3) {
        PyBuffer_Release(&vn);
        PyErr_SetString(PyExc_ValueError, "nus: expected rows of 3");
        return NULL;
    }
    if (!get_buffer(pp, &vp, 3, 1, 0, "pose0", NULL)) {
        PyBuffer_Release(&vn);
        return NULL;
    }
    if (!get_buffer(po, &vo, n3, 1, 1, "out", NULL)) {
        PyBuffer_Release(&vn);
        PyBuffer_Release(&vp);
        return NULL;
    }
    int fallback = rollout_core(vp.buf, vn.buf, n3 / 3, tau, exact, vo.buf);
    PyBuffer_Release(&vo);
    PyBuffer_Release(&vp);
    PyBuffer_Release(&vn);
    return PyBool_FromLong(!fallback);
}

/* decision(x, pose0, nu0, nu, reference, tau, exact) -> bool: decision_vector with the
 * exact prediction into x (6K): x = (nu^1..nu^K, rollout(pose0, nu^0..nu^(K-1)) -
 * xi_r^1..xi_r^K); False (x not written) where the Python would take numpy's path. K is at
 * most 64 (the caller's limit is motion.SMALL). */
static PyObject *k_decision(PyObject *self, PyObject *args) {
    PyObject *px, *pp, *p0, *pn, *pr;
    double tau;
    int exact;
    if (!PyArg_ParseTuple(args, "OOOOOdp", &px, &pp, &p0, &pn, &pr, &tau, &exact)) return NULL;
    Py_buffer vx, vp, v0, vn, vr;
    idx n3;
    if (!get_buffer(pn, &vn, -1, 1, 0, "nu", &n3)) return NULL;
    idx K = n3 / 3;
    if (n3 % 3 || K < 1 || K > 64) {
        PyBuffer_Release(&vn);
        PyErr_SetString(PyExc_ValueError, "nu: expected 1..64 rows of 3");
        return NULL;
    }
    int got = 0;
    if (get_buffer(pp, &vp, 3, 1, 0, "pose0", NULL)) {
        got = 1;
        if (get_buffer(p0, &v0, 3, 1, 0, "nu0", NULL)) {
            got = 2;
            if (get_buffer(pr, &vr, 3 * (K + 1), 1, 0, "reference", NULL)) {
                got = 3;
                if (get_buffer(px, &vx, 6 * K, 1, 1, "x", NULL)) got = 4;
            }
        }
    }
    int fallback = 0;
    if (got == 4) {
        const double *nu = vn.buf, *nu0 = v0.buf, *ref = vr.buf;
        double *x = vx.buf;
        double nus[3 * 64], poses[3 * 64];
        memcpy(nus, nu0, 3 * sizeof(double));
        memcpy(nus + 3, nu, (size_t)(3 * (K - 1)) * sizeof(double));
        fallback = rollout_core(vp.buf, nus, K, tau, exact, poses);
        if (!fallback) {
            memcpy(x, nu, (size_t)(3 * K) * sizeof(double));
            for (idx i = 0; i < 3 * K; i++) x[3 * K + i] = poses[i] - ref[3 + i];
        }
        PyBuffer_Release(&vx);
    }
    if (got >= 3) PyBuffer_Release(&vr);
    if (got >= 2) PyBuffer_Release(&v0);
    if (got >= 1) PyBuffer_Release(&vp);
    PyBuffer_Release(&vn);
    if (got < 4) return NULL;
    return PyBool_FromLong(!fallback);
}

/* relinearise(A_data, b, rot_pos, om_pos, psi_pos, pose0, nu0, nu_hat, reference, tau,
 * exact): program.iteration.relinearise's numbers written in place into A_data and b (which
 * the caller copied), for K >= 2 and K - 1 at most 64:
 *
 *   headings psi^k = psi_0 + tau * cumsum(omega^0, omega-hat^1..omega-hat^(K-2));
 *   per moved velocity k (nu-hat^1..nu-hat^(K-1)) motion._linearised_small's p, q, J_om, F;
 *   A[rot_pos[k]] = -(p, -q, q, p), A[om_pos[k]] = -J_om, A[psi_pos[k]] = -(-F_y, F_x);
 *   b[3 + 3k + i] += J_psi_i * (psi_r^(k+1) - psi^k) - J_om_i * omega-hat^(k+1), i = x, y.
 *
 * Every position is checked inside A_data before anything is written. Returns True, or
 * False where Python's math would raise (an infinite heading or turn: the Python then takes
 * numpy's path, and so must the caller); A_data and b are then partly written. */
static PyObject *k_relinearise(PyObject *self, PyObject *args) {
    PyObject *pA, *pb, *prot, *pom, *ppsi, *pp, *p0, *pn, *pr;
    double tau;
    int exact;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOdp", &pA, &pb, &prot, &pom, &ppsi, &pp, &p0, &pn, &pr,
                          &tau, &exact))
        return NULL;
    Py_buffer v[9];
    int got = 0, fallback = 0;
    idx n3, nA;
    PyObject *objs[9] = {pn, pp, p0, pA, pb, pr, prot, pom, ppsi};
    int ok = get_buffer(pn, &v[0], -1, 1, 0, "nu_hat", &n3);
    if (ok) got = 1;
    idx K = n3 / 3;
    if (ok && (n3 % 3 || K < 2 || K > 65)) {
        PyErr_SetString(PyExc_ValueError, "nu_hat: expected 2..65 rows of 3");
        ok = 0;
    }
    const idx lens[9] = {n3, 3, 3, -1, 3 * K, 3 * (K + 1), 4 * (K - 1), 2 * (K - 1), 2 * (K - 1)};
    const int flt[9] = {1, 1, 1, 1, 1, 1, 0, 0, 0};
    const int wr[9] = {0, 0, 0, 1, 1, 0, 0, 0, 0};
    static const char *names[9] = {"nu_hat", "pose0", "nu0", "A_data", "b",
                                   "reference", "rot_pos", "om_pos", "psi_pos"};
    for (int i = 1; ok && i < 9; i++) {
        idx items;
        if (i == 4) {  /* b: at least the dynamics rows */
            ok = get_buffer(objs[i], &v[i], -1, 1, 1, names[i], &items);
            if (ok) {
                got = i + 1;
                if (items < 3 * K) {
                    PyErr_SetString(PyExc_ValueError, "b: shorter than the dynamics rows");
                    ok = 0;
                }
            }
            continue;
        }
        ok = get_buffer(objs[i], &v[i], lens[i], flt[i], wr[i], names[i], i == 3 ? &nA : NULL);
        if (ok) got = i + 1;
    }
    if (ok) {
        const int64_t *pos[3] = {v[6].buf, v[7].buf, v[8].buf};
        const idx count[3] = {4 * (K - 1), 2 * (K - 1), 2 * (K - 1)};
        for (int j = 0; ok && j < 3; j++)
            for (idx i = 0; i < count[j]; i++)
                if (pos[j][i] < 0 || pos[j][i] >= nA) {
                    PyErr_SetString(PyExc_ValueError, "a position outside A_data");
                    ok = 0;
                    break;
                }
    }
    if (ok) {
        const double *nu = v[0].buf, *pose0 = v[1].buf, *nu0 = v[2].buf, *ref = v[5].buf;
        double *A = v[3].buf, *b = v[4].buf;
        const int64_t *rot = v[6].buf, *omp = v[7].buf, *psip = v[8].buf;
        double cum = 0.0;
        for (idx k = 0; k < K - 1; k++) {
            /* np.cumsum: the first sum is the first term itself (its sign of zero kept) */
            double turn = k == 0 ? nu0[2] : nu[3 * (k - 1) + 2];
            cum = k == 0 ? turn : cum + turn;
            double psi = pose0[2] + tau * cum;
            double vx = nu[3 * k], vy = nu[3 * k + 1], om = nu[3 * k + 2];
            if (isinf(psi) || (exact && isinf(om * tau))) {
                fallback = 1;
                break;
            }
            double c = cos(psi), s = sin(psi);
            double jx = 0.0, jy = 0.0, p, q;
            if (exact) {
                double t = om * tau, a, bb, da, db;
                arc1(t, &a, &bb);
                arc_slope1(t, &da, &db);
                p = tau * (c * a - s * bb);
                q = tau * (s * a + c * bb);
                double dwx = da * vx - db * vy, dwy = db * vx + da * vy;
                jx = tau * tau * (c * dwx - s * dwy);
                jy = tau * tau * (s * dwx + c * dwy);
            } else {
                p = tau * c;
                q = tau * s;
            }
            double fx = p * vx - q * vy, fy = q * vx + p * vy;
            A[rot[4 * k]] = -p;
            A[rot[4 * k + 1]] = -(-q);
            A[rot[4 * k + 2]] = -q;
            A[rot[4 * k + 3]] = -p;
            A[omp[2 * k]] = -jx;
            A[omp[2 * k + 1]] = -jy;
            A[psip[2 * k]] = -(-fy);
            A[psip[2 * k + 1]] = -fx;
            double d = ref[3 * (k + 1) + 2] - psi;
            double *row = b + 3 + 3 * k;
            row[0] = row[0] + (-fy * d - jx * om);
            row[1] = row[1] + (fx * d - jy * om);
        }
    }
    for (int i = got - 1; i >= 0; i--) PyBuffer_Release(&v[i]);
    if (!ok) return NULL;
    return PyBool_FromLong(!fallback);
}

/* -- the exact check's steering cones (planner/feasibility.py) ---------------------------- */

/* numpy's pairwise summation of float64 (numpy/_core/src/umath/loops_utils.h.src,
 * pairwise_sum), so that an overflow to inf happens exactly where numpy's sum has one. */
static double pairwise_sum(const double *a, idx n) {
    if (n < 8) {
        double res = -0.0;  /* numpy starts from -0.0 (keeps -0.0 + -0.0) */
        for (idx i = 0; i < n; i++) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; j++) r[j] = a[j];
        idx i;
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    }
    idx n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

/* finite_sum(v) -> bool: numpy's np.add.reduce(v, axis=None) of a C-contiguous float64 array
 * is finite (so every entry is, and their sum does not overflow). */
static PyObject *k_finite_sum(PyObject *self, PyObject *arg) {
    Py_buffer v;
    idx n;
    if (!get_buffer(arg, &v, -1, 1, 0, "v", &n)) return NULL;
    double sum = pairwise_sum(v.buf, n);
    PyBuffer_Release(&v);
    return PyBool_FromLong(isfinite(sum));
}


/* steer_ok(Z, directions, RR, reversible, stop_speed) -> bool: every step of every wheel
 * meets the steering cones of eq. (12), (R_i a)'b >= 0 for i = 1, 2 (a the heading or
 * velocity before the step: directions at step 1, else Z of the step before; b = Z), with
 * RR = [R_1' R_2'] (2 x 4, the check's margin in it). Reversible: both products <= 0 pass
 * too (the cone about -a). A failing product is forgiven when its wheel is stopped at either
 * end of the step (speed <= stop_speed), unless some product is not finite. */
static PyObject *k_steer_ok(PyObject *self, PyObject *args) {
    PyObject *pz, *pd, *pR;
    int reversible;
    double stop;
    if (!PyArg_ParseTuple(args, "OOOpd", &pz, &pd, &pR, &reversible, &stop)) return NULL;
    Py_buffer vz, vd, vR;
    idx nz, nd;
    if (!get_buffer(pd, &vd, -1, 1, 0, "directions", &nd)) return NULL;
    if (!get_buffer(pz, &vz, -1, 1, 0, "Z", &nz)) {
        PyBuffer_Release(&vd);
        return NULL;
    }
    if (nd % 2 || nd == 0 || nz % nd) {
        PyBuffer_Release(&vd);
        PyBuffer_Release(&vz);
        PyErr_SetString(PyExc_ValueError, "Z: expected K x N x 2 for directions N x 2");
        return NULL;
    }
    if (!get_buffer(pR, &vR, 8, 1, 0, "RR", NULL)) {
        PyBuffer_Release(&vd);
        PyBuffer_Release(&vz);
        return NULL;
    }
    const double *Z = vz.buf, *D = vd.buf, *R = vR.buf;
    idx N = nd / 2, K = nz / nd;
    int negative = 0, nonfinite = 0, unforgiven = 0;
    for (idx k = 0; k < K; k++)
        for (idx n = 0; n < N; n++) {
            const double *a = k == 0 ? D + 2 * n : Z + 2 * ((k - 1) * N + n);
            const double *b = Z + 2 * (k * N + n);
            double pr[2];
            for (int i = 0; i < 2; i++) {  /* (a @ RR)[2i : 2i+2] . b */
                double rx = a[0] * R[2 * i] + a[1] * R[4 + 2 * i];
                double ry = a[0] * R[2 * i + 1] + a[1] * R[4 + 2 * i + 1];
                pr[i] = rx * b[0] + ry * b[1];
            }
            if (reversible && pr[0] <= 0.0 && pr[1] <= 0.0) {
                pr[0] = -pr[0];
                pr[1] = -pr[1];
            }
            for (int i = 0; i < 2; i++) {
                if (!isfinite(pr[i])) nonfinite = 1;
                if (!(pr[i] >= 0.0)) {
                    negative = 1;
                    if (!(hypot(b[0], b[1]) <= stop || hypot(a[0], a[1]) <= stop)) unforgiven = 1;
                }
            }
        }
    PyBuffer_Release(&vR);
    PyBuffer_Release(&vz);
    PyBuffer_Release(&vd);
    return PyBool_FromLong(!negative || (!nonfinite && !unforgiven));
}

/* -- small reductions --------------------------------------------------------------------- */

/* max_hypot(z) -> float: the largest hypot(x, y) over the rows (x, y) of z (..., 2), as
 * np.maximum.reduce(np.hypot(z[..., 0], z[..., 1]), axis=None) gives it: NaN when any is NaN,
 * ValueError for no rows (numpy's reduction has no identity there: the caller's numpy
 * path then raises its own error). */
static PyObject *k_max_hypot(PyObject *self, PyObject *arg) {
    Py_buffer v;
    idx n;
    if (!get_buffer(arg, &v, -1, 1, 0, "z", &n)) return NULL;
    if (n % 2 || n == 0) {
        PyBuffer_Release(&v);
        PyErr_SetString(PyExc_ValueError, "z: expected one or more rows of 2");
        return NULL;
    }
    const double *z = v.buf;
    double best = -INFINITY;
    for (idx i = 0; i < n; i += 2) {
        double h = hypot(z[i], z[i + 1]);
        if (isnan(h)) {
            best = h;
            break;
        }
        if (h > best) best = h;
    }
    PyBuffer_Release(&v);
    return PyFloat_FromDouble(best);
}

/* within(values, bounds) -> bool: |v| <= bound for every entry of values (..., B), bound by
 * the entry's last index (bounds has B entries); False for NaN, as (np.abs(v) <= bounds).all(). */
static PyObject *k_within(PyObject *self, PyObject *args) {
    PyObject *pv, *pb;
    if (!PyArg_ParseTuple(args, "OO", &pv, &pb)) return NULL;
    Py_buffer vv, vb;
    idx n, nb;
    if (!get_buffer(pb, &vb, -1, 1, 0, "bounds", &nb)) return NULL;
    if (!get_buffer(pv, &vv, -1, 1, 0, "values", &n)) {
        PyBuffer_Release(&vb);
        return NULL;
    }
    if (nb == 0 || n % nb || (vv.ndim > 0 && vv.shape[vv.ndim - 1] != nb)) {
        PyBuffer_Release(&vv);
        PyBuffer_Release(&vb);
        PyErr_SetString(PyExc_ValueError, "values: the last axis must match bounds");
        return NULL;
    }
    const double *v = vv.buf, *b = vb.buf;
    int ok = 1;
    for (idx i = 0; ok && i < n; i++) ok = fabs(v[i]) <= b[i % nb];
    PyBuffer_Release(&vv);
    PyBuffer_Release(&vb);
    return PyBool_FromLong(ok);
}

/* -- the plugin guard (errors.py) --------------------------------------------------------- */

/* Shape and bytes of two C-contiguous buffers are the same: 1, differ: 0, cannot tell (a
 * buffer that is not C-contiguous): -1 (with no error set). */
static int same(PyObject *x, PyObject *y) {
    Py_buffer a, b;
    if (PyObject_GetBuffer(x, &a, PyBUF_C_CONTIGUOUS) != 0) {
        PyErr_Clear();
        return -1;
    }
    if (PyObject_GetBuffer(y, &b, PyBUF_C_CONTIGUOUS) != 0) {
        PyErr_Clear();
        PyBuffer_Release(&a);
        return -1;
    }
    int eq = a.ndim == b.ndim && a.len == b.len;
    for (int d = 0; eq && d < a.ndim; d++) eq = a.shape[d] == b.shape[d];
    if (eq && a.len) eq = memcmp(a.buf, b.buf, (size_t)a.len) == 0;
    PyBuffer_Release(&b);
    PyBuffer_Release(&a);
    return eq;
}

/* first_changed(entries) -> int: the index of the first entry (name, x, y) of the list whose
 * x and y differ in shape or bytes, -1 when none does, -2 when an entry up to the first
 * difference cannot be compared here (not a C-contiguous buffer: the caller compares). */
static PyObject *k_first_changed(PyObject *self, PyObject *arg) {
    if (!PyList_Check(arg)) {
        PyErr_SetString(PyExc_TypeError, "entries: expected a list");
        return NULL;
    }
    idx n = PyList_GET_SIZE(arg);
    for (idx i = 0; i < n; i++) {
        PyObject *e = PyList_GET_ITEM(arg, i);
        if (!PyTuple_Check(e) || PyTuple_GET_SIZE(e) != 3) {
            PyErr_SetString(PyExc_TypeError, "entries: expected (name, x, y) tuples");
            return NULL;
        }
        int r = same(PyTuple_GET_ITEM(e, 1), PyTuple_GET_ITEM(e, 2));
        if (r < 0) return PyLong_FromLong(-2);
        if (!r) return PyLong_FromSsize_t(i);
    }
    return PyLong_FromLong(-1);
}

/* -- the wedge QP (planner/starts/wedge.py) ------------------------------------------------ */

/* Row-wise helpers in _wedge_qp's order: dot(a, b) = (a0 b0 + a1 b1) + a2 b2; apply(P, x)_i
 * = (P_i0 x0 + P_i1 x1) + P_i2 x2; cross as wedge._cross; norm3 = hypot(hypot(x0, x1), x2). */
static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void apply3(const double *P, const double *x, double *out) {
    for (int i = 0; i < 3; i++) out[i] = P[3 * i] * x[0] + P[3 * i + 1] * x[1] + P[3 * i + 2] * x[2];
}
static void cross3(const double *a, const double *b, double *out) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}
static double norm3(const double *x) { return hypot(hypot(x[0], x[1]), x[2]); }

/* One candidate x: 0 when it is not a point of the wedge (not finite, or a row's G_r x +
 * (1e-12 |G_r|) |x| < 0), 1 when it is (its cost 1/2 x'Px + q'x in *cost). */
static int wedge_candidate(const double *x, const double *P, const double *q, const double *G,
                           const double *norms, idx m, double *cost) {
    if (!(isfinite(x[0]) && isfinite(x[1]) && isfinite(x[2]))) return 0;
    double xn = norm3(x);
    for (idx r = 0; r < m; r++)
        if (!(dot3(x, G + 3 * r) + 1e-12 * norms[r] * xn >= 0.0)) return 0;
    double Px[3];
    apply3(P, x, Px);
    *cost = 0.5 * dot3(x, Px) + dot3(x, q);
    return 1;
}

/* wedge_qp(out, P, q, G, free) -> bool: _wedge_qp's minimiser into out (3,), False for its
 * None (a non-finite input, no candidate, or a NaN cost: numpy's argmin takes the first
 * NaN). P is 3 x 3, q (3,), G (m, 3), free (3,) or None. Candidates in the Python's order:
 * the apex, free, each nonzero row's plane, each pair's line where the planes meet; the
 * first of least cost wins (argmin's tie rule). */
static PyObject *k_wedge_qp(PyObject *self, PyObject *args) {
    PyObject *po, *pP, *pq, *pG, *pf;
    if (!PyArg_ParseTuple(args, "OOOOO", &po, &pP, &pq, &pG, &pf)) return NULL;
    Py_buffer vo, vP, vq, vG, vf;
    idx nG;
    int has_free = pf != Py_None;
    if (!get_buffer(po, &vo, 3, 1, 1, "out", NULL)) return NULL;
    if (!get_buffer(pP, &vP, 9, 1, 0, "P", NULL)) goto fail_o;
    if (!get_buffer(pq, &vq, 3, 1, 0, "q", NULL)) goto fail_P;
    if (!get_buffer(pG, &vG, -1, 1, 0, "G", &nG)) goto fail_q;
    if (nG % 3) {
        PyErr_SetString(PyExc_ValueError, "G: expected rows of 3");
        goto fail_G;
    }
    if (has_free && !get_buffer(pf, &vf, 3, 1, 0, "free", NULL)) goto fail_G;
    double *out = vo.buf;
    const double *P = vP.buf, *q = vq.buf, *G0 = vG.buf, *fr = has_free ? vf.buf : NULL;
    idx m0 = nG / 3;
    int finite = 1;
    for (int i = 0; i < 9; i++) finite = finite && isfinite(P[i]);
    for (int i = 0; i < 3; i++) finite = finite && isfinite(q[i]);
    for (idx i = 0; i < nG; i++) finite = finite && isfinite(G0[i]);
    int found = 0;
    double *G = NULL, *norms = NULL;
    if (finite) {
        G = malloc(sizeof(double) * (size_t)(3 * m0 + 1));
        norms = malloc(sizeof(double) * (size_t)(m0 + 1));
        if (!G || !norms) {
            free(G);
            free(norms);
            PyErr_NoMemory();
            goto fail_f;
        }
        idx m = 0;  /* rows with a nonzero norm: a zero row bounds nothing */
        for (idx r = 0; r < m0; r++) {
            double nr = norm3(G0 + 3 * r);
            if (nr > 0.0) {
                memcpy(G + 3 * m, G0 + 3 * r, 3 * sizeof(double));
                norms[m++] = nr;
            }
        }
        double best[3] = {0.0, 0.0, 0.0}, best_cost = 0.0, x[3], c;
        int nan_cost = 0;
        found = wedge_candidate(best, P, q, G, norms, m, &best_cost);
        if (found && isnan(best_cost)) nan_cost = 1;
#define WEDGE_TRY(X)                                                        \
    if (!nan_cost && wedge_candidate(X, P, q, G, norms, m, &c)) {           \
        if (isnan(c)) nan_cost = 1;                                         \
        else if (!found || c < best_cost) {                                 \
            memcpy(best, X, sizeof best);                                   \
            best_cost = c;                                                  \
            found = 1;                                                      \
        }                                                                   \
    }
        if (fr) {
            memcpy(x, fr, sizeof x);
            WEDGE_TRY(x)
        }
        for (idx r = 0; r < m; r++) {  /* the plane G_r x = 0: x = B y, B = (b1, b2) */
            double n[3], e[3] = {0.0, 0.0, 0.0}, b1[3], b2[3], Pb1[3], Pb2[3];
            for (int i = 0; i < 3; i++) n[i] = G[3 * r + i] / norms[r];
            int k = 0;  /* argmin |n_i|, the first of equals */
            for (int i = 1; i < 3; i++)
                if (fabs(n[i]) < fabs(n[k])) k = i;
            e[k] = 1.0;
            cross3(n, e, b1);
            double nb = norm3(b1);
            for (int i = 0; i < 3; i++) b1[i] /= nb;
            cross3(n, b1, b2);
            apply3(P, b1, Pb1);
            apply3(P, b2, Pb2);
            double M00 = dot3(b1, Pb1), M01 = dot3(b1, Pb2), M11 = dot3(b2, Pb2);
            double r0 = -dot3(b1, q), r1 = -dot3(b2, q);
            double det = M00 * M11 - M01 * M01;
            double y0 = (M11 * r0 - M01 * r1) / det, y1 = (M00 * r1 - M01 * r0) / det;
            for (int i = 0; i < 3; i++) x[i] = b1[i] * y0 + b2[i] * y1;
            WEDGE_TRY(x)
        }
        for (idx i = 0; i < m; i++)  /* the line where the planes of rows i < j meet */
            for (idx j = i + 1; j < m; j++) {
                double U[3], PU[3];
                cross3(G + 3 * i, G + 3 * j, U);
                if (!(norm3(U) > 1e-12 * norms[i] * norms[j])) continue;
                apply3(P, U, PU);
                double t = -dot3(U, q) / dot3(U, PU);
                for (int d = 0; d < 3; d++) x[d] = U[d] * t;
                WEDGE_TRY(x)
            }
#undef WEDGE_TRY
        if (nan_cost || !isfinite(best_cost)) found = 0;
        if (found) memcpy(out, best, sizeof best);
        free(G);
        free(norms);
    }
    if (has_free) PyBuffer_Release(&vf);
    PyBuffer_Release(&vG);
    PyBuffer_Release(&vq);
    PyBuffer_Release(&vP);
    PyBuffer_Release(&vo);
    return PyBool_FromLong(found);
fail_f:
    if (has_free) PyBuffer_Release(&vf);
fail_G:
    PyBuffer_Release(&vG);
fail_q:
    PyBuffer_Release(&vq);
fail_P:
    PyBuffer_Release(&vP);
fail_o:
    PyBuffer_Release(&vo);
    return NULL;
}

/* -- module ------------------------------------------------------------------------------- */

static PyMethodDef methods[] = {
    {"rollout", k_rollout, METH_VARARGS,
     "rollout(out, pose0, nus, tau, exact): motion._rollout_small into out (L x 3)."},
    {"decision", k_decision, METH_VARARGS,
     "decision(x, pose0, nu0, nu, reference, tau, exact): the exact prediction's decision "
     "vector into x."},
    {"relinearise", k_relinearise, METH_VARARGS,
     "relinearise(A_data, b, rot_pos, om_pos, psi_pos, pose0, nu0, nu_hat, reference, tau, "
     "exact): the dynamics rows linearised about nu_hat, in place."},
    {"finite_sum", k_finite_sum, METH_O,
     "finite_sum(v) -> bool: numpy's sum of v (pairwise) is finite."},
    {"steer_ok", k_steer_ok, METH_VARARGS,
     "steer_ok(Z, directions, RR, reversible, stop_speed) -> bool: the steering cones hold."},
    {"max_hypot", k_max_hypot, METH_O,
     "max_hypot(z) -> float: the largest hypot of the rows of z (..., 2); NaN if any is."},
    {"within", k_within, METH_VARARGS,
     "within(values, bounds) -> bool: |v| <= bound for every entry, bound by its last index."},
    {"first_changed", k_first_changed, METH_O,
     "first_changed(entries) -> int: first (name, x, y) whose x and y differ; -1 none, -2 "
     "cannot tell."},
    {"wedge_qp", k_wedge_qp, METH_VARARGS,
     "wedge_qp(out, P, q, G, free) -> bool: the wedge QP's minimiser into out; False: none."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels",
    "Compiled numerics of the planner's step outside the solver (see swmr_cli/kernels.py).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
