"""read_statistics on files that are not psph statistics: one clear error, never a traceback."""
import pytest

from psph.io.statistics import read_statistics


def write(tmp_path, text):
    path = tmp_path / "statistics.csv"
    path.write_text(text)
    return str(path)


def test_reads_columns_as_floats(tmp_path):
    cols = read_statistics(write(tmp_path, "step,time,dt\n0,0.0,0.5\n1,0.5,0.25\n"))
    assert cols == {"step": [0.0, 1.0], "time": [0.0, 0.5], "dt": [0.5, 0.25]}


@pytest.mark.parametrize("text, message", [
    ("step,time,time\n0,0,0\n", "line 1 repeats column(s) time"),
    ("step,,dt\n0,0,0\n", "line 1 has an empty column name"),
    ("step,time,dt\n0,0.0,0.5\n1,0.5\n", "line 3 has 2 fields, the header 3"),
    ("step,time,dt\n0,0.0,0.5\nstep,time,dt\n", "line 3, column 'step': 'step' is not a number"),
])
def test_malformed_file_names_line_and_column(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        read_statistics(path)
    assert message in str(err.value) and path in str(err.value)
