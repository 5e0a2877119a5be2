"""Progress output on rank 0: simulated time, steps per second, ETA."""
from __future__ import annotations

import sys
import time


class Progress:
    """A one-line progress bar (redrawn on a terminal, a line every ~10 s otherwise)."""

    def __init__(self, t_end: float, t_start: float = 0.0, step_end=None, enabled=True,
                 stream=None, every_s: float = 10.0):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t_start, self.t_end, self.step_end = t_start, t_end, step_end
        self.wall0 = time.perf_counter()
        self.last_draw = -1e9
        self.every = 0.25 if self.tty else every_s
        self.steps0 = None
        self.f0 = 0.0

    def fraction(self, t, step) -> float:
        f = (t - self.t_start) / (self.t_end - self.t_start) if self.t_end > self.t_start else 1.0
        if self.step_end:
            f = max(f, step / self.step_end if self.step_end else 0.0)
        return min(max(f, 0.0), 1.0)

    def update(self, t, step, extra="", force=False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.steps0 is None:
            # rates and ETA from the first update on: the set-up (and a first run's
            # compilation) before it would make the first ETA hours long
            self.steps0, self.wall0, self.f0 = step, now, self.fraction(t, step)
        if not force and now - self.last_draw < self.every:
            return
        self.last_draw = now
        el = now - self.wall0
        f = self.fraction(t, step)
        rate = (step - self.steps0) / el if el > 0 else 0.0
        done = f - self.f0
        eta = el * (1 - f) / done if done > 0 else float("inf")
        bar = "#" * int(24 * f) + "-" * (24 - int(24 * f))
        line = (f"t = {t:.5g}/{self.t_end:.5g} [{bar}] {100 * f:5.1f}% | step {step} | "
                f"{rate:.0f} steps/s | ETA {_hms(eta)}{(' | ' + extra) if extra else ''}")
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    if s == float("inf"):
        return "?"
    s = int(round(s))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"
