"""Numba or C for the estimator's per-sample arithmetic: the measurement behind the choice.

The estimator's update is NumPy over arrays of 6 (one vehicle) to 96 (sixteen) elements, so its
cost is per-call overhead, not arithmetic. This script times one representative stage, the Taylor
Kalman filter of eq. (14)-(15) (predict, Joseph-form update, adaptive process noise: the wheel
filter at order 4 and the arm filter at order 3, each over 6 N channels), in three forms within one
run, alternating their order:

* ``numpy``: :class:`rvas_gym.estimation.kalman.TaylorKalmanFilter` as the estimator runs it;
* ``numba``: the same statements as loops under ``numba.njit`` (in place, one call per filter);
* ``c``: the same loops in C, a CPython extension built here with the package's flags (``-O2
  -ffp-contract=off``), arrays passed by the buffer protocol.

It also records numba's cold compile time (what every fresh process pays without a cache) and the
largest difference of each form from NumPy's states after the run (rounding only).

    python scripts/compiled_choice.py --out docs/estimator/compiled-choice.json

Needs ``numba`` (not a dependency of the package) and a C compiler.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import numpy as np

from rvas_gym.estimation.kalman import TaylorKalmanFilter

C_SRC = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
/* kf(x, P, y, A, Q, scale, nis_mean, skipped, nis, r, k, lo, hi): one predict + update, in place */
static PyObject *kf(PyObject *self, PyObject *args) {
    PyObject *o[9]; double r, k, lo, hi;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOdddd", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &r, &k, &lo, &hi)) return NULL;
    Py_buffer b[9]; int got = 0; PyObject *ret = NULL;
    for (; got < 9; got++)
        if (PyObject_GetBuffer(o[got], &b[got], PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) goto done;
    {
    double *x = b[0].buf, *P = b[1].buf, *y = b[2].buf, *A = b[3].buf, *Q = b[4].buf, *s = b[5].buf,
           *nm = b[6].buf, *nis = b[8].buf;
    long *skipped = b[7].buf;
    Py_ssize_t m = b[2].len / 8, n = 0;
    while ((n + 1) * (n + 1) * 8 <= b[3].len) n++;
    double xp[16], T[256], Pp[256], L[16], M[256];
    for (Py_ssize_t c = 0; c < m; c++) {
        double *xc = x + c * n, *Pc = P + c * n * n;
        for (int i = 0; i < n; i++) { double a = 0; for (int j = 0; j < n; j++) a += xc[j] * A[i * n + j]; xp[i] = a; }
        for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) { double a = 0;
            for (int l = 0; l < n; l++) a += A[i * n + l] * Pc[l * n + j]; T[i * n + j] = a; }
        for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) { double a = 0;
            for (int l = 0; l < n; l++) a += T[i * n + l] * A[j * n + l]; Pp[i * n + j] = a + s[c] * Q[i * n + j]; }
        double yc = y[c];
        int ok = isfinite(yc);
        if (!ok) skipped[c] += 1;
        double innov = ok ? yc - xp[0] : 0.0;
        double S = Pp[0] + r;
        for (int i = 0; i < n; i++) L[i] = Pp[i * n] / S;
        double ni = innov * innov / S;
        if (ok) {
            for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) M[i * n + j] = Pp[i * n + j] - L[i] * Pp[j];
            for (int i = 0; i < n; i++) for (int j = 0; j < n; j++) Pc[i * n + j] = M[i * n + j] - (M[i * n] - r * L[i]) * L[j];
            for (int i = 0; i < n; i++) xc[i] = xp[i] + L[i] * innov;
            nis[c] = ni;
        } else {
            for (int i = 0; i < n * n; i++) Pc[i] = Pp[i];
            for (int i = 0; i < n; i++) xc[i] = xp[i];
            nis[c] = NAN;
        }
        nm[c] = nm[c] + k * ((ok ? ni : nm[c]) - nm[c]);
        double v = s[c] * pow(nm[c], k);
        s[c] = v < lo ? lo : (v > hi ? hi : v);
    }
    }
    ret = Py_None; Py_INCREF(ret);
done:
    for (int i = 0; i < got; i++) PyBuffer_Release(&b[i]);
    return ret;
}
static PyMethodDef M_[] = {{"kf", kf, METH_VARARGS, ""}, {NULL, NULL, 0, NULL}};
static struct PyModuleDef D = {PyModuleDef_HEAD_INIT, "_choice", NULL, -1, M_};
PyMODINIT_FUNC PyInit__choice(void) { return PyModule_Create(&D); }
"""


def build_c(tmp: Path):
    src = tmp / "_choice.c"
    src.write_text(C_SRC)
    so = tmp / ("_choice" + sysconfig.get_config_var("EXT_SUFFIX"))
    cc = sysconfig.get_config_var("CC").split()[0]
    subprocess.run([cc, "-O2", "-ffp-contract=off", "-shared", "-fPIC", f"-I{sysconfig.get_paths()['include']}",
                    str(src), "-o", str(so)], check=True)
    sys.path.insert(0, str(tmp))
    import _choice
    return _choice.kf


def numba_kf():
    import numba

    @numba.njit(cache=False)
    def kf(x, P, y, A, Q, s, nm, skipped, nis, r, k, lo, hi):
        m, n = x.shape
        xp = np.empty(n)
        T = np.empty((n, n))
        Pp = np.empty((n, n))
        L = np.empty(n)
        M = np.empty((n, n))
        for c in range(m):
            for i in range(n):
                a = 0.0
                for j in range(n):
                    a += x[c, j] * A[i, j]
                xp[i] = a
            for i in range(n):
                for j in range(n):
                    a = 0.0
                    for l in range(n):
                        a += A[i, l] * P[c, l, j]
                    T[i, j] = a
            for i in range(n):
                for j in range(n):
                    a = 0.0
                    for l in range(n):
                        a += T[i, l] * A[j, l]
                    Pp[i, j] = a + s[c] * Q[i, j]
            yc = y[c]
            ok = np.isfinite(yc)
            if not ok:
                skipped[c] += 1
            innov = yc - xp[0] if ok else 0.0
            S = Pp[0, 0] + r
            for i in range(n):
                L[i] = Pp[i, 0] / S
            ni = innov * innov / S
            if ok:
                for i in range(n):
                    for j in range(n):
                        M[i, j] = Pp[i, j] - L[i] * Pp[0, j]
                for i in range(n):
                    for j in range(n):
                        P[c, i, j] = M[i, j] - (M[i, 0] - r * L[i]) * L[j]
                for i in range(n):
                    x[c, i] = xp[i] + L[i] * innov
                nis[c] = ni
            else:
                P[c] = Pp
                x[c] = xp
                nis[c] = np.nan
            nm[c] = nm[c] + k * ((ni if ok else nm[c]) - nm[c])
            v = s[c] * nm[c] ** k
            s[c] = lo if v < lo else (hi if v > hi else v)
    return kf


class Compiled:
    """A TaylorKalmanFilter's state driven by a compiled ``kf``."""

    def __init__(self, ref: TaylorKalmanFilter, fn):
        self.f, self.fn = ref, fn
        self.x, self.P = ref.x.copy(), np.ascontiguousarray(ref.P.copy())
        self.s, self.nm = ref.noise_scale.copy(), ref.nis_mean.copy()
        self.skipped, self.nis = np.zeros(ref.m, np.int64), np.zeros(ref.m)
        self.A, self.Q = np.ascontiguousarray(ref.A), np.ascontiguousarray(ref.Q)
        self.k = ref.h / ref.adaptive_tau
        self.lo, self.hi = ref.adaptive_bounds

    def update(self, y):
        self.fn(self.x, self.P, y, self.A, self.Q, self.s, self.nm, self.skipped, self.nis, self.f.r, self.k,
                self.lo, self.hi)
        return self.x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    import numba

    t0 = time.perf_counter()
    nkf = numba_kf()
    probe = TaylorKalmanFilter(4, 0.01, 1e3, 1e-6, channels=6, adaptive_tau=2.0)
    Compiled(probe, nkf).update(np.zeros(6))
    numba_compile_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        ckf = build_c(Path(tmp))
        rng = np.random.default_rng(0)
        out = {"numba": numba.__version__, "numpy": np.__version__, "numba_cold_compile_s": numba_compile_s,
               "samples": args.samples, "rounds": args.rounds, "cases": {}}
        for n_veh in (1, 16):
            for order in (4, 3):
                m = 6 * n_veh
                ys = np.cumsum(rng.normal(0, 0.01, (args.samples, m)), axis=0)
                ys[rng.random(ys.shape) < 0.01] = np.nan
                make = lambda: TaylorKalmanFilter(order, 0.01, 1e3, 1e-6, channels=m, adaptive_tau=2.0)
                forms = {"numpy": make(), "numba": Compiled(make(), nkf), "c": Compiled(make(), ckf)}
                times = {k: [] for k in forms}
                for rnd in range(args.rounds):
                    order_ = list(forms) if rnd % 2 == 0 else list(forms)[::-1]
                    for k in order_:
                        f = forms[k]
                        t = time.perf_counter()
                        for y in ys:
                            f.update(y)
                        times[k].append((time.perf_counter() - t) / len(ys))
                med = {k: float(np.median(v)) * 1e6 for k, v in times.items()}
                ref = forms["numpy"].x
                diff = {k: float(np.max(np.abs(forms[k].x - ref) / np.maximum(np.abs(ref), 1e-12)))
                        for k in ("numba", "c")}
                case = f"N={n_veh} order={order}"
                out["cases"][case] = {"us_per_update": med, "numpy_over": {k: med["numpy"] / med[k] for k in ("numba", "c")},
                                      "c_over_numba": med["numba"] / med["c"], "max_rel_diff_x": diff}
                print(case, {k: round(v, 2) for k, v in med.items()}, "max rel diff", diff, flush=True)
    print(f"numba cold compile {numba_compile_s:.2f} s")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
