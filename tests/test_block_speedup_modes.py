"""benchmarks/block_speedup.py's modes: which step and which scaled time-step
coefficients each one runs (docs/timesteps.md, the energy table)."""
import pytest

from benchmark_module import load_benchmark


def test_modes_name_the_step_the_scale_and_the_coefficients():
    b = load_benchmark("block_speedup")
    every = ("courant", "force", "viscous", "energy", "orbital")
    assert b.parse_mode("global") == (False, 1.0, every)
    assert b.parse_mode("block@0.5") == (True, 0.5, every)
    assert b.parse_mode("block@0.25:orbital,courant") == (True, 0.25, ("orbital", "courant"))
    assert b._split_modes("global,block,block@0.5:orbital,courant,block@2") == \
        ["global", "block", "block@0.5:orbital,courant", "block@2"]
    for bad, said in (("blocks", "must start with"), ("block@-1", "positive number"),
                      ("block@x", "positive number"), ("block@0.5:dt_max", "unknown coefficient")):
        with pytest.raises(SystemExit, match=said):
            b.parse_mode(bad)
