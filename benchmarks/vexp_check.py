"""psph's exp (psph.vexp) against libm's: differences and time per call.

    PYTHONPATH=. .venv/bin/python benchmarks/vexp_check.py [--n 10000000] [--out DIR]

For each range of x (the kernels pass x = -q^2 > -l^2), draws --n uniform
random arguments and counts the results that differ from ``math.exp`` (libm)
and the largest difference in ulps; then times both on 1000 arguments in
cache, called in a loop the way the kernel loops call them (thread CPU time,
median of 7), and on --n arguments streamed from memory.  Prints a table and
writes ``vexp_check.txt`` to benchmarks/results/.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
from numba import njit

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from psph.bench import machine_info  # noqa: E402
from psph.vexp import vexp  # noqa: E402

RANGES = [(-1.0, 0.0), (-9.0, 0.0), (-100.0, 0.0), (-512.0, 0.0), (-708.0, -512.0),
          (0.0, 512.0)]


@njit(cache=True)
def _ours(x, out, reps):
    for _ in range(reps):
        for i in range(x.size):
            out[i] = vexp(x[i])


@njit(cache=True)
def _libm(x, out, reps):
    for _ in range(reps):
        for i in range(x.size):
            out[i] = math.exp(x[i])


def _ns_per_call(fn, x, reps):
    out = np.empty_like(x)
    fn(x, out, 1)
    times = []
    for _ in range(7):
        t0 = time.thread_time()
        fn(x, out, reps)
        times.append(time.thread_time() - t0)
    return statistics.median(times) / (reps * x.size) * 1e9


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=10_000_000, help="arguments per range")
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                 "results"))
    a = p.parse_args(argv)
    rng = np.random.default_rng(12)
    lines = [f"psph.vexp against math.exp (libm), {a.n} uniform arguments per range",
             f"{'range':<18} {'differ':>8} {'max ulp':>8}"]
    for lo, hi in RANGES:
        x = rng.uniform(lo, hi, a.n)
        ours, libm = np.empty_like(x), np.empty_like(x)
        _ours(x, ours, 1)
        _libm(x, libm, 1)
        ulp = np.abs(ours - libm) / np.spacing(np.abs(libm))
        lines.append(f"({lo:g}, {hi:g}){'':<{17 - len(f'({lo:g}, {hi:g})')}} "
                     f"{np.count_nonzero(ours != libm):>8} {ulp.max():>8.1f}")
    small = -rng.uniform(0.0, 9.0, 1000)
    big = -rng.uniform(0.0, 9.0, a.n)
    lines.append("")
    lines.append("ns per call (thread CPU time, median of 7), x in (-9, 0):")
    for label, x, reps in (("1000 in cache", small, 2000), (f"{a.n} from memory", big, 1)):
        o, l_ = _ns_per_call(_ours, x, reps), _ns_per_call(_libm, x, reps)
        lines.append(f"  {label:<22} psph {o:6.2f}  libm {l_:6.2f}  ratio {l_ / o:4.2f}")
    m = machine_info()
    lines.append("")
    lines.append(f"machine: {m['cpu_model']}, {m['cores']} cores, {platform.libc_ver()}, "
                 f"numba {m['numba']}, load average {m['load_average']}, {m['date']}")
    text = "\n".join(lines)
    print(text)
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "vexp_check.txt"), "w") as fh:
        fh.write(text + "\n")


if __name__ == "__main__":
    main()
