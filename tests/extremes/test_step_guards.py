"""Guards that stop a run which can no longer be trusted: too few neighbours, a collapsed time step.

Given a scene whose kernel support holds fewer particles than ``[kernel]
min_neighbours`` (default 1), when the density pass runs, then the run stops
with a message naming the particle, where it is and what to change.  Given a
scene with ``[time] dt_min``, when the global time step falls below it, then
the run stops after checkpointing the state the step started from, naming
the particle, its position and the criterion (courant, force, energy,
viscous, orbital) that set the step.  (The 2-rank run of the same collapse is
in test_failing_ranks.py.)
"""
import os
import re

import numpy as np
import pytest

from psph.guards import timestep_collapse
from psph.io.checkpoint import list_checkpoints, verify_checkpoint
from psph.run import run_scene
from psph.scene import load_scene
from psph.simulation import Simulation, SimulationError

JOBS = os.path.join(os.path.dirname(__file__), "..", "..", "jobs")
SOD = os.path.join(JOBS, "sod_a.toml")


@pytest.mark.parametrize("kernel", ["cubic", "gaussian", "gasper"])
@pytest.mark.parametrize("scene,preset", [("sod_a", None), ("sod_b", None), ("blast", None),
                                          ("sod_a", "resolved"), ("sod_3d", None),
                                          ("sedov", None)])
def test_the_default_minimum_trips_no_shipped_scene(scene, preset, kernel):
    # given a shipped scene with any kernel, when its first density pass runs, then nobody
    # has too few neighbours: the quietest particle, a wall end of the cubic tube at
    # h = dx, has exactly 1 (the neighbour at 2 dx sits on the support's edge), so 1 is
    # the largest default that trips none
    sim = Simulation(load_scene(os.path.join(JOBS, f"{scene}.toml"), preset=preset,
                                overrides=[f"kernel.type={kernel}"]))
    assert sim.physics.min_neighbours == 1
    assert sim.store["neighbours"].min() >= 1


def test_a_support_with_no_neighbour_stops_the_run_naming_the_particle():
    # given a cubic-spline tube with h = 0.25 dx: its support 0.5 dx holds no other particle
    # (the self term alone gave a density, and the run went to its end with "energy error 0")
    scene = load_scene(SOD, preset="quick", overrides=["kernel.type=cubic", "kernel.h=0.05"])
    with pytest.raises(SimulationError) as info:
        Simulation(scene)
    text = str(info.value)
    assert text.startswith("particle id 0 at [0] has 0 neighbour(s) within the kernel support "
                           "0.1 at t = 0, fewer than [kernel] min_neighbours = 1 (501 such "
                           "particle(s)): raise kernel.h (now 0.05) or kernel.cutoff, or lower "
                           "kernel.min_neighbours"), text


def test_a_higher_minimum_names_the_first_particle_below_it():
    # given the jittered lattice (cubic, h = 0.96 dx: 8 to 13 neighbours)
    base = os.path.join(os.path.dirname(__file__), "..", "scenes", "lattice2d.toml")
    counts = Simulation(load_scene(base)).store
    few = np.flatnonzero(counts["neighbours"] < 10)
    assert few.size > 0
    # when the minimum is 10, then the run stops and names the first of them
    with pytest.raises(SimulationError) as info:
        Simulation(load_scene(base, overrides=["kernel.min_neighbours=10"]))
    pid = int(counts["ids"][few[0]])
    n = int(counts["neighbours"][few[0]])
    assert f"particle id {pid} at " in str(info.value)
    assert f" has {n} neighbour(s) within the kernel support 0.16 at t = 0, fewer than " \
           f"[kernel] min_neighbours = 10 ({few.size} such particle(s))" in str(info.value)
    # and 0 turns the guard off
    assert Simulation(load_scene(base, overrides=["kernel.min_neighbours=0",
                                                  "kernel.h=0.02"])).store["neighbours"].max() == 0


def test_a_time_step_below_dt_min_checkpoints_and_names_particle_and_criterion(scene_file,
                                                                               tmp_path):
    # given the jittered lattice, whose time step shrinks from 0.0103 to 0.0064 in 10 steps
    # as it settles, and dt_min = 0.0069 (checkpoints every 4 steps, no snapshot cadence)
    sets = ["time.dt_min=0.0069", "scene.snapshot_interval=0"]
    run = str(tmp_path / "run")
    with pytest.raises(SimulationError) as info:
        run_scene(load_scene(scene_file, overrides=sets), run, steps=20, progress=False)
    text = str(info.value)
    m = re.match(r"time step (\S+) below \[time\] dt_min = 0.0069 after step (\d+) \(t = \S+\): "
                 r"the courant limit of particle id (\d+) at \[\S+, \S+\] \(h = 0.08, signal "
                 r"speed \S+\) gives (\S+); a signal speed this high is a shock .* or lower "
                 r"\[time\] dt_min; the last good state \(step (\d+), t = \S+\) is in "
                 r"(\S+): fix the cause", text)
    assert m, text
    dt, step, pid, limit, good, path = m.groups()
    step, good = int(step), int(good)
    assert float(dt) < 0.0069 and float(dt) == float(limit) and good == step - 1
    verify_checkpoint(path)
    assert os.path.basename(path) == f"checkpoint_{good:010d}.h5"
    # then the named particle is the one whose courant limit is smallest after that step
    sim = Simulation(load_scene(scene_file, overrides=sets[1:]))
    for _ in range(step):
        sim.step()
    lim = sim.timestep_limits()["courant"]
    assert int(sim.store["ids"][np.argmin(lim)]) == int(pid)
    assert sim.dt == pytest.approx(float(dt), rel=1e-2)


@pytest.mark.parametrize("criterion", ["courant", "force", "energy"])
def test_the_collapse_diagnostic_names_the_criterion_that_set_the_step(scene_file, criterion):
    # given a settled lattice in which one particle (row 17) gets an extreme limit
    sim = Simulation(load_scene(scene_file, overrides=["time.energy=0.1"]))
    s = sim.store
    if criterion == "courant":
        s["signal_speed"][17] = 1e9
    elif criterion == "force":
        s["acceleration"][17] = [1e12, 0.0, 0.0]
    else:
        s["du_dt"][17] = -1e9 * s["internal_energy"][17]
    # when the diagnostic is asked for, then it names that particle, where and which limit
    text = timestep_collapse(sim, 1e-10)
    pos = ", ".join(f"{x:.6g}" for x in s["position"][17, :2])
    assert f": the {criterion} limit of particle id {s['ids'][17]} at [{pos}] (" in text, text
