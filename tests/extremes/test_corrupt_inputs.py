"""Corrupt inputs: every reader refuses a damaged or foreign file in one line, exit status 2.

Given a short shock-tube run (two snapshots, checkpoints at steps 4 and 8), when
one of its files is truncated, garbled (its HDF5 signature, its metadata, its
particle data), emptied or replaced by another code's HDF5 file, then each of
``psph compare``, ``info``, ``plot``, ``report`` and ``resume`` exits with
status 2 and prints one ``psph: error:`` line naming the file -- never a
traceback, never a result computed from the damage.  Checkpoints are also
damaged and re-signed (a checksum written over the damaged bytes): the
checksum cannot catch those, the reader must.
"""
import contextlib
import hashlib
import io
import os
import shutil

import h5py
import numpy as np
import pytest

from psph.cli import main

JOBS = os.path.join(os.path.dirname(__file__), "..", "..", "jobs")


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    out = tmp_path_factory.mktemp("corrupt") / "run"
    rc = main(["run", os.path.join(JOBS, "sod_a.toml"), "--preset", "quick", "--steps", "8",
               "--set", "checkpoint.every_steps=4", "--out", str(out), "--quiet"])
    assert rc == 0
    return out


def garble(path, start, stop, byte=0xA5):
    with open(path, "r+b") as f:
        f.seek(start)
        f.write(bytes([byte]) * (min(stop, os.path.getsize(path)) - start))


def raw_data_offsets(path):
    """Byte offset and size of each contiguous dataset's data (where HDF5 keeps the numbers)."""
    spans = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.id.get_offset() is not None:
                spans[name] = (obj.id.get_offset(), obj.id.get_storage_size())
        f.visititems(visit)
    return spans


def garble_metadata(path):
    # everything between the superblock and the first particle data: object headers,
    # the root group's links, attributes
    first = min(off for off, _ in raw_data_offsets(path).values())
    garble(path, 96, first)


def garble_metadata_lazily(path):
    # a few kB into the file: the file still opens, reading a group or an attribute fails
    # (HDF5 1.12-1.14 layouts: a symbol-table node)
    garble(path, 800, 2300)


def garble_particle_data(path):
    # the smoothing lengths' bytes become -2.5e-127 each: a file that reads, with values
    # no run writes
    spans = raw_data_offsets(path)
    name = next(n for n in spans if n.endswith(("SmoothingLengths", "smoothing_length")))
    off, size = spans[name]
    garble(path, off, off + size)


def nan_positions(path):
    spans = raw_data_offsets(path)
    name = next(n for n in spans if n.endswith(("Coordinates", "/position")))
    off, size = spans[name]
    garble(path, off, off + size, byte=0xFF)  # 0xFFFF... is a NaN


def another_codes_snapshot(path):
    # a SWIFT-like file from a 1D code: /Header and /PartType0, 1D coordinates, no scene
    os.remove(path)
    with h5py.File(path, "w") as f:
        hdr = f.create_group("Header").attrs
        hdr["Time"], hdr["BoxSize"] = [1.0], [1.0]
        p = f.create_group("PartType0")
        p["Coordinates"] = np.linspace(0.0, 1.0, 5)
        p["ParticleIDs"] = np.arange(5)


def plain_hdf5(path):
    os.remove(path)
    with h5py.File(path, "w") as f:
        f["temperature"] = np.arange(10.0)


CORRUPTIONS = {
    "truncated": lambda p: os.truncate(p, os.path.getsize(p) // 2),
    "empty": lambda p: os.truncate(p, 0),
    "garbled signature": lambda p: garble(p, 0, 64),
    "garbled metadata": garble_metadata,
    "garbled metadata, opens": garble_metadata_lazily,
    "garbled particle data": garble_particle_data,
    "NaN positions": nan_positions,
    "another code's snapshot": another_codes_snapshot,
    "plain HDF5": plain_hdf5,
}

SNAPSHOT = "snapshot_0001.h5"
CHECKPOINT = os.path.join("checkpoints", "checkpoint_0000000008.h5")
EARLIER = os.path.join("checkpoints", "checkpoint_0000000004.h5")

#: reader -> (files damaged, argv); the file named in the error is the first damaged one
READERS = {
    "compare": ([SNAPSHOT], lambda d: ["compare", str(d / SNAPSHOT), "--out", str(d / "c.png")]),
    "info snapshot": ([SNAPSHOT], lambda d: ["info", str(d / SNAPSHOT)]),
    "plot": ([SNAPSHOT], lambda d: ["plot", str(d)]),
    "report": ([SNAPSHOT], lambda d: ["report", str(d)]),
    "info checkpoint": ([CHECKPOINT], lambda d: ["info", str(d / CHECKPOINT)]),
    "resume file": ([CHECKPOINT], lambda d: ["resume", str(d / CHECKPOINT), "--steps", "12",
                                              "--quiet"]),
    # every checkpoint damaged: resume skips each, then says none is valid
    "resume run": ([CHECKPOINT, EARLIER], lambda d: ["resume", str(d), "--steps", "12",
                                                     "--quiet"]),
}


def resign(path):
    with open(path, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    with open(path + ".sha256", "w") as f:
        f.write(f"{digest}  {os.path.basename(path)}\n")


CASES = [(r, c, False) for r in READERS for c in CORRUPTIONS] + \
        [(r, c, True) for r in READERS if "checkpoint" in READERS[r][0][0] or r.startswith("resume")
         for c in CORRUPTIONS]


@pytest.mark.parametrize("reader,corruption,resigned", CASES,
                         ids=[f"{r}-{c}{'-resigned' if s else ''}" for r, c, s in CASES])
def test_every_reader_refuses_a_damaged_file_in_one_line(pristine, tmp_path, reader, corruption,
                                                         resigned):
    # given a copy of the run with one file damaged
    run = tmp_path / "run"
    shutil.copytree(pristine, run)
    damaged, argv = READERS[reader]
    for name in damaged:
        CORRUPTIONS[corruption](str(run / name))
        if resigned:
            resign(str(run / name))
    # when the reader is pointed at it
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv(run))
    # then exit status 2 and exactly one error line, naming the damaged file
    text = err.getvalue()
    lines = [line for line in text.splitlines() if line.startswith("psph: error: ")]
    assert rc == 2, text
    assert len(lines) == 1 and "Traceback" not in text, text
    if corruption == "NaN positions" and resigned and reader.startswith("resume"):
        # read, then refused by the run's check of the state it starts from
        assert "the state the run starts from is not finite: non-finite position" in lines[0]
    else:
        assert os.path.basename(damaged[0]) in lines[0], lines[0]


def test_the_undamaged_run_is_read_by_every_reader(pristine, tmp_path, capsys):
    # the same readers on the pristine copy: the refusals above come from the damage
    run = tmp_path / "run"
    shutil.copytree(pristine, run)
    for reader, (_, argv) in READERS.items():
        rc = main(argv(run))
        out = capsys.readouterr()
        if reader == "report":  # a shock tube is not a disc: refused, for that reason
            assert rc == 2 and "is not a disc run" in out.err
        else:
            assert rc == 0, (reader, out.err)
