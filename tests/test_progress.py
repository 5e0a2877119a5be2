"""The progress line of a long run: on a terminal one redrawn line, in a batch log a line
every ``--progress-every`` seconds with time, steps per second, ETA, particle count and
energy error (docs/cluster.md)."""
import io
import os
import re
import subprocess
import sys

from psph.io.progress import Progress
from psph.run import run_scene
from psph.scene import load_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINE = re.compile(r"t = \S+/\S+ \[[#-]{24}\] +\d+\.\d% \| step \d+ \| \d+ steps/s \| ETA \S+")


def test_a_log_gets_one_line_per_interval_and_a_terminal_one_redrawn_line():
    log = io.StringIO()
    bar = Progress(t_end=2.0, t_start=0.0, stream=log, every_s=1e9)
    bar.update(0.5, 10, "N 7")  # the first line comes at once
    bar.update(1.0, 20, "N 7")  # within the interval: none
    bar.update(2.0, 40, "N 8", force=True)  # the last one is always written
    lines = log.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert all(LINE.match(x) for x in lines), lines
    assert " 25.0% | step 10 " in lines[0] and lines[1].endswith("| N 8")
    assert "\r" not in log.getvalue()

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    tty = Terminal()
    bar = Progress(t_end=2.0, stream=tty)
    bar.update(1.0, 5, force=True)
    bar.update(2.0, 9, force=True)
    bar.close()
    assert tty.getvalue().count("\r") == 2 and tty.getvalue().count("\n") == 1


def test_a_run_writes_its_progress_lines_with_the_monitors_figures(tmp_path):
    scene = load_scene(os.path.join(ROOT, "jobs", "sod_a.toml"), "quick")
    log = io.StringIO()
    run_scene(scene, str(tmp_path / "run"), steps=6, progress=1e-9, stream=log)
    lines = [x for x in log.getvalue().splitlines() if x.startswith("t = ")]
    # one per step (the interval is shorter than a step) and the closing one
    assert len(lines) == 7, lines
    assert all(LINE.match(x) and " | N " in x and "dE/E" in x for x in lines), lines
    assert "| step 6 |" in lines[-1]
    quiet = io.StringIO()
    run_scene(scene, str(tmp_path / "quiet"), steps=2, progress=False, stream=quiet)
    assert "t = " not in quiet.getvalue()


def test_the_interval_must_be_a_positive_number_of_seconds(tmp_path):
    for bad in ("0", "-5", "soon"):
        r = subprocess.run([sys.executable, "-m", "psph.cli", "run", "jobs/sod_a.toml",
                            "--out", str(tmp_path / "r"), "--progress-every", bad],
                           cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2
        assert "--progress-every: must be a positive number of seconds" in r.stderr, r.stderr
        assert "--quiet" in r.stderr
    assert not (tmp_path / "r").exists()
