"""Benchmark of the two-anchor solvers: gait cycles per second per core.

Measures the fast event-driven numba solver (one thread = one core, and all threads) on
the paper's parameter space (10-250 Hz, gamma 0-1, deterministic and stochastic with the
Fig. 9 claw fit and beta = 0.3), and the independent solve_ivp reference solver in the
same run on a subset, checking that both agree to 1e-6 relative in mean speed ("matched
accuracy"). Warm-up cycles and early exit are off, so every counted cycle is simulated.

    .venv/bin/python benchmarks/bench_model.py [--cycles 1000] [--ref-sets 8] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

from threep_analysis.model.params import ClawSlipModel, a_plus_from_force_scale
from threep_analysis.model.reference import reference_mean_speed
from threep_analysis.model.solver import mean_speed_batch

A = 0.89
A_PLUS = a_plus_from_force_scale(150.0, A)


def _sets(n_freq: int) -> tuple[np.ndarray, np.ndarray]:
    f = np.linspace(10.0, 250.0, n_freq)
    g = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    G, F = np.meshgrid(g, f, indexing="ij")
    return G.ravel(), F.ravel()


def _time(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=1000, help="gait cycles per parameter set")
    ap.add_argument("--freqs", type=int, default=241, help="frequencies per gamma (10-250 Hz)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ref-sets", type=int, default=8, help="parameter sets for the reference")
    ap.add_argument("--ref-cycles", type=int, default=10)
    ap.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = ap.parse_args()

    gam, freq = _sets(args.freqs)
    n_sets = gam.size
    rng = np.random.default_rng(0)
    u = rng.random(2 * args.cycles)
    flags = u[None, :] < ClawSlipModel()(freq)[:, None]

    def det():
        return mean_speed_batch(A, A_PLUS, gam, freq, n_cycles=args.cycles, n_warmup=0, early_exit=False)

    def sto():
        return mean_speed_batch(A, A_PLUS, gam, freq, beta=0.3, slip_flags=flags,
                                n_cycles=args.cycles, n_warmup=0)

    det()
    sto()  # compile / load the cache outside the timing
    total_threads = numba.get_num_threads()
    res: dict = {"n_sets": int(n_sets), "cycles_per_set": args.cycles,
                 "machine": platform.processor() or platform.machine(), "threads_available": total_threads}
    for label, threads in (("1 thread", 1), (f"{total_threads} threads", total_threads)):
        numba.set_num_threads(threads)
        t_det = _time(det, args.repeats)
        t_sto = _time(sto, args.repeats)
        cyc = n_sets * args.cycles
        res[f"fast_deterministic_cycles_per_s_{threads}t"] = cyc / t_det
        res[f"fast_stochastic_cycles_per_s_{threads}t"] = cyc / t_sto
        print(f"fast solver, {label}: deterministic {cyc / t_det:.3e} cycles/s, "
              f"stochastic {cyc / t_sto:.3e} cycles/s  ({cyc} cycles, best of {args.repeats})")
    numba.set_num_threads(1)

    # reference on a subset spread over the grid, same definitions, same cycles; at
    # several tolerances, to find the loosest one that still matches to 1e-6 (matched
    # accuracy: the fast solver is exact to rounding)
    idx = np.linspace(0, n_sets - 1, args.ref_sets).round().astype(int)
    nc = args.ref_cycles
    fast_1t = 0.5 * (res["fast_deterministic_cycles_per_s_1t"] + res["fast_stochastic_cycles_per_s_1t"])
    res["reference"] = {}
    matched = None
    for tol in (1e-12, 1e-9, 1e-6):
        ref_t = 0.0
        worst = 0.0
        for i in idx:
            fl = flags[i, : 2 * nc]
            for stochastic in (False, True):
                t0 = time.perf_counter()
                r = reference_mean_speed(A, A_PLUS, gam[i], freq[i], beta=0.3,
                                         slip_flags=fl if stochastic else None, n_cycles=nc,
                                         n_warmup=0, rtol=tol, atol=tol)
                ref_t += time.perf_counter() - t0
                v = float(mean_speed_batch(A, A_PLUS, gam[i], freq[i], beta=0.3,
                                           slip_flags=fl if stochastic else None, n_cycles=nc,
                                           n_warmup=0, early_exit=False))
                worst = max(worst, abs(v / r - 1.0))
        ref_cycles = 2 * len(idx) * nc
        rate = ref_cycles / ref_t
        res["reference"][f"{tol:g}"] = {"cycles_per_s": rate, "max_rel_diff": worst,
                                        "speedup_1t": fast_1t / rate, "cycles": ref_cycles}
        print(f"reference solve_ivp DOP853 rtol=atol={tol:g}: {rate:.3e} cycles/s "
              f"({ref_cycles} cycles, {2 * len(idx)} runs); max rel. diff vs fast {worst:.2e}; "
              f"fast(1 thread)/reference = {fast_1t / rate:.3e}x")
        if worst <= 1e-6:
            matched = tol
    if matched is not None:
        m = res["reference"][f"{matched:g}"]
        res["matched_accuracy_tolerance"] = matched
        res["speedup_1t_vs_reference_matched"] = m["speedup_1t"]
        print(f"matched accuracy (<= 1e-6): loosest reference tolerance {matched:g}, "
              f"speed-up {m['speedup_1t']:.3e}x per core")
    if args.json:
        from threep_analysis.atomic import write_json
        write_json(args.json, res)
    else:
        print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v) for k, v in res.items()}))


if __name__ == "__main__":
    main()
