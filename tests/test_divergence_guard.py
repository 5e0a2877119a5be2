"""The divergence guard ([guard]) and the combination refused because it diverges.

Given the quick ring with GASPHER's Shepard density and the Flebbe stress (the
scene refuses it; the tests lift the refusal to make a run diverge on purpose),
when it runs, then the guard stops it after step 4 -- its largest acceleration
grows tenfold per step -- with one line naming the particle, its neighbour
count, the runaway contribution (the Flebbe stress) and the fix, exit status 2,
and the checkpoint of step 3; on 2 ranks too.
"""
import os
import re
import shutil
import subprocess
import sys

import pytest

from psph.io.checkpoint import list_checkpoints, read_checkpoint
from psph.scene import SceneError, load_scene

RING = os.path.join(os.path.dirname(__file__), "..", "jobs", "ring.toml")
# the refused combination, run on purpose
DIVERGE = ("import sys, psph.scene; psph.scene._unstable_checks = lambda d, s: None; "
           "from psph.cli import main; sys.exit(main(sys.argv[1:]))")
ARGS = ["run", RING, "--preset", "quick", "--set", "kernel.scheme=gasper", "--set",
        "setup.n=1000", "--quiet"]


def check_stopped(r, run):
    errors = [line for line in r.stderr.splitlines() if line.startswith("psph: error")]
    assert r.returncode == 2, r.stderr
    assert len(errors) == 1, r.stderr
    line = errors[0]
    assert "Traceback" not in r.stderr
    m = re.match(r"psph: error: divergence: the largest acceleration grew to (\S+), (\S+) "
                 r"times its value .* after step (\d+) .* at particle id \d+ at \[.*\] "
                 r"\(h = 0.09, (\d+) neighbours, .*\); \|a\| = \S+, of which hydro \S+, "
                 r"gravity \S+, viscosity \S+: the physical viscosity \(Flebbe stress", line)
    assert m, line
    assert float(m.group(2)) > 1e3 and int(m.group(4)) > 0
    step = int(m.group(3))
    assert "set physics.viscosity_form = 'direct'" in line
    assert line.endswith(f"continue with `psph resume {run}`")
    newest = list_checkpoints(os.path.join(run, "checkpoints"))[-1]
    assert f"the last good state (step {step - 1}," in line and newest in line
    assert read_checkpoint(newest).step == step - 1
    return step


def test_a_diverging_ring_stops_at_the_guard_with_its_checkpoint(tmp_path):
    run = str(tmp_path / "run")
    r = subprocess.run([sys.executable, "-c", DIVERGE] + ARGS + ["--out", run],
                       capture_output=True, text=True, timeout=300)
    # measured: |a| 23 at t = 0, then x10 per step; the guard stops after step 4
    assert check_stopped(r, run) <= 6


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
def test_a_diverging_ring_on_two_ranks_stops_every_rank_with_one_line(tmp_path):
    run = str(tmp_path / "run")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    r = subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable, "-c", DIVERGE]
                       + ARGS + ["--out", run], capture_output=True, text=True, timeout=300,
                       env=env)
    assert check_stopped(r, run) <= 6


def test_the_flebbe_stress_with_gaspher_shepard_density_is_refused_in_one_line():
    with pytest.raises(SceneError) as e:
        load_scene(RING, "quick", ["kernel.scheme=gasper"])
    msg = str(e.value)
    assert "\n" not in msg
    assert "viscosity_form = 'flebbe' with kernel type 'gasper' and self_term 'shepard'" in msg
    assert "set physics.viscosity_form = 'direct'" in msg
    # the variants that do not grow are accepted (docs/stability.md)
    for sets in (["kernel.scheme=gasper", "physics.viscosity_form=direct"],
                 ["kernel.scheme=gasper", "kernel.self_term=volume"],
                 ["kernel.scheme=gasper_paper"], ["kernel.scheme=sph"]):
        load_scene(RING, "quick", sets)


@pytest.mark.parametrize("key, value, text", [
    ("growth", "1", "must be a factor > 1, or 0 to turn the growth check off"),
    ("growth", "-5", "must be a factor > 1"),
    ("window", "0", "must be in [1, 1000]"),
    ("energy_error", "-1", "must be >= 0"),
    ("energy_error", "nan", "must be a finite number"),
])
def test_guard_keys_are_validated(key, value, text):
    with pytest.raises(SceneError) as e:
        load_scene(RING, "quick", [f"guard.{key}={value}"])
    assert f"[guard] {key} = " in str(e.value) and text in str(e.value), str(e.value)


def test_guard_defaults():
    g = load_scene(RING, "quick").guard
    assert (g.growth, g.window, g.energy_error) == (1e3, 5, 1.0)
