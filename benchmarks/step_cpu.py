"""CPU seconds per step of a scene or of a checkpoint's state (one rank), compile excluded.

    .venv/bin/python benchmarks/step_cpu.py --steps 20 \
        --checkpoint runs/paper/box_asph/checkpoints/checkpoint_0000000417.h5
    .venv/bin/python benchmarks/step_cpu.py --scene jobs/freeedge_box.toml --preset quick \
        --set kernel.scheme=asph --steps 200

Builds the ``Simulation`` (from the scene's setup, or from the checkpoint exactly as
``psph resume`` does), takes one step (numba compiles or loads its cache), then times
``--steps`` steps with ``time.process_time()``: the CPU time of this process, robust to
other jobs on a shared machine (the wall time and the load average are printed beside
it).  The total energy at the end is printed in full, so two versions of the code can
be compared on the same state (equal bits, or how far apart).  Nothing is written.
"""
from __future__ import annotations

import argparse
import os
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="a checkpoint file (psph resume's state)")
    src.add_argument("--scene", help="a scene file, run from its setup")
    p.add_argument("--preset", help="the scene's [presets.NAME]")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="scene overrides (with --scene)")
    p.add_argument("--steps", type=int, default=20, help="steps timed (default 20)")
    args = p.parse_args(argv)

    from psph.simulation import Simulation

    if args.checkpoint:
        from psph.io.checkpoint import read_checkpoint
        from psph.particles import ParticleStore

        ck = read_checkpoint(args.checkpoint, verify=False)
        store = ParticleStore.from_arrays(ck.arrays, tuple(ck.arrays))
        sim = Simulation(ck.scene(), store=store, time=ck.time, step=ck.step, dt=ck.dt,
                         box=(ck.box_lo, ck.box_hi), wall_impulse=ck.wall_impulse,
                         restored=True)
        what = args.checkpoint
    else:
        from psph.scene import load_scene

        sim = Simulation(load_scene(args.scene, args.preset, args.set))
        what = " ".join([args.scene] + (["--preset", args.preset] if args.preset else [])
                        + [f"--set {s}" for s in args.set])
    sim.step()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for _ in range(args.steps):
        sim.step()
    cpu = (time.process_time() - cpu0) / args.steps
    wall = (time.perf_counter() - wall0) / args.steps
    h = sim.store["smoothing_length"]
    print(f"{what}: {sim.store.n} particles, {args.steps} steps to t = {sim.time:.6g}: "
          f"{cpu * 1e3:.3f} ms CPU/step ({wall * 1e3:.3f} ms wall/step, load average "
          f"{os.getloadavg()[0]:.1f}); h {h.min():.4g}..{h.max():.4g}; "
          f"total energy {sim.totals()['total']!r}")


if __name__ == "__main__":
    main()
