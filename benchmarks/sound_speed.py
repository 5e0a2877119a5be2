"""Linear sound speed c_eff / c on a 1D lattice for each kernel and h/dx.

    python benchmarks/sound_speed.py

Writes benchmarks/results/sound_speed.{json,txt}.  See psph/analysis/waves.py.
"""
from __future__ import annotations

import json
import os

from psph.analysis.waves import linear_wave_speed

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
RATIOS = (1.0, 1.2, 1.4, 1.5, 1.6, 1.8, 2.0, 2.5, 3.0, 4.0)
VARIANTS = [("cubic", "auto"), ("gaussian", "auto"), ("gasper", "exclude"), ("gasper", "volume")]


def main():
    rows, lines = [], ["c_eff / c of a linear standing wave, 1D lattice of 100 particles per wavelength",
                       f"{'kernel':9} {'self term':9} " + "".join(f"{r:>8g}" for r in RATIOS)]
    print(lines[0]), print(lines[1])
    for kernel, st in VARIANTS:
        vals = [linear_wave_speed(kernel, r, self_term=st) for r in RATIOS]
        rows += [{"kernel": kernel, "self_term": st, "h_over_dx": r, "c_eff": v}
                 for r, v in zip(RATIOS, vals)]
        lines.append(f"{kernel:9} {st:9} " + "".join(f"{v:8.4f}" for v in vals))
        print(lines[-1], flush=True)
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, "sound_speed.json"), "w") as f:
        json.dump(rows, f, indent=1)
    with open(os.path.join(RESULTS, "sound_speed.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
