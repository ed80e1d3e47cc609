/*
 * C implementation of rvas_gym.sim.kernel.contact_math: the arithmetic of one physics substep.
 *
 * The statements mirror the Python reference one for one, in the same order, and the module is
 * compiled with -ffp-contract=off (no fused multiply-adds), so both give bit-identical results;
 * tests/test_kernel.py holds them equal. Read the Python version for the model; comments here only
 * mark the correspondence.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "_kernel_layout.h"

/* item i of a tuple (borrowed), or NULL with an exception */
static inline PyObject *item(PyObject *seq, Py_ssize_t i) {
    if (!PyTuple_Check(seq) || i >= PyTuple_GET_SIZE(seq)) {
        PyErr_SetString(PyExc_TypeError, "contact_math: expected the tuples PyBullet returns");
        return NULL;
    }
    return PyTuple_GET_ITEM(seq, i);
}

static inline int vec3(PyObject *t, double *x, double *y, double *z) {
    if (!PyTuple_Check(t) || PyTuple_GET_SIZE(t) < 3) {
        PyErr_SetString(PyExc_TypeError, "contact_math: expected a 3-tuple");
        return -1;
    }
    *x = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 0));
    *y = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 1));
    *z = PyFloat_AsDouble(PyTuple_GET_ITEM(t, 2));
    return PyErr_Occurred() ? -1 : 0;
}

/* IdealMotor.torque_damping_scalar */
static void ideal_motor(const double *m, double u, double omega, double *torque, double *damping) {
    double tmax = m[0], pmax = m[1], wmax = m[2];
    double t = u * tmax;
    double a = omega < 0.0 ? -omega : omega;
    double b = 0.0;
    if (a * tmax > pmax) {
        double lim = pmax / a;
        if (t > lim || t < -lim) {
            t = t > 0 ? lim : -lim;
            b = lim / a;
        }
    }
    if (t * omega > 0.0) {
        double width = 0.05 * wmax;
        double fade = (wmax - a) / width;
        if (fade < 1.0) {
            if (fade <= 0.0) {
                *torque = 0.0;
                *damping = 0.0;
                return;
            }
            b = b * fade + (t < 0 ? -t : t) / width;
            t *= fade;
        }
    }
    *torque = t;
    *damping = b;
}

/* DCMotor.torque_damping_scalar */
static void dc_motor(const double *m, double u, double omega, double *torque, double *damping) {
    double v = m[0], ra = m[1], ke = m[2], ktr = m[3], kts = m[4], ir = m[5], is = m[6];
    if (u == 0.0) {
        *torque = 0.0;
        *damping = 0.0;
        return;
    }
    double i = (u * v - ke * omega) / ra;
    double a = i < 0 ? -i : i;
    double kt, slope;
    if (a <= ir) {
        kt = ktr;
        slope = 0.0;
    } else if (a >= is) {
        kt = kts;
        slope = 0.0;
    } else {
        slope = -(ktr - kts) / (is - ir);
        kt = ktr + slope * (a - ir);
    }
    double b = (kt + slope * a) * ke / ra;
    *torque = kt * i;
    *damping = b > 0.0 ? b : 0.0;
}

/* rvas_gym.models.tire.brush_secant: the combined-slip brush law as secant stiffnesses */
static void brush_secant(double s_x, double v_y, double den_x, double den_y, double mu_fz, double csl,
                         double cal, double a_len, double *k_x, double *k_y, double *trail) {
    if (mu_fz <= 0.0) {
        *k_x = *k_y = *trail = 0.0;
        return;
    }
    double ax_ = s_x > 0.0 ? s_x : -s_x;
    double ay_ = v_y > 0.0 ? v_y : -v_y;
    double m = ax_ > ay_ ? ax_ : ay_;
    if (m == 0.0) {
        *k_x = csl / den_x;
        *k_y = cal / den_y;
        *trail = a_len / 3.0;
        return;
    }
    double ux = s_x / m, uy = v_y / m;
    double n = sqrt(ux * ux + uy * uy);
    double speed = m * n;
    double cx = csl / den_x;
    double cy = cal / den_y;
    double rx = ux > 0.0 ? cx * ux : -cx * ux;
    double ry = uy > 0.0 ? cy * uy : -cy * uy;
    if (rx < ry) {
        double t = rx;
        rx = ry;
        ry = t;
    }
    double q = rx > 0.0 ? ry / rx : 0.0;
    double r = rx * sqrt(1.0 + q * q) / n;
    double theta = r * speed / (3.0 * mu_fz);
    if (theta >= 1.0) {
        double k = mu_fz / speed;
        *k_x = *k_y = k;
        *trail = 0.0;
        return;
    }
    double lam = 1.0 - theta;
    double g = lam * lam;
    double k_s = theta * (3.0 - 2.0 * theta) * r / 3.0;
    double ky = g * cy + k_s;
    *k_x = g * cx + k_s;
    *k_y = ky;
    *trail = a_len * g * (theta * r + cy * (4.0 * lam / 3.0 - 1.0)) / ky;
}

/* rvas_gym.sim.kernel.terrain_height */
static inline double terrain_height(const double *h, double fx, double fy, long gnx, long gny) {
    fx = fx < 0.0 ? 0.0 : (fx > gnx - 1.0 ? gnx - 1.0 : fx);
    fy = fy < 0.0 ? 0.0 : (fy > gny - 1.0 ? gny - 1.0 : fy);
    long i = (long)fx, j = (long)fy;
    if (i > gnx - 2) i = gnx - 2;
    if (j > gny - 2) j = gny - 2;
    double tx = fx - i, ty = fy - j;
    long o = j * gnx + i;
    double h00 = h[o], h11 = h[o + gnx + 1];
    if (tx >= ty) {
        double h10 = h[o + 1];
        return h00 + tx * (h10 - h00) + ty * (h11 - h10);
    }
    double h01 = h[o + gnx];
    return h00 + ty * (h01 - h00) + tx * (h11 - h01);
}

/* rvas_gym.sim.kernel.profile_contact; returns d2 and the point q */
static double profile_contact(double cx, double cy, double cz, double ax, double ay, double az, double R,
                              const double *h, double x0, double y0, double inv_res, long gnx, long gny,
                              double *qx, double *qy, double *qz) {
    *qx = *qy = *qz = 0.0;
    double hn2 = ax * ax + ay * ay;
    if (hn2 < 0.01) return R * R;
    double inv = 1.0 / sqrt(hn2);
    double dx = ay * inv, dy = -ax * inv;
    double kz = az / hn2;
    double wx = -kz * ax, wy = -kz * ay;
    double ww = wx * wx + wy * wy + 1.0;
    double gx0 = (cx - R * wx - x0) * inv_res;
    double gy0 = (cy - R * wy - y0) * inv_res;
    double gdx = dx * inv_res, gdy = dy * inv_res;
    double ss[MAX_BREAKPOINTS];
    int n = 2;
    ss[0] = -R;
    ss[1] = R;
    double g0s[3] = {gx0, gy0, gx0 - gy0}, gds[3] = {gdx, gdy, gdx - gdy};
    for (int q = 0; q < 3; q++) {
        double g0 = g0s[q], gd = gds[q];
        if (gd > 1e-12 || gd < -1e-12) {
            double lo = g0 - R * gd, hi = g0 + R * gd;
            if (lo > hi) {
                double t = lo;
                lo = hi;
                hi = t;
            }
            double k = floor(lo) + 1.0;
            while (k < hi && n < MAX_BREAKPOINTS) {
                ss[n++] = (k - g0) / gd;
                k += 1.0;
            }
        }
    }
    for (int a = 1; a < n; a++) { /* insertion sort: a few dozen values, three sorted runs */
        double v = ss[a];
        int b = a - 1;
        while (b >= 0 && ss[b] > v) {
            ss[b + 1] = ss[b];
            b--;
        }
        ss[b + 1] = v;
    }
    double best = R * R, bs = 0.0, bz = 0.0;
    double s0 = ss[0];
    double z0 = terrain_height(h, gx0 + s0 * gdx, gy0 + s0 * gdy, gnx, gny) - cz;
    double d2 = s0 * s0 + ww * z0 * z0;
    if (d2 < best) {
        best = d2;
        bs = s0;
        bz = z0;
    }
    for (int k = 1; k < n; k++) {
        double s1 = ss[k];
        double z1 = terrain_height(h, gx0 + s1 * gdx, gy0 + s1 * gdy, gnx, gny) - cz;
        d2 = s1 * s1 + ww * z1 * z1;
        if (d2 < best) {
            best = d2;
            bs = s1;
            bz = z1;
        }
        double es = s1 - s0, ez = z1 - z0;
        double den = es * es + ww * ez * ez;
        if (den > 0.0) {
            double t = -(s0 * es + ww * z0 * ez) / den;
            if (0.0 < t && t < 1.0) {
                double ts = s0 + t * es, tz = z0 + t * ez;
                d2 = ts * ts + ww * tz * tz;
                if (d2 < best) {
                    best = d2;
                    bs = ts;
                    bz = tz;
                }
            }
        }
        s0 = s1;
        z0 = z1;
    }
    *qx = cx + bs * dx + bz * wx;
    *qy = cy + bs * dy + bz * wy;
    *qz = cz + bz;
    return best;
}

static PyObject *tuple3(double x, double y, double z) {
    PyObject *t = PyTuple_New(3);
    if (!t) return NULL;
    PyTuple_SET_ITEM(t, 0, PyFloat_FromDouble(x));
    PyTuple_SET_ITEM(t, 1, PyFloat_FromDouble(y));
    PyTuple_SET_ITEM(t, 2, PyFloat_FromDouble(z));
    return t;
}

/* Append ``(wheel, (fx, fy, fz), (px, py, pz))`` to ``applies``; -1 with an exception set on failure. */
static int append_apply(PyObject *applies, long i, double fx, double fy, double fz, double px, double py, double pz) {
    PyObject *f = tuple3(fx, fy, fz);
    PyObject *pt = tuple3(px, py, pz);
    PyObject *idx = PyLong_FromLong(i);
    PyObject *entry = (f && pt && idx) ? PyTuple_Pack(3, idx, f, pt) : NULL;
    Py_XDECREF(f);
    Py_XDECREF(pt);
    Py_XDECREF(idx);
    int rc = (entry && PyList_Append(applies, entry) == 0) ? 0 : -1;
    Py_XDECREF(entry);
    return rc;
}

/* kernel.surface_cell: the grid node nearest (x, y), clamped to the grid (Python's int() truncates
   toward zero, as does the C cast) */
static long grid_cell(double x, double y, double x0, double y0, double inv_res, long gnx, long gny) {
    long ci = (long)((x - x0) * inv_res + 0.5);
    long cj = (long)((y - y0) * inv_res + 0.5);
    ci = ci < 0 ? 0 : (ci >= gnx ? gnx - 1 : ci);
    cj = cj < 0 ? 0 : (cj >= gny ? gny - 1 : cj);
    return cj * gnx + ci;
}

static PyObject *contact_math(PyObject *self, PyObject *args) {
    PyObject *states, *joints, *cmd_obj, *P_obj, *S_obj, *h_obj, *mu_obj, *rr_obj, *rut_obj;
    if (!PyArg_ParseTuple(args, "OOOOOOOOO", &states, &joints, &cmd_obj, &P_obj, &S_obj, &h_obj, &mu_obj, &rr_obj,
                          &rut_obj))
        return NULL;
    Py_buffer Pb = {0}, Sb = {0}, hb = {0}, mub = {0}, rrb = {0}, rutb = {0};
    PyObject *forces = NULL, *applies = NULL, *result = NULL;
    if (PyObject_GetBuffer(P_obj, &Pb, PyBUF_SIMPLE) < 0) goto done;
    if (PyObject_GetBuffer(S_obj, &Sb, PyBUF_WRITABLE) < 0) goto done;
    if (PyObject_GetBuffer(h_obj, &hb, PyBUF_SIMPLE) < 0) goto done;
    if (PyObject_GetBuffer(mu_obj, &mub, PyBUF_SIMPLE) < 0) goto done;
    if (PyObject_GetBuffer(rr_obj, &rrb, PyBUF_SIMPLE) < 0) goto done;
    if (PyObject_GetBuffer(rut_obj, &rutb, PyBUF_WRITABLE) < 0) goto done;
    if (Pb.len < (Py_ssize_t)(P_SIZE * sizeof(double)) || Sb.len < (Py_ssize_t)(6 * S_STRIDE * sizeof(double))) {
        PyErr_SetString(PyExc_ValueError, "contact_math: parameter or record array too short");
        goto done;
    }
    const double *P = (const double *)Pb.buf;
    double *S = (double *)Sb.buf;
    const double *mu_map = (const double *)mub.buf, *rr_map = (const double *)rrb.buf;
    const double *h_map = (const double *)hb.buf;
    Py_ssize_t n_cells = mub.len / (Py_ssize_t)sizeof(double);
    if (hb.len / (Py_ssize_t)sizeof(double) < n_cells) n_cells = hb.len / (Py_ssize_t)sizeof(double);
    if (rrb.len / (Py_ssize_t)sizeof(double) < n_cells) n_cells = rrb.len / (Py_ssize_t)sizeof(double);

    double R = P[P_R], kt = P[P_KT], ct = P[P_CT], csl = P[P_CS], cal = P[P_CA], a_len = P[P_A];
    double veps = P[P_VEPS], weps = P[P_WEPS];
    double mex = P[P_MEX], mey = P[P_MEY], dt = P[P_DT], roj = P[P_ROJ], j_w = P[P_JW];
    double inv_dt = 1.0 / dt, inv_mshare = P[P_INV_MSHARE], inv_mey = 1.0 / mey;
    double x0 = P[P_X0], y0 = P[P_Y0], inv_res = P[P_INV_RES];
    long gnx = (long)P[P_GNX], gny = (long)P[P_GNY];
    double ks = P[P_KS], cd = P[P_CD];
    int dc = (int)P[P_MOTOR] == 1;
    const double *mp = P + P_MOTOR_PARAMS;
    const double *soil = P + P_SOIL; /* rvas_gym.models.soil.soil_constants; soil[0] == 0: rigid ground */
    int ruts = soil[0] > 0.0 && P[P_SINKAGE] != 0.0; /* kernel.in_rut: slip-sinkage, ruts */
    double *rut = (double *)rutb.buf;
    double bw = P[P_WIDTH];
    double rroll = P[P_RROLL];
    double lim2 = R * R;
    double cmd[6];
    double ftab[12];

    if (!PySequence_Check(cmd_obj) || PySequence_Size(cmd_obj) < 6) {
        PyErr_SetString(PyExc_TypeError, "contact_math: cmd must hold six numbers");
        goto done;
    }
    for (int i = 0; i < 6; i++) {
        PyObject *c = PySequence_GetItem(cmd_obj, i);
        if (!c) goto done;
        cmd[i] = PyFloat_AsDouble(c);
        Py_DECREF(c);
        if (PyErr_Occurred()) goto done;
    }
    if (gnx < 2 || gny < 2 || (long)n_cells < gnx * gny) {
        PyErr_SetString(PyExc_ValueError, "contact_math: terrain maps smaller than the grid");
        goto done;
    }
    if (ruts && rutb.len / (Py_ssize_t)sizeof(double) < (Py_ssize_t)(gnx * gny)) {
        PyErr_SetString(PyExc_ValueError, "contact_math: rut map smaller than the grid");
        goto done;
    }

    double qx, qy, qz, qw;
    {
        PyObject *s0 = item(states, 0);
        if (!s0) goto done;
        PyObject *q = item(s0, 1);
        if (!q) goto done;
        if (!PyTuple_Check(q) || PyTuple_GET_SIZE(q) < 4) {
            PyErr_SetString(PyExc_TypeError, "contact_math: expected a quaternion");
            goto done;
        }
        qx = PyFloat_AsDouble(PyTuple_GET_ITEM(q, 0));
        qy = PyFloat_AsDouble(PyTuple_GET_ITEM(q, 1));
        qz = PyFloat_AsDouble(PyTuple_GET_ITEM(q, 2));
        qw = PyFloat_AsDouble(PyTuple_GET_ITEM(q, 3));
        if (PyErr_Occurred()) goto done;
    }
    double ax = 2.0 * (qx * qy - qw * qz);
    double ay = 1.0 - 2.0 * (qx * qx + qz * qz);
    double az = 2.0 * (qy * qz + qw * qx);
    for (int i = 0; i < 6; i++) {
        PyObject *js = item(joints, i);
        if (!js) goto done;
        PyObject *j0 = item(js, 0), *j1 = item(js, 1);
        if (!j0 || !j1) goto done;
        ftab[i] = P[P_PRELOAD + i] - ks * PyFloat_AsDouble(j0) - cd * PyFloat_AsDouble(j1);
    }
    if (PyErr_Occurred()) goto done;
    applies = PyList_New(0);
    if (!applies) goto done;
    double mz_x = 0.0, mz_y = 0.0, mz_z = 0.0;

    for (int i = 0; i < 6; i++) {
        double *Sw = S + S_STRIDE * i;
        PyObject *st = item(states, i);
        if (!st) goto done;
        double cx, cy, cz, wx, wy, wz;
        PyObject *p0 = item(st, 0), *p7 = item(st, 7);
        if (!p0 || !p7 || vec3(p0, &cx, &cy, &cz) < 0 || vec3(p7, &wx, &wy, &wz) < 0) goto done;
        double omega = wx * ax + wy * ay + wz * az;
        Sw[S_OMEGA] = omega;
        double torque, damping;
        PyObject *jw = item(joints, 6 + i);
        if (!jw) goto done;
        PyObject *jwr = item(jw, 1);
        if (!jwr) goto done;
        double wrate = PyFloat_AsDouble(jwr);
        if (PyErr_Occurred()) goto done;
        if (dc)
            dc_motor(mp, cmd[i], wrate, &torque, &damping);
        else
            ideal_motor(mp, cmd[i], wrate, &torque, &damping);

        double best = profile_contact(cx, cy, cz, ax, ay, az, R, h_map, x0, y0, inv_res, gnx, gny, &qx, &qy, &qz);
        if (best >= lim2) {
            Sw[S_FX] = Sw[S_FY] = Sw[S_FZ] = Sw[S_MZ] = Sw[S_MRR] = 0.0;
            Sw[S_SLIP] = Sw[S_TAN_ALPHA] = Sw[S_VX] = Sw[S_VY] = Sw[S_CONTACT] = 0.0; /* S_SINK kept */
            if (damping > 0.0) torque -= damping * dt * torque / (j_w + damping * dt);
            if (!isfinite(torque)) {
                PyErr_Format(PyExc_FloatingPointError, "contact_math: non-finite motor torque at wheel %d", i);
                goto done;
            }
            Sw[S_TORQUE] = torque;
            ftab[6 + i] = torque;
            continue;
        }
        double dist = sqrt(best);
        double pen = R - dist;
        double inv, nx_, ny_, nz_;
        if (dist > 1e-9 * R) {
            inv = 1.0 / dist;
            nx_ = (cx - qx) * inv;
            ny_ = (cy - qy) * inv;
            nz_ = (cz - qz) * inv;
        } else {
            nx_ = 0.0;
            ny_ = 0.0;
            nz_ = 1.0;
        }
        double vx, vy, vz;
        PyObject *p6 = item(st, 6);
        if (!p6 || vec3(p6, &vx, &vy, &vz) < 0) goto done;
        double fz = kt * pen - ct * (vx * nx_ + vy * ny_ + vz * nz_);
        if (fz < 0.0) fz = 0.0;
        double hx_ = ay * nz_ - az * ny_, hy_ = az * nx_ - ax * nz_, hz_ = ax * ny_ - ay * nx_;
        inv = 1.0 / sqrt(hx_ * hx_ + hy_ * hy_ + hz_ * hz_);
        hx_ = hx_ * inv;
        hy_ = hy_ * inv;
        hz_ = hz_ * inv;
        double lx = ny_ * hz_ - nz_ * hy_, ly = nz_ * hx_ - nx_ * hz_, lz = nx_ * hy_ - ny_ * hx_;
        double v_x = vx * hx_ + vy * hy_ + vz * hz_;
        double v_y = vx * lx + vy * ly + vz * lz;
        double px = cx - R * nx_, py = cy - R * ny_, pz = cz - R * nz_;
        /* Python's int() truncates toward zero, as does the C cast */
        long ci = (long)((px - x0) * inv_res + 0.5);
        long cj = (long)((py - y0) * inv_res + 0.5);
        ci = ci < 0 ? 0 : (ci >= gnx ? gnx - 1 : ci);
        cj = cj < 0 ? 0 : (cj >= gny ? gny - 1 : cj);
        long cell = cj * gnx + ci;
        double mu = mu_map[cell];
        double mu_fz = mu * fz;
        double fade = omega / weps;
        fade = fade > 1.0 ? 1.0 : (fade < -1.0 ? -1.0 : fade);
        double e = rr_map[cell] * R * fade;
        double m_rr = -e * fz;
        double r_omega = rroll * omega;
        double s_x = r_omega - v_x;
        double ar = r_omega > 0.0 ? r_omega : -r_omega;
        double av = v_x > 0.0 ? v_x : -v_x;
        double den_x = ar > av ? ar : av;
        if (den_x < veps) den_x = veps;
        double den_y = av > veps ? av : veps;
        double c_s = csl, c_a = cal, f_c = 0.0;
        if (soil[0] > 0.0) { /* kernel.in_rut or kernel.on_soil */
            double r_c = 0.0, f_max = 0.0, c_soil = 0.0;
            if (ruts) { /* kernel.in_rut */
                double z = Sw[S_SINK];
                double length = sqrt(2.0 * R * z); /* models.soil.contact_length */
                if (!(length > 2.0 * a_len)) length = 2.0 * a_len;
                if (fz > 0.0) { /* models.soil.sinkage_step */
                    double z0 = pow(soil[0] * fz, soil[1]);
                    double slip = s_x / den_x;
                    if (!(r_omega > 0.0)) slip = r_omega < 0.0 ? -slip : 0.0; /* the driving slip */
                    double ii = !(slip > 0.0) ? 0.0 : (slip > 1.0 ? 1.0 : slip);
                    if (z < z0) z = z0;
                    double target = z0 * (1.0 + ii) / (1.0 - 0.5 * ii);
                    double rate = av;
                    if (target > z) rate = av + (s_x > 0.0 ? s_x : -s_x);
                    double kk = rate * dt / length;
                    if (kk > 1.0) kk = 1.0;
                    double step = z + kk * (target - z);
                    if (target > z)
                        z = step < target ? step : target;
                    else
                        z = step > target ? step : target;
                    if (z > R) z = R;
                }
                Sw[S_SINK] = z;
                length = sqrt(2.0 * R * z);
                if (!(length > 2.0 * a_len)) length = 2.0 * a_len;
                /* kernel.rut_cells */
                double res = 1.0 / inv_res;
                double d = 0.5 * length;
                if (d < 1.5 * res) d = 1.5 * res;
                if (v_x < 0.0) d = -d;
                double z_rut = rut[grid_cell(px + d * hx_, py + d * hy_, x0, y0, inv_res, gnx, gny)];
                if (fz > 0.0) { /* models.soil.wheel_in_rut */
                    f_max = soil[4] * length + fz * soil[5];
                    r_c = z > z_rut ? soil[2] * (pow(z, soil[3]) - pow(z_rut, soil[3])) : 0.0;
                    c_soil = f_max * length * soil[6];
                }
                if (fz > 0.0 && av > RUT_SPEED * veps) {
                    long m = (long)(0.5 * bw * inv_res);
                    double bx = px - d * hx_, by = py - d * hy_;
                    for (long k = -m; k <= m; k++) {
                        long c = grid_cell(bx + ((double)k * res) * lx, by + ((double)k * res) * ly, x0, y0, inv_res,
                                           gnx, gny);
                        if (rut[c] < z) rut[c] = z;
                    }
                }
            } else if (fz > 0.0) { /* models.soil.wheel_on_soil */
                double z0 = pow(soil[0] * fz, soil[1]);
                double length = sqrt(2.0 * R * z0);
                if (length < 2.0 * a_len) length = 2.0 * a_len;
                f_max = soil[4] * length + fz * soil[5];
                r_c = soil[2] * pow(z0, soil[3]);
                c_soil = f_max * length * soil[6];
            }
            double sfade = v_x / veps;
            sfade = sfade > 1.0 ? 1.0 : (sfade < -1.0 ? -1.0 : sfade);
            if (!(mu_fz < f_max)) mu_fz = f_max;
            if (c_soil > 0.0) {
                c_s = csl * c_soil / (csl + c_soil);
                c_a = cal * c_soil / (cal + c_soil);
            }
            f_c = r_c * sfade;
            if (fz > 0.0) mu = mu_fz / fz;
        }
        double k_x, k_y, trail;
        brush_secant(s_x, v_y, den_x, den_y, mu_fz, c_s, c_a, a_len, &k_x, &k_y, &trail);
        double a_x, a_y;
        if (Sw[S_CONTACT] != 0.0) {
            a_x = (v_x - Sw[S_VX]) * inv_dt - Sw[S_FX] * inv_mshare;
            a_y = (v_y - Sw[S_VY]) * inv_dt - Sw[S_FY] * inv_mey;
        } else {
            a_x = a_y = 0.0;
        }
        double f_x = k_x * (s_x + dt * (roj * (torque + m_rr) - a_x)) / (1.0 + k_x * dt / mex);
        double f_y = -k_y * (v_y + dt * a_y) / (1.0 + k_y * dt / mey);
        double f2 = f_x * f_x + f_y * f_y;
        if (f2 > mu_fz * mu_fz) {
            double s = mu_fz / sqrt(f2);
            f_x *= s;
            f_y *= s;
        }
        double mz = -trail * f_y;
        if (damping > 0.0) torque -= damping * dt * (torque + m_rr - R * f_x) / (j_w + damping * dt);
        if (!isfinite(f_x + f_y + fz + mz + torque + e + f_c + px + py + pz)) {
            PyErr_Format(PyExc_FloatingPointError, "contact_math: non-finite tire force or torque at wheel %d", i);
            goto done;
        }
        Sw[S_FX] = f_x;
        Sw[S_FY] = f_y;
        Sw[S_FZ] = fz;
        Sw[S_MZ] = mz;
        Sw[S_MRR] = m_rr;
        Sw[S_SLIP] = s_x / den_x;
        Sw[S_TAN_ALPHA] = -v_y / den_y;
        Sw[S_VX] = v_x;
        Sw[S_VY] = v_y;
        Sw[S_MU] = mu;
        Sw[S_CONTACT] = 1.0;
        Sw[S_TORQUE] = torque;
        ftab[6 + i] = torque;
        if (append_apply(applies, i, f_x * hx_ + f_y * lx + fz * nx_, f_x * hy_ + f_y * ly + fz * ny_,
                         f_x * hz_ + f_y * lz + fz * nz_, px + e * hx_, py + e * hy_, pz + e * hz_) < 0)
            goto done;
        /* the soil's compaction resistance, on the hub */
        if (f_c != 0.0 && append_apply(applies, i, -f_c * hx_, -f_c * hy_, -f_c * hz_, cx, cy, cz) < 0) goto done;
        mz_x += mz * nx_;
        mz_y += mz * ny_;
        mz_z += mz * nz_;
    }
    if (!isfinite(ftab[0] + ftab[1] + ftab[2] + ftab[3] + ftab[4] + ftab[5])) {
        PyErr_SetString(PyExc_FloatingPointError, "contact_math: non-finite suspension torque");
        goto done;
    }
    if (P[P_CHASSIS] != 0.0)
        for (int i = 0; i < 6; i++) ftab[i] += ftab[6 + i];
    forces = PyList_New(12);
    if (!forces) goto done;
    for (int i = 0; i < 12; i++) PyList_SET_ITEM(forces, i, PyFloat_FromDouble(ftab[i]));
    {
        PyObject *tq = tuple3(mz_x, mz_y, mz_z);
        if (tq) {
            result = PyTuple_Pack(3, forces, applies, tq);
            Py_DECREF(tq);
        }
    }
done:
    Py_XDECREF(forces);
    Py_XDECREF(applies);
    if (Pb.obj) PyBuffer_Release(&Pb);
    if (Sb.obj) PyBuffer_Release(&Sb);
    if (hb.obj) PyBuffer_Release(&hb);
    if (mub.obj) PyBuffer_Release(&mub);
    if (rrb.obj) PyBuffer_Release(&rrb);
    if (rutb.obj) PyBuffer_Release(&rutb);
    return result;
}

/* One world's part of a substep: read its wheel and joint states, run contact_math, send the
   forces and torques. `w` is the tuple World._substep_plan() builds:
   (get_links, links_args, links_kw, get_joints, joints_args, joints_kw, kernel_tail,
    apply_force, body, wheel_links, frame, cid_kw, apply_torque, torque_head, set_motors,
    motors_args, motors_kw) */
static int world_substep(PyObject *w) {
    if (!PyTuple_Check(w) || PyTuple_GET_SIZE(w) != 17) {
        PyErr_SetString(PyExc_TypeError, "substeps: a world's plan must be a 17-tuple");
        return -1;
    }
    PyObject *get_links = PyTuple_GET_ITEM(w, 0), *links_args = PyTuple_GET_ITEM(w, 1), *links_kw = PyTuple_GET_ITEM(w, 2);
    PyObject *get_joints = PyTuple_GET_ITEM(w, 3), *joints_args = PyTuple_GET_ITEM(w, 4), *joints_kw = PyTuple_GET_ITEM(w, 5);
    PyObject *tail = PyTuple_GET_ITEM(w, 6), *apply_force = PyTuple_GET_ITEM(w, 7), *body = PyTuple_GET_ITEM(w, 8);
    PyObject *wheel_links = PyTuple_GET_ITEM(w, 9), *frame = PyTuple_GET_ITEM(w, 10), *cid_kw = PyTuple_GET_ITEM(w, 11);
    PyObject *apply_torque = PyTuple_GET_ITEM(w, 12), *torque_head = PyTuple_GET_ITEM(w, 13);
    PyObject *set_motors = PyTuple_GET_ITEM(w, 14), *motors_args = PyTuple_GET_ITEM(w, 15), *motors_kw = PyTuple_GET_ITEM(w, 16);
    if (!PyTuple_Check(tail) || PyTuple_GET_SIZE(tail) != 7 || !PyTuple_Check(wheel_links) ||
        PyTuple_GET_SIZE(wheel_links) != 6 || !PyTuple_Check(torque_head) || PyTuple_GET_SIZE(torque_head) != 2 ||
        !PyDict_Check(motors_kw)) {
        PyErr_SetString(PyExc_TypeError, "substeps: malformed world plan");
        return -1;
    }
    int rc = -1;
    PyObject *states = NULL, *joints = NULL, *kargs = NULL, *res = NULL;
    states = PyObject_Call(get_links, links_args, links_kw);
    if (!states) goto out;
    joints = PyObject_Call(get_joints, joints_args, joints_kw);
    if (!joints) goto out;
    kargs = PyTuple_Pack(9, states, joints, PyTuple_GET_ITEM(tail, 0), PyTuple_GET_ITEM(tail, 1), PyTuple_GET_ITEM(tail, 2),
                         PyTuple_GET_ITEM(tail, 3), PyTuple_GET_ITEM(tail, 4), PyTuple_GET_ITEM(tail, 5),
                         PyTuple_GET_ITEM(tail, 6));
    if (!kargs) goto out;
    res = contact_math(NULL, kargs);
    if (!res) goto out;
    PyObject *forces = PyTuple_GET_ITEM(res, 0), *applies = PyTuple_GET_ITEM(res, 1), *torque = PyTuple_GET_ITEM(res, 2);
    Py_ssize_t n_applies = PyList_GET_SIZE(applies);
    for (Py_ssize_t k = 0; k < n_applies; k++) {
        PyObject *entry = PyList_GET_ITEM(applies, k);
        long i = PyLong_AsLong(PyTuple_GET_ITEM(entry, 0));
        if (i < 0 || i > 5) {
            if (!PyErr_Occurred()) PyErr_SetString(PyExc_IndexError, "substeps: wheel index out of range");
            goto out;
        }
        PyObject *a = PyTuple_Pack(5, body, PyTuple_GET_ITEM(wheel_links, i), PyTuple_GET_ITEM(entry, 1),
                                   PyTuple_GET_ITEM(entry, 2), frame);
        if (!a) goto out;
        PyObject *r = PyObject_Call(apply_force, a, cid_kw);
        Py_DECREF(a);
        if (!r) goto out;
        Py_DECREF(r);
    }
    {
        PyObject *a = PyTuple_Pack(4, PyTuple_GET_ITEM(torque_head, 0), PyTuple_GET_ITEM(torque_head, 1), torque, frame);
        if (!a) goto out;
        PyObject *r = PyObject_Call(apply_torque, a, cid_kw);
        Py_DECREF(a);
        if (!r) goto out;
        Py_DECREF(r);
    }
    if (PyDict_SetItemString(motors_kw, "forces", forces) < 0) goto out;
    {
        PyObject *r = PyObject_Call(set_motors, motors_args, motors_kw);
        if (!r) goto out;
        Py_DECREF(r);
    }
    rc = 0;
out:
    Py_XDECREF(states);
    Py_XDECREF(joints);
    Py_XDECREF(kargs);
    Py_XDECREF(res);
    return rc;
}

static PyObject *substeps(PyObject *self, PyObject *args) {
    PyObject *plans, *step_fn, *step_kw;
    long count;
    if (!PyArg_ParseTuple(args, "O!OO!l", &PyTuple_Type, &plans, &step_fn, &PyDict_Type, &step_kw, &count)) return NULL;
    PyObject *empty = PyTuple_New(0);
    if (!empty) return NULL;
    Py_ssize_t n = PyTuple_GET_SIZE(plans);
    for (long k = 0; k < count; k++) {
        for (Py_ssize_t j = 0; j < n; j++) {
            if (world_substep(PyTuple_GET_ITEM(plans, j)) < 0) {
                Py_DECREF(empty);
                return NULL;
            }
        }
        PyObject *r = PyObject_Call(step_fn, empty, step_kw);
        if (!r) {
            Py_DECREF(empty);
            return NULL;
        }
        Py_DECREF(r);
    }
    Py_DECREF(empty);
    Py_RETURN_NONE;
}

/* ------------------------------------------------------------------ the ground truth's arithmetic
 * truth(worlds, out): rvas_gym.sim.shared.batch_truth_arrays' arithmetic for N worlds, after their
 * PyBullet reads. worlds: per world (pos, orn, lin, ang, rot, rpy, links, joints, S, vel_prev, dt,
 * time, theta_static, bus_voltage): the tuples PyBullet returned (getBasePositionAndOrientation,
 * getBaseVelocity, getMatrixFromQuaternion, getEulerFromQuaternion; getLinkStates' of the six wheels
 * and getJointStates' of the twelve joints), the world's substep record, the base velocity one
 * substep before, the physics step, the time, the six static arm angles and the ideal motor's bus
 * voltage (0 for a DC motor, whose current the caller fills in). out: (N, TRUTH_WIDTH) doubles, laid
 * out as TRUTH_LAYOUT names. The matrix-vector products sum in the order k = 0, 1, 2 (NumPy's
 * matmul may sum otherwise: equal to rounding). */
enum { T_SLIP = 0, T_ALPHA = 6, T_FX = 12, T_FY = 18, T_FZ = 24, T_MZ = 30, T_MRR = 36, T_OMEGA = 42, T_OMEGA_DOT = 48,
       T_WANGLE = 54, T_WRATE = 60, T_VX = 66, T_VY = 72, T_MU = 78, T_CONTACT = 84, T_ARM = 90, T_ARM_RATE = 96,
       T_TORQUE = 102, T_CURRENT = 108, T_SINK = 114, T_TIME = 120, T_POS = 121, T_ORN = 124, T_RPY = 128,
       T_VEL = 131, T_ACC = 134, T_ANG = 137, T_WIDTH = 140 };

static int floats(PyObject *seq, int n, double *x) {
    if (!PyTuple_Check(seq) || PyTuple_GET_SIZE(seq) < n) {
        PyErr_SetString(PyExc_TypeError, "truth: expected the tuples PyBullet returns");
        return -1;
    }
    for (int i = 0; i < n; i++) x[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(seq, i));
    return PyErr_Occurred() ? -1 : 0;
}

static PyObject *truth(PyObject *self, PyObject *args) {
    PyObject *worlds, *out_obj;
    if (!PyArg_ParseTuple(args, "O!O", &PyTuple_Type, &worlds, &out_obj)) return NULL;
    Py_ssize_t n = PyTuple_GET_SIZE(worlds);
    Py_buffer ob;
    if (PyObject_GetBuffer(out_obj, &ob, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (ob.len != (Py_ssize_t)sizeof(double) * n * T_WIDTH) {
        PyBuffer_Release(&ob);
        PyErr_Format(PyExc_ValueError, "truth: out must hold %zd x %d doubles", n, T_WIDTH);
        return NULL;
    }
    double *out = ob.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *w = PyTuple_GET_ITEM(worlds, i);
        if (!PyTuple_Check(w) || PyTuple_GET_SIZE(w) != 14) {
            PyErr_SetString(PyExc_TypeError, "truth: each world is a 14-tuple");
            goto fail;
        }
        double *o = out + i * T_WIDTH;
        double lin[3], ang[3], R[9], vprev[3], th[6], wv[3], q[2];
        if (floats(PyTuple_GET_ITEM(w, 0), 3, o + T_POS) < 0 || floats(PyTuple_GET_ITEM(w, 1), 4, o + T_ORN) < 0 ||
            floats(PyTuple_GET_ITEM(w, 2), 3, lin) < 0 || floats(PyTuple_GET_ITEM(w, 3), 3, ang) < 0 ||
            floats(PyTuple_GET_ITEM(w, 4), 9, R) < 0 || floats(PyTuple_GET_ITEM(w, 5), 3, o + T_RPY) < 0 ||
            floats(PyTuple_GET_ITEM(w, 9), 3, vprev) < 0 || floats(PyTuple_GET_ITEM(w, 12), 6, th) < 0)
            goto fail;
        PyObject *links = PyTuple_GET_ITEM(w, 6), *joints = PyTuple_GET_ITEM(w, 7);
        if (!PyTuple_Check(links) || PyTuple_GET_SIZE(links) != 6 || !PyTuple_Check(joints) ||
            PyTuple_GET_SIZE(joints) != 12) {
            PyErr_SetString(PyExc_TypeError, "truth: expected 6 link states and 12 joint states");
            goto fail;
        }
        Py_buffer sb;
        if (PyObject_GetBuffer(PyTuple_GET_ITEM(w, 8), &sb, PyBUF_SIMPLE) < 0) goto fail;
        if (sb.len != (Py_ssize_t)sizeof(double) * 6 * S_STRIDE) {
            PyBuffer_Release(&sb);
            PyErr_SetString(PyExc_ValueError, "truth: a substep record holds 6 x S_STRIDE doubles");
            goto fail;
        }
        double S[6 * S_STRIDE];
        memcpy(S, sb.buf, sizeof S);
        PyBuffer_Release(&sb);
        double dt = PyFloat_AsDouble(PyTuple_GET_ITEM(w, 10)), t = PyFloat_AsDouble(PyTuple_GET_ITEM(w, 11));
        double bus = PyFloat_AsDouble(PyTuple_GET_ITEM(w, 13));
        if (PyErr_Occurred()) goto fail;
        o[T_TIME] = t;
        double aw[3];
        for (int k = 0; k < 3; k++) aw[k] = (lin[k] - vprev[k]) / dt;
        for (int r = 0; r < 3; r++) {  /* R^T v: R is world from body, row-major */
            o[T_VEL + r] = R[r] * lin[0] + R[3 + r] * lin[1] + R[6 + r] * lin[2];
            o[T_ACC + r] = R[r] * aw[0] + R[3 + r] * aw[1] + R[6 + r] * aw[2];
            o[T_ANG + r] = R[r] * ang[0] + R[3 + r] * ang[1] + R[6 + r] * ang[2];
        }
        for (int k = 0; k < 6; k++) {
            PyObject *st = PyTuple_GET_ITEM(links, k);
            if (!PyTuple_Check(st) || PyTuple_GET_SIZE(st) < 8 || floats(PyTuple_GET_ITEM(st, 7), 3, wv) < 0) {
                if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "truth: a link state without its velocity");
                goto fail;
            }
            const double *s = S + k * S_STRIDE;
            double omega = wv[0] * R[1] + wv[1] * R[4] + wv[2] * R[7];
            o[T_OMEGA + k] = omega;
            o[T_OMEGA_DOT + k] = (omega - s[S_OMEGA]) / dt;
            o[T_SLIP + k] = s[S_SLIP];
            o[T_ALPHA + k] = atan(s[S_TAN_ALPHA]);
            o[T_FX + k] = s[S_FX];
            o[T_FY + k] = s[S_FY];
            o[T_FZ + k] = s[S_FZ];
            o[T_MZ + k] = s[S_MZ];
            o[T_MRR + k] = s[S_MRR];
            o[T_VX + k] = s[S_VX];
            o[T_VY + k] = s[S_VY];
            o[T_MU + k] = s[S_MU];
            int on = s[S_CONTACT] != 0.0;
            o[T_CONTACT + k] = on ? 1.0 : 0.0;
            o[T_SINK + k] = on ? s[S_SINK] : 0.0;
            o[T_TORQUE + k] = s[S_TORQUE];
        }
        for (int k = 0; k < 12; k++) {
            if (floats(PyTuple_GET_ITEM(joints, k), 2, q) < 0) goto fail;
            if (k < 6) {
                o[T_ARM + k] = th[k] + q[0];
                o[T_ARM_RATE + k] = q[1];
            } else {
                o[T_WANGLE + k - 6] = q[0];
                o[T_WRATE + k - 6] = q[1];
            }
        }
        for (int k = 0; k < 6; k++)  /* the ideal motor's current: T omega / bus (World._motor_current) */
            o[T_CURRENT + k] = bus > 0.0 ? o[T_TORQUE + k] * o[T_WRATE + k] / bus : 0.0;
    }
    PyBuffer_Release(&ob);
    Py_RETURN_NONE;
fail:
    PyBuffer_Release(&ob);
    return NULL;
}

static PyMethodDef methods[] = {
    {"contact_math", contact_math, METH_VARARGS,
     "contact_math(states, joints, cmd, P, S, h_map, mu_map, rr_map, rut_map) -> (joint_torques, applies, chassis_torque)\n\n"
     "C implementation of rvas_gym.sim.kernel.contact_math (bit-identical)."},
    {"substeps", substeps, METH_VARARGS,
     "substeps(plans, step_simulation, step_kwargs, count) -> None\n\n"
     "count physics substeps of the worlds whose plans (World._substep_plan) are given: per substep each world's\n"
     "World.apply_substep, then step_simulation(**step_kwargs) once; the same calls, with the same arguments, as\n"
     "the Python loop makes."},
    {"truth", truth, METH_VARARGS,
     "truth(worlds, out) -> None\n\n"
     "batch_truth_arrays' arithmetic for N worlds after their PyBullet reads, into out (N, TRUTH_WIDTH) as\n"
     "TRUTH_LAYOUT lays it out (equal to the NumPy form to rounding)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernel", "C kernel of the physics substep.", -1, methods};

PyMODINIT_FUNC PyInit__kernel(void) {
    PyObject *mod = PyModule_Create(&module);
    if (!mod) return NULL;
    const char *names[] = {"slip_ratio", "slip_angle", "longitudinal_force", "lateral_force", "vertical_force",
                           "aligning_torque", "rolling_resistance_torque", "omega", "omega_dot", "wheel_angle",
                           "wheel_rate", "wheel_velocity_x", "wheel_velocity_y", "mu", "contact", "arm_angle", "arm_rate",
                           "motor_torque", "motor_current", "sinkage", "time", "position", "orientation", "rpy",
                           "velocity", "acceleration", "angular_velocity"};
    const int widths[] = {6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 1, 3, 4, 3, 3, 3, 3};
    const int count = sizeof widths / sizeof widths[0];
    PyObject *layout = PyTuple_New(count);
    if (!layout) goto fail;
    for (int i = 0; i < count; i++) {
        PyObject *pair = Py_BuildValue("(si)", names[i], widths[i]);
        if (!pair) {
            Py_DECREF(layout);
            goto fail;
        }
        PyTuple_SET_ITEM(layout, i, pair);
    }
    if (PyModule_AddObject(mod, "TRUTH_LAYOUT", layout) < 0) {
        Py_DECREF(layout);
        goto fail;
    }
    if (PyModule_AddIntConstant(mod, "TRUTH_WIDTH", T_WIDTH) < 0) goto fail;
    return mod;
fail:
    Py_DECREF(mod);
    return NULL;
}
