"""Pair interactions per second of the density and force loops.

    python benchmarks/loops.py [--quick] [--out DIR]

Same as ``psph bench``; the logic is :func:`psph.bench.run_loop_benchmark`.
Writes ``loops_full.{json,txt}`` (or ``loops_quick.*``) to benchmarks/results/.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from psph.bench import run_loop_benchmark  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small sizes, 3 repeats (< 30 s)")
    p.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                 "results"), help="results directory")
    args = p.parse_args(argv)
    run_loop_benchmark(quick=args.quick, out_dir=args.out)


if __name__ == "__main__":
    main()
