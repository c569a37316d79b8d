"""Agreement of gestus's ε-SVR solver with scikit-learn's SVR (libsvm).

Both fit the same seeded data (6-D Gaussian inputs, a smooth non-linear
target with noise, clipped to [-1, 1] like affect) with RBF kernel, C = 10,
epsilon = 0.1, gamma = 'scale' (computed here, passed to both), at the same
stopping tolerance; the script prints the RMS and max difference of their
predictions on held-out points, and both fit times.

Usage (from the repository root; see README.md beside this script):
    python3 -m venv ~/.cache/gestus-svr-venv
    ~/.cache/gestus-svr-venv/bin/pip install scikit-learn numpy
    ~/.cache/gestus-svr-venv/bin/python tools/svr-vs-sklearn/svr_vs_sklearn.py [N_TRAIN ...]
It builds and runs the example `svr_csv` (`cargo build --release --example
svr_csv`). Default sizes: 1000 and 3000 training points, tolerances 1e-3
(libsvm's default) and 1e-6.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from sklearn.svm import SVR

N_TEST = 500
DIMS = 6


def data(n, seed=7):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n + N_TEST, DIMS))
    y = np.tanh(0.6 * x[:, 0] - 0.4 * x[:, 1] * x[:, 2] + 0.3 * np.sin(2 * x[:, 3]))
    y = np.clip(y + 0.2 * rng.standard_normal(n + N_TEST), -1.0, 1.0)
    return x[:n], y[:n], x[n:], y[n:]


def write(path, x, y):
    np.savetxt(path, np.c_[x, y], delimiter=",", header=",".join(
        [f"x{i}" for i in range(DIMS)] + ["y"]), comments="", fmt="%.17g")


def main():
    sizes = [int(a) for a in sys.argv[1:]] or [1000, 3000]
    root = Path(__file__).resolve().parents[2]
    subprocess.run(["cargo", "build", "--release", "--example", "svr_csv"],
                   cwd=root, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", root / "target"))
    exe = target / "release" / "examples" / "svr_csv"
    print(f"{'n':>6} {'tol':>7} {'rms diff':>10} {'max diff':>10} "
          f"{'sklearn s':>9} {'gestus s':>9} {'SVs':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for n in sizes:
            x, y, xt, yt = data(n)
            gamma = 1.0 / (DIMS * x.var())
            write(tmp / "train.csv", x, y)
            write(tmp / "test.csv", xt, yt)
            for tol in (1e-3, 1e-6):
                t0 = time.perf_counter()
                sk = SVR(kernel="rbf", C=10.0, epsilon=0.1, gamma=gamma, tol=tol,
                         cache_size=200).fit(x, y)
                t_sk = time.perf_counter() - t0
                p_sk = sk.predict(xt)
                t0 = time.perf_counter()
                subprocess.run([str(exe), str(tmp / "train.csv"), str(tmp / "test.csv"),
                                str(tmp / "out.csv"), repr(float(gamma)), repr(tol)],
                               check=True, stderr=subprocess.DEVNULL)
                t_rs = time.perf_counter() - t0
                p_rs = np.loadtxt(tmp / "out.csv")
                d = p_rs - p_sk
                print(f"{n:>6} {tol:>7.0e} {np.sqrt(np.mean(d * d)):>10.2e} "
                      f"{np.abs(d).max():>10.2e} {t_sk:>9.2f} {t_rs:>9.2f} "
                      f"{len(sk.support_):>6}")


if __name__ == "__main__":
    main()
