#!/usr/bin/env python3
"""NumPy/SciPy reference timings for csgn-gp (BENCHMARKS.md, section csgn-gp).

The straightforward way to sample the paper's GP prior: for every channel c, build the T0 x T0 RBF
kernel with sigma_c = c / C0 * base_scale, factor it by Cholesky (adding the smallest jitter
1e-12 * 10^k that succeeds, as csgn-gp does), then multiply the factor by a standard-normal vector.
A conditional sample by the same straightforward route: per channel, the dense conditional covariance
of the unknown steps and its Cholesky factor.

Run single-threaded, next to the Rust bench, in the same session:

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 python3 bench/gp_reference.py

For T0 = 4096 (and the conditional case) only a subset of channels is timed and the time is
extrapolated linearly to all 1024 channels; the printout says which.
"""

import argparse
import time

import numpy as np
import scipy.linalg as sl

JITTERS = [0.0] + [1e-12 * 10**k for k in range(9)]


def kernel(sigma, t, t2):
    d = t[:, None] - t2[None, :]
    return np.exp(-(d * d) / (2.0 * sigma * sigma))


FAILED_FACTORIZATIONS = [0]


def cholesky_jitter(a):
    for jitter in JITTERS:
        try:
            return np.linalg.cholesky(a + jitter * np.eye(a.shape[0]))
        except np.linalg.LinAlgError:
            FAILED_FACTORIZATIONS[0] += 1
    raise RuntimeError("cholesky failed with every jitter")


def sample_prior(channels, n_channels, base_scale, n_steps, rng):
    t = np.arange(n_steps, dtype=np.float64)
    out = np.empty((len(channels), n_steps))
    for row, c in enumerate(channels):
        sigma = (c + 1) / n_channels * base_scale
        factor = cholesky_jitter(kernel(sigma, t, t))
        out[row] = factor @ rng.standard_normal(n_steps)
    return out


def sample_conditional(channels, n_channels, base_scale, n_observed, n_unknown, rng):
    n_steps = n_observed + n_unknown
    t = np.arange(n_steps, dtype=np.float64)
    obs, unk = t[:n_observed], t[n_observed:]
    out = np.empty((len(channels), n_unknown))
    for row, c in enumerate(channels):
        sigma = (c + 1) / n_channels * base_scale
        z_obs = rng.standard_normal(n_observed)
        a = kernel(sigma, obs, obs) + 1e-10 * np.eye(n_observed)
        k_uo = kernel(sigma, unk, obs)
        cho = sl.cho_factor(a, lower=True)
        mean = k_uo @ sl.cho_solve(cho, z_obs)
        cov = kernel(sigma, unk, unk) - k_uo @ sl.cho_solve(cho, k_uo.T)
        out[row] = mean + cholesky_jitter(cov) @ rng.standard_normal(n_unknown)
    return out


def timed(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--channels", type=int, default=1024)
    parser.add_argument("--base-scale", type=float, default=100.0)
    parser.add_argument("--subset-4096", type=int, default=8, help="channels timed at T0 = 4096")
    parser.add_argument("--subset-conditional", type=int, default=16, help="channels timed, conditional")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = args.channels
    for n_steps in [4, 64, 563, 4096]:
        FAILED_FACTORIZATIONS[0] = 0
        if n_steps == 4096:
            # Spread the subset over the spectrum, so short and long length scales are both timed.
            subset = list(np.linspace(0, n - 1, args.subset_4096).astype(int))
            secs = timed(lambda: sample_prior(subset, n, args.base_scale, n_steps, rng), 1)
            total = secs * n / len(subset)
            print(f"prior T0={n_steps}: {secs:.3f} s for {len(subset)} channels, "
                  f"extrapolated {total:.1f} s for {n} channels")
        else:
            repeats = 3 if n_steps < 563 else 1
            secs = timed(lambda: sample_prior(range(n), n, args.base_scale, n_steps, rng), repeats)
            print(f"prior T0={n_steps}: {secs:.4f} s for {n} channels")
        print(f"  (failed factorizations retried with a larger jitter: {FAILED_FACTORIZATIONS[0]})")
    subset = list(np.linspace(0, n - 1, args.subset_conditional).astype(int))
    secs = timed(lambda: sample_conditional(subset, n, args.base_scale, 32, 2000, rng), 1)
    print(f"conditional 32 observed + 2000 unknown: {secs:.3f} s for {len(subset)} channels, "
          f"extrapolated {secs * n / len(subset):.1f} s for {n} channels")


if __name__ == "__main__":
    main()
