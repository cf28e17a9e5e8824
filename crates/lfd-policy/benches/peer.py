#!/usr/bin/env python3
"""Python peer of the lfd-policy benchmarks: the same LWR predictions and
LOOCV, on the same data, with NumPy (vectorized) and scikit-learn
(KNeighborsRegressor with a Gaussian weight callable).

Run after the Rust bench, on one core:

    taskset -c 0 cargo bench -p lfd-policy --bench policy
    taskset -c 0 python3 crates/lfd-policy/benches/peer.py

It reads target/lfd-bench/*.json and the arrays beside them, prints a
side-by-side table, and writes target/lfd-bench/peer-report.md. Installs
numpy and scikit-learn with pip if they are missing.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

# One core, like the Rust side: no BLAS thread pools.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

try:
    import numpy as np
    import sklearn
    from sklearn.neighbors import KNeighborsRegressor
except ImportError:
    subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", "numpy", "scikit-learn"])
    import numpy as np
    import sklearn
    from sklearn.neighbors import KNeighborsRegressor

OUT = Path(__file__).resolve().parents[3] / "target" / "lfd-bench"
TIMED_QUERIES = 400


def load(name):
    meta = json.loads((OUT / f"{name}.json").read_text())
    d, a = meta["obs_dim"], meta["action_dim"]
    obs = np.fromfile(OUT / f"{name}.obs.f64", dtype="<f8").reshape(-1, d)
    act = np.fromfile(OUT / f"{name}.act.f64", dtype="<f8").reshape(-1, a)
    queries = np.fromfile(OUT / f"{name}.queries.f64", dtype="<f8").reshape(-1, d)
    rust_pred = np.fromfile(OUT / f"{name}.pred.f64", dtype="<f8").reshape(-1, a)
    lo, rng = np.array(meta["obs_min"]), np.array(meta["obs_range"])
    return meta, (obs - lo) / rng, act, (queries - lo) / rng, rust_pred


def lwr_one(u, act, q, h):
    """Exact LWR at one scaled query, stabilized like the Rust code."""
    d2 = ((u - q) ** 2).sum(axis=1)
    w = np.exp(-(d2 - d2.min()) / (h * h))
    return w @ act / w.sum()


def lwr_batch(u, act, qs, h, chunk=256):
    out = np.empty((len(qs), act.shape[1]))
    uu = (u * u).sum(axis=1)
    for s in range(0, len(qs), chunk):
        q = qs[s : s + chunk]
        d2 = np.maximum(uu[None, :] - 2.0 * q @ u.T + (q * q).sum(axis=1)[:, None], 0.0)
        w = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (h * h))
        out[s : s + chunk] = (w @ act) / w.sum(axis=1, keepdims=True)
    return out


def loocv_numpy(u, act, grid, chunk=500):
    """Naive LOOCV, vectorized: the same score as lfd_policy::loocv_naive."""
    n = len(u)
    rng = act.max(axis=0) - act.min(axis=0)
    rng[rng <= 0] = 1.0
    uu = (u * u).sum(axis=1)
    sums = np.zeros(len(grid))
    for s in range(0, n, chunk):
        q = u[s : s + chunk]
        d2 = np.maximum(uu[None, :] - 2.0 * q @ u.T + uu[s : s + chunk, None], 0.0)
        idx = np.arange(len(q))
        d2[idx, s + idx] = np.inf  # leave one out
        excess = d2 - d2.min(axis=1, keepdims=True)
        for c, h in enumerate(grid):
            w = np.exp(-excess / (h * h))
            pred = (w @ act) / w.sum(axis=1, keepdims=True)
            sums[c] += (((pred - act[s : s + chunk]) / rng) ** 2).sum()
    return sums / n


def latencies_us(fn, queries):
    for q in queries[:50]:
        fn(q)
    out = []
    for q in queries:
        t = time.perf_counter_ns()
        fn(q)
        out.append((time.perf_counter_ns() - t) / 1e3)
    out.sort()
    return out


def pct(v, p):
    return v[min(len(v) - 1, round((len(v) - 1) * p))]


def main():
    rows = []

    def row(*cells):
        line = "| " + " | ".join(cells) + " |"
        print(line)
        rows.append(line)

    print(f"numpy {np.__version__}, scikit-learn {sklearn.__version__}, python {sys.version.split()[0]}")
    row("figure", "Rust (lfd-policy)", "Python peer", "Rust speed-up")
    row("---", "---", "---", "---")
    for name in ("d15k-6d", "d900-3d"):
        meta, u, act, qs, rust_pred = load(name)
        h, rust = meta["bandwidth"], meta["rust"]
        act_rng = act.max(axis=0) - act.min(axis=0)
        n = len(u)

        # NumPy, one query at a time (what a 30 Hz controller does).
        lat = latencies_us(lambda q: lwr_one(u, act, q, h), qs[:TIMED_QUERIES])
        exact = np.array([lwr_one(u, act, q, h) for q in qs])
        dev = (np.abs(exact - rust_pred) / act_rng).max()
        row(
            f"{name}: predict per query, NumPy exact LWR",
            f"median {rust['predict_median_us']:.2f} us",
            f"median {pct(lat, 0.5):.1f} us, p99 {pct(lat, 0.99):.1f} us (max dev. from Rust {dev:.1e} of range)",
            f"{pct(lat, 0.5) / rust['predict_median_us']:.0f}x",
        )
        # NumPy, batched (amortized per query; a controller cannot batch).
        t = time.perf_counter()
        batch = lwr_batch(u, act, qs, h)
        per_q = (time.perf_counter() - t) / len(qs) * 1e6
        dev_b = (np.abs(batch - rust_pred) / act_rng).max()
        row(
            f"{name}: predict, NumPy batched {len(qs)} queries (amortized)",
            f"median {rust['predict_median_us']:.2f} us",
            f"{per_q:.1f} us per query (max dev. {dev_b:.1e})",
            f"{per_q / rust['predict_median_us']:.0f}x",
        )
        # scikit-learn KNN regressor with Gaussian weights over k neighbours.
        k = min(n, 500)
        knn = KNeighborsRegressor(
            n_neighbors=k,
            algorithm="kd_tree",
            weights=lambda d: np.exp(-(d * d - (d[:, :1] * d[:, :1])) / (h * h)),
        ).fit(u, act)
        lat_k = latencies_us(lambda q: knn.predict(q[None, :]), qs[:TIMED_QUERIES])
        dev_k = (np.abs(knn.predict(qs) - rust_pred) / act_rng).max()
        row(
            f"{name}: predict per query, sklearn KNeighborsRegressor(k={k}, Gaussian weights)",
            f"median {rust['predict_median_us']:.2f} us",
            f"median {pct(lat_k, 0.5):.1f} us (max dev. {dev_k:.1e})",
            f"{pct(lat_k, 0.5) / rust['predict_median_us']:.0f}x",
        )
        # LOOCV over the same 16 bandwidths.
        prefix = meta["naive_points"]
        if prefix < n:
            pu, pa = u[:prefix], act[:prefix]
            # The Rust prefix was rescaled on its own range; do the same.
            raw = pu * np.array(meta["obs_range"]) + np.array(meta["obs_min"])
            lo, r = raw.min(axis=0), raw.max(axis=0) - raw.min(axis=0)
            r[r <= 0] = 1.0
            pu = (raw - lo) / r
            t = time.perf_counter()
            mse = loocv_numpy(pu, pa, meta["prefix_grid"])
            t_p = time.perf_counter() - t
            rel = np.max(np.abs(mse - np.array(rust["loocv_prefix_mse"])) / mse)
            row(
                f"{name}: LOOCV, 16 bandwidths, first {prefix} points, NumPy vectorized naive",
                f"{rust['loocv_prefix_s']:.3f} s",
                f"{t_p:.2f} s (max rel. score diff from Rust {rel:.1e})",
                f"{t_p / rust['loocv_prefix_s']:.0f}x",
            )
        t = time.perf_counter()
        mse = loocv_numpy(u, act, meta["grid"])
        t_full = time.perf_counter() - t
        rel = np.max(np.abs(mse - np.array(rust["loocv_mse"])) / mse)
        best = meta["grid"][int(np.argmin(mse))]
        row(
            f"{name}: LOOCV, 16 bandwidths, all {n} points, NumPy vectorized naive",
            f"{rust['loocv_s']:.3f} s",
            f"{t_full:.2f} s (max rel. score diff {rel:.1e}; best h {best:.4f} vs Rust {rust['loocv_best']:.4f})",
            f"{t_full / rust['loocv_s']:.0f}x",
        )
    tmp = OUT / "peer-report.md.tmp"
    tmp.write_text("\n".join(rows) + "\n")
    tmp.replace(OUT / "peer-report.md")


if __name__ == "__main__":
    main()
