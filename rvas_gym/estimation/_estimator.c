/*
 * C implementation of one sample of rvas_gym.estimation.batch.BatchEstimator.update, for the
 * common case: every vehicle's sample complete (encoders, arms, IMU, commands finite; the gyro in
 * range), every ground-speed sample missing, accepted or rejected by the innovation gate with no
 * relock due, no wheel odometry due, and the estimator configured as the defaults are (encoder angle measurements, the
 * time-varying Taylor filters, eq. (19) with or without the force balance, the lateral RLS, an
 * ideal motor). The NumPy BatchEstimator is the reference and runs every other sample; the two
 * share the state arrays, which this code updates in place.
 *
 * update(state, readings, out, consts, rest) -> bool
 *   A first pass over the vehicles checks that the sample is of the common case and returns False,
 *   having changed nothing, where it is not. A second pass computes the sample.
 *
 * The statements follow the NumPy ones expression for expression, in the same order, and the
 * module is compiled with -ffp-contract=off; the NumPy matrix products (OpenBLAS) sum in an order
 * of their own, so the two agree to rounding, not bit for bit (tests/test_estimator_compiled.py).
 * Read batch.py for the model; comments here only mark the correspondence.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#define NW 6
#define MAXO 12

/* the layout of the arguments; exported as tuples of names so that Python builds them by name */
enum { S_WHEEL_X, S_WHEEL_P, S_WHEEL_SCALE, S_WHEEL_NIS_MEAN, S_WHEEL_NIS, S_ARM_X, S_ARM_P, S_ARM_SCALE,
       S_ARM_NIS_MEAN, S_ARM_NIS, S_ENC_AGE, S_RPY, S_BV_X, S_BV_P, S_BV_IMU_V, S_BV_RUN_TIME, S_BV_REJECT_RUN,
       S_BV_SINCE, S_ACCEL_LAST, S_GYRO_LAST, S_GS_T, S_GS_V, S_A_MOTION, S_RLS_C, S_RLS_P, S_LOW_SLIP,
       S_RLS_UPDATES, S_TORQUE_PREV, S_FZ_PREV, S_GS_REJECTED, S_BV_RUN_Z0, S_BV_RUN_IMU0, N_STATE };
static const char *STATE_NAMES[N_STATE] = {
    "wheel_x", "wheel_P", "wheel_scale", "wheel_nis_mean", "wheel_nis", "arm_x", "arm_P", "arm_scale",
    "arm_nis_mean", "arm_nis", "enc_age", "rpy", "bv_x", "bv_P", "bv_imu_v", "bv_run_time", "bv_reject_run",
    "bv_since", "accel_last", "gyro_last", "gs_t", "gs_v", "a_motion", "rls_c", "rls_P", "low_slip",
    "rls_updates", "torque_prev", "fz_prev", "gs_rejected", "bv_run_z0", "bv_run_imu0"};
enum { R_TIME, R_ENCODER, R_ARM, R_COMMAND, R_ACCEL, R_GYRO, R_GROUND_SPEED, N_READING };
static const char *READING_NAMES[N_READING] = {"time", "encoder_counts", "arm_angle", "command", "accel", "gyro",
                                               "ground_speed"};
enum { O_WHEEL, O_VEC3, O_C_ALPHA, O_CONTACT, N_OUT };
static const char *OUT_NAMES[N_OUT] = {"wheel", "vec3", "c_alpha", "contact"};
/* rows of out["wheel"] (14, N, 6) and out["vec3"] (4, N, 3) */
enum { W_SLIP_RATIO, W_SLIP_ANGLE, W_FX, W_FY, W_FZ, W_OMEGA, W_OMEGA_DOT, W_WHEEL_ANGLE, W_WHEEL_RATE, W_VTX,
       W_VTY, W_ARM_ANGLE, W_ARM_RATE, W_TORQUE, N_W };
static const char *WHEEL_NAMES[N_W] = {"slip_ratio", "slip_angle", "longitudinal_force", "lateral_force",
                                       "vertical_force", "omega", "omega_dot", "wheel_angle", "wheel_rate",
                                       "wheel_velocity_x", "wheel_velocity_y", "arm_angle", "arm_rate",
                                       "motor_torque"};
enum { V_RPY, V_VELOCITY, V_ACCELERATION, V_ANGULAR_VELOCITY, N_V };
static const char *VEC3_NAMES[N_V] = {"rpy", "velocity", "acceleration", "angular_velocity"};

/* consts: scalars, then per-wheel arrays, then the filters' matrices at fixed offsets */
enum { K_H, K_LSB, K_K_REST, K_K_MOVE, K_W_ORDER, K_W_R, K_W_ADAPT, K_W_K, K_W_LO, K_W_HI, K_A_R, K_A_ADAPT,
       K_A_K, K_A_LO, K_A_HI, K_GYRO_RANGE, K_AOK2, K_G, K_BV_QV, K_BV_QB, K_BV_R, K_BV_GATE, K_BV_VMAX,
       K_BV_STALE, K_ODOMETRY, K_R, K_JW, K_L, K_SMALL, K_ME, K_IP, K_M, K_VEPS, K_OMEGA_EPS, K_RR, K_TMAX,
       K_PMAX, K_WMAX, K_FADE_W, K_DRIVE_ARM, K_BALANCE, K_RLS_LO, K_RLS_HI, K_RLS_LAM, K_RLS_MIN, K_RLS_PMAX,
       K_RLS_AYLIM, K_RLS_M, K_BV_RELOCK, N_SCALARS };
static const char *CONST_NAMES[N_SCALARS] = {
    "h", "lsb", "k_rest", "k_move", "wheel_order", "wheel_r", "wheel_adapt", "wheel_k", "wheel_lo", "wheel_hi",
    "arm_r", "arm_adapt", "arm_k", "arm_lo", "arm_hi", "gyro_range", "accel_ok2", "g", "bv_qv", "bv_qb", "bv_r",
    "bv_gate", "bv_vmax", "bv_stale", "odometry", "R", "J_w", "l_arm", "small_lever", "m_e", "I_p", "m_total",
    "v_eps", "omega_eps", "rolling_resistance", "max_torque", "max_power", "max_speed", "fade_width",
    "drive_reaction_arm", "force_balance", "rls_lo", "rls_hi", "rls_lam", "rls_min", "rls_P_max", "rls_ay_limit",
    "rls_m", "bv_relock"};
/* per-wheel arrays after the scalars: pivots (6 x 3), preload, k_s, c_d, theta_static, contact threshold */
#define K_PIV N_SCALARS
#define K_PRELOAD (K_PIV + 3 * NW)
#define K_KS (K_PRELOAD + NW)
#define K_CD (K_KS + NW)
#define K_THS (K_CD + NW)
#define K_CONTACT (K_THS + NW)
#define K_WA (K_CONTACT + NW)
#define K_WQ (K_WA + MAXO * MAXO)
#define K_AA (K_WQ + MAXO * MAXO)
#define K_AQ (K_AA + 9)
#define N_CONSTS (K_AQ + 9)

/* np.minimum and np.maximum: a NaN on either side is the result */
static inline double dmin(double a, double b) { return (a < b || isnan(a)) ? a : b; }
static inline double dmax(double a, double b) { return (a > b || isnan(a)) ? a : b; }

/* TaylorKalmanFilter.predict + update for one channel: x (n), P (n x n), time-varying gain, Joseph form */
static void kf_channel(int n, const double *A, const double *Q, double r, int adapt, double k, double lo, double hi,
                       double y, double *x, double *P, double *scale, double *nis_mean, double *nis) {
    double xp[MAXO] = {0}, T[MAXO * MAXO], Pp[MAXO * MAXO] = {0}, L[MAXO], M[MAXO * MAXO];
    for (int i = 0; i < n; i++) {            /* x @ A^T */
        double a = 0.0;
        for (int j = 0; j < n; j++) a += x[j] * A[i * n + j];
        xp[i] = a;
    }
    for (int i = 0; i < n; i++)              /* A @ P */
        for (int j = 0; j < n; j++) {
            double a = 0.0;
            for (int l = 0; l < n; l++) a += A[i * n + l] * P[l * n + j];
            T[i * n + j] = a;
        }
    double s = adapt ? *scale : 1.0;
    for (int i = 0; i < n; i++)              /* (A P) @ A^T + scale Q */
        for (int j = 0; j < n; j++) {
            double a = 0.0;
            for (int l = 0; l < n; l++) a += T[i * n + l] * A[j * n + l];
            Pp[i * n + j] = adapt ? a + s * Q[i * n + j] : a + Q[i * n + j];
        }
    double innov = y - xp[0];
    double S = Pp[0] + r;
    for (int i = 0; i < n; i++) L[i] = Pp[i * n] / S;
    double ni = innov * innov / S;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) M[i * n + j] = Pp[i * n + j] - L[i] * Pp[j];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) P[i * n + j] = M[i * n + j] - (M[i * n] - r * L[i]) * L[j];
    for (int i = 0; i < n; i++) x[i] = xp[i] + L[i] * innov;
    *nis = ni;
    if (adapt) {
        *nis_mean = *nis_mean + k * (ni - *nis_mean);
        double v = *scale * pow(*nis_mean, k);
        *scale = dmin(dmax(v, lo), hi);
    }
}

typedef struct {
    Py_buffer b;
    int got;
} Buf;

static int get_buf(PyObject *o, Buf *buf, char fmt, Py_ssize_t count, const char *what, const char *name,
                   int writable) {
    int flags = PyBUF_FORMAT | PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, &buf->b, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "estimator C update: %s[%s] must be a C-contiguous%s array", what, name,
                     writable ? " writable" : "");
        return -1;
    }
    buf->got = 1;
    const char *f = buf->b.format ? buf->b.format : "B";
    if (*f == '<' || *f == '=' || *f == '@') f++;
    char have = *f;
    if (fmt == 'q' && have == 'l' && buf->b.itemsize == 8) have = 'q';
    if (have != fmt || buf->b.len != count * buf->b.itemsize) {
        PyErr_Format(PyExc_ValueError, "estimator C update: %s[%s] must hold %zd items of format '%c', got %zd of '%s'",
                     what, name, count, fmt, buf->b.len / (buf->b.itemsize ? buf->b.itemsize : 1), buf->b.format);
        return -1;
    }
    return 0;
}

/* A P A^T of 4 x 4 row-major matrices, (A P) first, as NumPy's F @ P @ F.T */
static void sandwich4(const double *A, const double *P, double *out) {
    double T[16];
    for (int a = 0; a < 4; a++)
        for (int b = 0; b < 4; b++) {
            double s = 0.0;
            for (int c = 0; c < 4; c++) s += A[a * 4 + c] * P[c * 4 + b];
            T[a * 4 + b] = s;
        }
    for (int a = 0; a < 4; a++)
        for (int b = 0; b < 4; b++) {
            double s = 0.0;
            for (int c = 0; c < 4; c++) s += T[a * 4 + c] * A[b * 4 + c];
            out[a * 4 + b] = s;
        }
}

/* _gate_ground_speed's tests of one vehicle's sample z against the body-velocity state before it:
 * finite, wild (beyond the sensor's speed bound: rejected always) and over the innovation gate */
static void gate(const double *z, const double *P, const double *x, const double *K, int *fin, int *wild, int *over) {
    double z0 = z[0], z1 = z[1];
    *fin = isfinite(z0) && isfinite(z1);
    *wild = *fin && (fabs(z0) > K[K_BV_VMAX] || fabs(z1) > K[K_BV_VMAX]);
    *over = 0;
    if (*fin && !*wild) {
        double rq = K[K_BV_R] + K[K_BV_QV];
        double s00 = P[0] + rq, s01 = P[1], s11 = P[5] + rq;
        double n0 = z0 - x[0], n1 = z1 - x[1];
        double nis = (s11 * n0 * n0 - 2 * s01 * n0 * n1 + s00 * n1 * n1) / (s00 * s11 - s01 * s01);
        *over = nis > K[K_BV_GATE];
    }
}

static PyObject *update(PyObject *self, PyObject *args) {
    PyObject *st, *rd, *ot, *cobj, *rest_obj;
    if (!PyArg_ParseTuple(args, "O!O!O!OO", &PyTuple_Type, &st, &PyTuple_Type, &rd, &PyTuple_Type, &ot, &cobj,
                          &rest_obj))
        return NULL;
    if (PyTuple_GET_SIZE(st) != N_STATE || PyTuple_GET_SIZE(rd) != N_READING || PyTuple_GET_SIZE(ot) != N_OUT) {
        PyErr_SetString(PyExc_ValueError, "estimator C update: state, readings and out must follow STATE, READING, OUT");
        return NULL;
    }
    Buf S[N_STATE] = {{{0}}}, Rb[N_READING] = {{{0}}}, O[N_OUT] = {{{0}}}, Cb = {{0}}, Tb = {{0}};
    PyObject *ret = NULL;
    Py_buffer *tb = NULL;
    /* the number of vehicles from the time column; the filters' order from the constants */
    if (PyObject_GetBuffer(PyTuple_GET_ITEM(rd, R_TIME), &Tb.b, PyBUF_SIMPLE) < 0) goto done;
    Tb.got = 1;
    tb = &Tb.b;
    const Py_ssize_t n = tb->len / 8;
    if (get_buf(cobj, &Cb, 'd', N_CONSTS, "consts", "", 0) < 0) goto done;
    const double *K = Cb.b.buf;
    const int nw = (int)K[K_W_ORDER];
    if (nw < 3 || nw > MAXO) {
        PyErr_SetString(PyExc_ValueError, "estimator C update: the wheel filter's order must be 3 to 12");
        goto done;
    }
    const Py_ssize_t m = n * NW;
    const Py_ssize_t st_count[N_STATE] = {m * nw, m * nw * nw, m, m, m, m * 3, m * 9, m, m, m, m, n * 3, n * 4, n * 16,
                                          n * 2, n, n, n, n * 3, n * 3, n, n * 2, n * 2, n, n, n, n, m, m, n, n * 2,
                                          n * 2};
    const char st_fmt[N_STATE] = {'d', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'q', 'd', 'd', 'd', 'd', 'q', 'q',
                                  'q', 'd', 'd', 'd', 'd', 'd', 'd', 'd', '?', 'q', 'd', 'd', 'q', 'd', 'd'};
    for (int i = 0; i < N_STATE; i++)
        if (get_buf(PyTuple_GET_ITEM(st, i), &S[i], st_fmt[i], st_count[i], "state", STATE_NAMES[i], 1) < 0) goto done;
    const Py_ssize_t rd_count[N_READING] = {n, m, m, m, n * 3, n * 3, n * 2};
    for (int i = 0; i < N_READING; i++)
        if (get_buf(PyTuple_GET_ITEM(rd, i), &Rb[i], 'd', rd_count[i], "readings", READING_NAMES[i], 0) < 0) goto done;
    const Py_ssize_t out_count[N_OUT] = {N_W * m, N_V * n * 3, n, m};
    const char out_fmt[N_OUT] = {'d', 'd', 'd', '?'};
    for (int i = 0; i < N_OUT; i++)
        if (get_buf(PyTuple_GET_ITEM(ot, i), &O[i], out_fmt[i], out_count[i], "out", OUT_NAMES[i], 1) < 0) goto done;
    {
        Buf rb = {{0}};
        int bad = get_buf(rest_obj, &rb, '?', n, "rest", "", 0);
        if (bad < 0) {
            if (rb.got) PyBuffer_Release(&rb.b);
            goto done;
        }
        const char *rest = rb.b.buf;

        double *wx = S[S_WHEEL_X].b.buf, *wP = S[S_WHEEL_P].b.buf, *wsc = S[S_WHEEL_SCALE].b.buf,
               *wnm = S[S_WHEEL_NIS_MEAN].b.buf, *wnis = S[S_WHEEL_NIS].b.buf;
        double *ax_ = S[S_ARM_X].b.buf, *aP = S[S_ARM_P].b.buf, *asc = S[S_ARM_SCALE].b.buf,
               *anm = S[S_ARM_NIS_MEAN].b.buf, *anis = S[S_ARM_NIS].b.buf;
        long long *enc_age = S[S_ENC_AGE].b.buf, *run_time = S[S_BV_RUN_TIME].b.buf,
                  *reject_run = S[S_BV_REJECT_RUN].b.buf, *since = S[S_BV_SINCE].b.buf,
                  *rls_updates = S[S_RLS_UPDATES].b.buf;
        long long *gs_rejected = S[S_GS_REJECTED].b.buf;
        double *run_z0 = S[S_BV_RUN_Z0].b.buf, *run_imu0 = S[S_BV_RUN_IMU0].b.buf;
        double *rpy_s = S[S_RPY].b.buf, *bvx = S[S_BV_X].b.buf, *bvP = S[S_BV_P].b.buf, *imu_v = S[S_BV_IMU_V].b.buf,
               *accel_last = S[S_ACCEL_LAST].b.buf, *gyro_last = S[S_GYRO_LAST].b.buf, *gs_t = S[S_GS_T].b.buf,
               *gs_v = S[S_GS_V].b.buf, *a_motion = S[S_A_MOTION].b.buf, *rls_c = S[S_RLS_C].b.buf,
               *rls_P = S[S_RLS_P].b.buf, *torque_prev = S[S_TORQUE_PREV].b.buf, *fz_prev = S[S_FZ_PREV].b.buf;
        char *low_slip = S[S_LOW_SLIP].b.buf;
        const double *t_r = Rb[R_TIME].b.buf, *enc = Rb[R_ENCODER].b.buf, *arm_r = Rb[R_ARM].b.buf,
                     *cmd_r = Rb[R_COMMAND].b.buf, *acc_r = Rb[R_ACCEL].b.buf, *gyr_r = Rb[R_GYRO].b.buf,
                     *gs_r = Rb[R_GROUND_SPEED].b.buf;
        double *ow = O[O_WHEEL].b.buf, *ov = O[O_VEC3].b.buf, *oc = O[O_C_ALPHA].b.buf;
        char *ocontact = O[O_CONTACT].b.buf;
        const double h = K[K_H];

        /* pass 1: is every vehicle's sample of the common case? (nothing changes here) */
        int common = 1;
        for (Py_ssize_t i = 0; i < n && common; i++) {
            for (int w = 0; w < NW; w++) {
                Py_ssize_t c = i * NW + w;
                if (!isfinite(enc[c]) || !isfinite(arm_r[c]) || !isfinite(cmd_r[c])) common = 0;
            }
            for (int a = 0; a < 3; a++) {
                double g = gyr_r[i * 3 + a];
                if (!(fabs(g) <= K[K_GYRO_RANGE]) || !isfinite(acc_r[i * 3 + a])) common = 0;
            }
            int fin, wild, over;
            gate(gs_r + i * 2, bvP + i * 16, bvx + i * 4, K, &fin, &wild, &over);
            if (over && (double)reject_run[i] >= K[K_BV_RELOCK]) common = 0;         /* a relock due */
            int accept = fin && !wild && !over;
            if (!accept && K[K_ODOMETRY] != 0.0 && (double)(since[i] + 1) > K[K_BV_STALE])
                common = 0;                                                           /* odometry due */
        }
        if (!common) {
            PyBuffer_Release(&rb.b);
            ret = Py_False;
            Py_INCREF(ret);
            goto done;
        }

        /* pass 2: the sample */
        const double *piv = K + K_PIV, *preload = K + K_PRELOAD, *ks = K + K_KS, *cd = K + K_CD, *ths = K + K_THS,
                     *thr = K + K_CONTACT;
        const double l = K[K_L], R = K[K_R];
        for (Py_ssize_t i = 0; i < n; i++) {
            double *o_w[N_W];
            for (int k = 0; k < N_W; k++) o_w[k] = ow + (Py_ssize_t)k * m + i * NW;
            double *o_v[N_V];
            for (int k = 0; k < N_V; k++) o_v[k] = ov + (Py_ssize_t)k * n * 3 + i * 3;
            double wheel_acc[NW], arm_acc[NW];
            /* part 1: _wheel_state (angle), _arm_state */
            for (int w = 0; w < NW; w++) {
                Py_ssize_t c = i * NW + w;
                enc_age[c] = 0;
                double angle = enc[c] * K[K_LSB];
                double *x = wx + c * nw;
                kf_channel(nw, K + K_WA, K + K_WQ, K[K_W_R], K[K_W_ADAPT] != 0.0, K[K_W_K], K[K_W_LO], K[K_W_HI], angle,
                           x, wP + c * nw * nw, wsc + c, wnm + c, wnis + c);
                o_w[W_WHEEL_ANGLE][w] = x[0];
                o_w[W_WHEEL_RATE][w] = x[1];
                wheel_acc[w] = x[2];
                double *xa = ax_ + c * 3;
                kf_channel(3, K + K_AA, K + K_AQ, K[K_A_R], K[K_A_ADAPT] != 0.0, K[K_A_K], K[K_A_LO], K[K_A_HI],
                           arm_r[c], xa, aP + c * 9, asc + c, anm + c, anis + c);
                o_w[W_ARM_ANGLE][w] = xa[0];
                o_w[W_ARM_RATE][w] = xa[1];
                arm_acc[w] = xa[2];
            }
            /* _imu: every axis read */
            const double *gy = gyr_r + i * 3, *ac = acc_r + i * 3;
            for (int a = 0; a < 3; a++) {
                gyro_last[i * 3 + a] = gy[a];
                accel_last[i * 3 + a] = ac[a];
                o_v[V_ANGULAR_VELOCITY][a] = gy[a];
            }
            const double gx = gy[0], gyy = gy[1], gz = gy[2];
            /* _gate_ground_speed: accepted, missing, or rejected (wild, or over the gate with no relock due) */
            double z0 = gs_r[i * 2], z1 = gs_r[i * 2 + 1];
            int fin, wild, over;
            gate(gs_r + i * 2, bvP + i * 16, bvx + i * 4, K, &fin, &wild, &over);
            if (wild) gs_rejected[i] += 1;
            if (over) {
                if (reject_run[i] == 0) {  /* a rejection run starts: its first sample and the IMU integral then */
                    run_z0[i * 2] = z0;
                    run_z0[i * 2 + 1] = z1;
                    run_imu0[i * 2] = imu_v[i * 2];
                    run_imu0[i * 2 + 1] = imu_v[i * 2 + 1];
                    run_time[i] = 0;
                }
                gs_rejected[i] += 1;
                reject_run[i] += 1;
            }
            fin = fin && !wild && !over;  /* the sample the filter takes */
            if (fin) {
                reject_run[i] = 0;
                since[i] = 0;
            } else {
                since[i] += 1;
            }
            /* _attitude with _motion_acceleration */
            double *am = a_motion + i * 2, *x4 = bvx + i * 4, *P4 = bvP + i * 16;
            if (fin) {
                double span = t_r[i] - gs_t[i];
                if (span > 0) {
                    double s = span;
                    double d0 = (z0 - gs_v[i * 2]) / s, d1 = (z1 - gs_v[i * 2 + 1]) / s;
                    double k = dmin(s / 0.3, 1.0);
                    am[0] = am[0] + k * (d0 - am[0]);
                    am[1] = am[1] + k * (d1 - am[1]);
                }
                gs_t[i] = t_r[i];
                gs_v[i * 2] = z0;
                gs_v[i * 2 + 1] = z1;
            }
            double amx = am[0] + -gz * x4[1], amy = am[1] + gz * x4[0];
            double axx = ac[0] - amx, ayy = ac[1] - amy, azz = ac[2];
            double *rp = rpy_s + i * 3;
            double rr = rp[0], p = rp[1], yw = rp[2];
            double sr = sin(rr), cr = cos(rr), sp = sin(p), cp = cos(p);
            cp = fabs(cp) > 1e-6 ? cp : 1e-6;
            double tp = sp / cp;
            double o0 = rr + h * (gx + sr * tp * gyy + cr * tp * gz);
            double o1 = p + h * (cr * gyy - sr * gz);
            double o2 = yw + h * (sr * gyy + cr * gz) / cp;
            if (axx * axx + ayy * ayy + azz * azz > K[K_AOK2]) {
                double k = rest[i] ? K[K_K_REST] : K[K_K_MOVE];
                double r2 = o0 + k * (atan2(ayy, azz) - o0);
                double p2 = o1 + k * (atan2(-axx, hypot(ayy, azz)) - o1);
                o0 = r2;
                o1 = p2;
            }
            rp[0] = o0;
            rp[1] = o1;
            rp[2] = o2;
            o_v[V_RPY][0] = o0;
            o_v[V_RPY][1] = o1;
            o_v[V_RPY][2] = o2;
            /* _body_velocity */
            const double G = K[K_G];
            double s_r = sin(o0), s_p = sin(o1), c_r = cos(o0), c_p = cos(o1);
            double gb0 = -G * -s_p, gb1 = -G * (s_r * c_p), gb2 = -G * (c_r * c_p);
            double ab0 = ac[0] + gb0, ab1 = ac[1] + gb1, ab2 = ac[2] + gb2;
            o_v[V_ACCELERATION][0] = ab0;
            o_v[V_ACCELERATION][1] = ab1;
            o_v[V_ACCELERATION][2] = ab2;
            double yaw = gz;
            double vx = x4[0], vy = x4[1], bx = x4[2], by = x4[3];
            double F[16] = {1.0, h * yaw, -h, 0.0, -h * yaw, 1.0, 0.0, -h, 0, 0, 1.0, 0, 0, 0, 0, 1.0};
            double dv0 = h * (ab0 - bx + yaw * vy), dv1 = h * (ab1 - by - yaw * vx);
            double xp[4] = {vx + dv0, vy + dv1, bx, by};
            imu_v[i * 2] += dv0;
            imu_v[i * 2 + 1] += dv1;
            run_time[i] += 1;
            double Pp[16];
            sandwich4(F, P4, Pp);
            Pp[0] += K[K_BV_QV];
            Pp[5] += K[K_BV_QV];
            Pp[10] += K[K_BV_QB];
            Pp[15] += K[K_BV_QB];
            if (fin) {
                double rv = K[K_BV_R];
                double s00 = Pp[0] + rv, s01 = Pp[1], s11 = Pp[5] + rv;
                double det = s00 * s11 - s01 * s01;
                double Si[4] = {s11 / det, -s01 / det, -s01 / det, s00 / det};
                double Kg[8];
                for (int a = 0; a < 4; a++)
                    for (int b = 0; b < 2; b++) Kg[a * 2 + b] = Pp[a * 4] * Si[b] + Pp[a * 4 + 1] * Si[2 + b];
                double e0 = z0 - xp[0], e1 = z1 - xp[1];
                double IK[16];
                for (int a = 0; a < 16; a++) IK[a] = (a % 5 == 0) ? 1.0 : 0.0;
                for (int a = 0; a < 4; a++) {
                    IK[a * 4] -= Kg[a * 2];
                    IK[a * 4 + 1] -= Kg[a * 2 + 1];
                }
                for (int a = 0; a < 4; a++) x4[a] = xp[a] + (Kg[a * 2] * e0 + Kg[a * 2 + 1] * e1);
                sandwich4(IK, Pp, P4);
                for (int a = 0; a < 4; a++)
                    for (int b = 0; b < 4; b++)
                        P4[a * 4 + b] += rv * (Kg[a * 2] * Kg[b * 2] + Kg[a * 2 + 1] * Kg[b * 2 + 1]);
            } else {
                for (int a = 0; a < 4; a++) x4[a] = xp[a];
                memcpy(P4, Pp, sizeof Pp);
            }
            double v0 = x4[0], v1 = x4[1];
            o_v[V_VELOCITY][0] = v0;
            o_v[V_VELOCITY][1] = v1;
            o_v[V_VELOCITY][2] = 0.0;
            /* _wheel_kinematics, _longitudinal_force, _motor_torque, _slip, _vertical_force (per wheel) */
            double fx[NW], zarm[NW], kk[NW], alpha[NW];
            for (int w = 0; w < NW; w++) {
                Py_ssize_t c = i * NW + w;
                double arm = o_w[W_ARM_ANGLE][w], arm_rate = o_w[W_ARM_RATE][w], wrate = o_w[W_WHEEL_RATE][w];
                double omega = wrate + gyy + arm_rate;
                double omega_dot = wheel_acc[w] + arm_acc[w];
                double ox = l * cos(arm), oz = -l * sin(arm);
                double rx = piv[w * 3] + ox, ry = piv[w * 3 + 1], rz = piv[w * 3 + 2] + oz;
                double vtx = v0 + (gyy * rz - gz * ry) + arm_rate * oz;
                double vty = v1 + (gz * rx - gx * rz);
                o_w[W_OMEGA][w] = omega;
                o_w[W_OMEGA_DOT][w] = omega_dot;
                o_w[W_VTX][w] = vtx;
                o_w[W_VTY][w] = vty;
                double fade = dmin(dmax(omega / K[K_OMEGA_EPS], -1.0), 1.0);
                double m_rr = -K[K_RR] * dmax(fz_prev[c], 0.0) * R * fade;
                fx[w] = (torque_prev[c] + m_rr - K[K_JW] * omega_dot) / R;
                /* ideal motor map on the wheel joint's rate */
                double u = dmin(dmax(cmd_r[c], -1.0), 1.0);
                double t = u * K[K_TMAX];
                double a = fabs(wrate);
                double lim = a * K[K_TMAX] > K[K_PMAX] ? K[K_PMAX] / dmax(a, 1e-300) : INFINITY;
                t = dmin(dmax(t, -lim), lim);
                double mf = (K[K_WMAX] - a) / K[K_FADE_W];
                double torque = (t * wrate > 0.0 && mf < 1.0) ? t * dmax(mf, 0.0) : t;
                torque_prev[c] = torque;
                o_w[W_TORQUE][w] = torque;
                double r_omega = omega * R;
                double denom = dmax(dmax(fabs(r_omega), fabs(vtx)), K[K_VEPS]);
                o_w[W_SLIP_RATIO][w] = (r_omega - vtx) / denom;
                alpha[w] = -atan(vty / dmax(fabs(vtx), K[K_VEPS]));
                double lever = l * cos(arm);
                if (fabs(lever) < K[K_SMALL]) lever = lever < 0 ? -K[K_SMALL] : K[K_SMALL];
                double lever_v = l * sin(arm);
                double susp = preload[w] - ks[w] * (arm - ths[w]) - cd[w] * arm_rate;
                double num = susp - lever_v * fx[w] + K[K_ME] * (lever_v * ac[0] + lever * ac[2]) - K[K_IP] * arm_acc[w];
                if (K[K_DRIVE_ARM] != 0.0) num = num - torque;
                zarm[w] = num / lever;
                kk[w] = lever_v / lever;
            }
            if (K[K_BALANCE] != 0.0) {                  /* forces._balance */
                const double mt = K[K_M];
                double sfx = fx[0], sk = kk[0], sz = zarm[0];
                for (int w = 1; w < NW; w++) sfx += fx[w];
                for (int w = 1; w < NW; w++) sk += kk[w];
                for (int w = 1; w < NW; w++) sz += zarm[w];
                double r_tot = sfx - mt * ac[0];
                double k_mean = sk / NW;
                double dk[NW], den;
                for (int w = 0; w < NW; w++) dk[w] = kk[w] - k_mean;
                den = dk[0] * dk[0];
                for (int w = 1; w < NW; w++) den += dk[w] * dk[w];
                double num = mt * ac[2] - sz - r_tot * k_mean;
                double mu = den > 1e-9 ? num / den : 0.0 / 1.0;
                for (int w = 0; w < NW; w++) zarm[w] = zarm[w] + kk[w] * (r_tot / NW + mu * dk[w]);
            }
            for (int w = 0; w < NW; w++) {
                Py_ssize_t c = i * NW + w;
                double fz = dmax(zarm[w], 0.0);
                fz_prev[c] = fz;
                o_w[W_FZ][w] = fz;
                o_w[W_FX][w] = fx[w];
            }
            /* _lateral_force, lateral method */
            double a_y = ab1;
            double phi = alpha[0];
            for (int w = 1; w < NW; w++) phi += alpha[w];
            if (isfinite(a_y) && isfinite(phi)) {
                int low = fabs(a_y) < K[K_RLS_AYLIM];
                int excited = fabs(phi) >= K[K_RLS_MIN];
                low_slip[i] = (char)low;
                if (low && excited) {
                    double y = K[K_RLS_M] * a_y;
                    double c0 = rls_c[i], P = rls_P[i], lam = K[K_RLS_LAM];
                    double k = P * phi / (lam + phi * phi * P);
                    rls_c[i] = dmin(dmax(c0 + k * (y - c0 * phi), K[K_RLS_LO]), K[K_RLS_HI]);
                    rls_P[i] = dmin((P - k * phi * P) / lam, K[K_RLS_PMAX]);
                    rls_updates[i] += 1;
                }
            }
            double c_alpha = rls_c[i];
            oc[i] = c_alpha;
            /* forces.wheel_contact */
            for (int w = 0; w < NW; w++) {
                int on = o_w[W_FZ][w] >= thr[w];
                ocontact[i * NW + w] = (char)on;
                double fy = c_alpha * alpha[w];
                o_w[W_SLIP_RATIO][w] = on ? o_w[W_SLIP_RATIO][w] : 0.0;
                o_w[W_SLIP_ANGLE][w] = on ? alpha[w] : 0.0;
                o_w[W_FY][w] = on ? fy : 0.0;
            }
        }
        PyBuffer_Release(&rb.b);
        ret = Py_True;
        Py_INCREF(ret);
    }
done:
    for (int i = 0; i < N_STATE; i++) if (S[i].got) PyBuffer_Release(&S[i].b);
    for (int i = 0; i < N_READING; i++) if (Rb[i].got) PyBuffer_Release(&Rb[i].b);
    for (int i = 0; i < N_OUT; i++) if (O[i].got) PyBuffer_Release(&O[i].b);
    if (Cb.got) PyBuffer_Release(&Cb.b);
    if (Tb.got) PyBuffer_Release(&Tb.b);
    return ret;
}

static PyObject *names(const char **list, int count) {
    PyObject *t = PyTuple_New(count);
    if (!t) return NULL;
    for (int i = 0; i < count; i++) {
        PyObject *s = PyUnicode_FromString(list[i]);
        if (!s) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, i, s);
    }
    return t;
}

static PyMethodDef methods[] = {
    {"update", update, METH_VARARGS,
     "update(state, readings, out, consts, rest) -> bool: one sample of BatchEstimator.update in the common case "
     "(False, nothing changed, where the sample is not)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_estimator",
                                    "C implementation of BatchEstimator.update's common case", -1, methods};

PyMODINIT_FUNC PyInit__estimator(void) {
    PyObject *mod = PyModule_Create(&module);
    if (!mod) return NULL;
    if (PyModule_AddObject(mod, "STATE", names(STATE_NAMES, N_STATE)) < 0 ||
        PyModule_AddObject(mod, "READING", names(READING_NAMES, N_READING)) < 0 ||
        PyModule_AddObject(mod, "OUT", names(OUT_NAMES, N_OUT)) < 0 ||
        PyModule_AddObject(mod, "WHEEL_FIELDS", names(WHEEL_NAMES, N_W)) < 0 ||
        PyModule_AddObject(mod, "VEC3_FIELDS", names(VEC3_NAMES, N_V)) < 0 ||
        PyModule_AddObject(mod, "CONSTS", names(CONST_NAMES, N_SCALARS)) < 0 ||
        PyModule_AddIntConstant(mod, "N_CONSTS", N_CONSTS) < 0 || PyModule_AddIntConstant(mod, "MAX_ORDER", MAXO) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
