"""Result folders: exactly one run's files, never half-written, never someone else's."""

import os
import subprocess
import sys
import time

import pytest

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.output import YOUNG_S, atomic_output_dir


def test_a_rerun_leaves_exactly_its_own_files(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--plan", "idle", "--duration", "0.2", "--out", str(out)]) == 0
    assert list(out.glob("*.png"))
    assert main(["simulate", "--plan", "idle", "--duration", "0.2", "--no-plots",
                 "--out", str(out)]) == EXIT_OK
    assert not list(out.glob("*.png"))  # the earlier run's plots are gone with it
    assert (out / "summary.json").exists()


def test_a_folder_with_other_files_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my field notes")
    rc = main(["simulate", "--plan", "idle", "--duration", "0.2", "--out", str(out)])
    assert rc == EXIT_INPUT and "not an anchorsim result" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_stale_temporaries_of_a_killed_run_are_swept_away(tmp_path):
    out = tmp_path / "run"
    stale, fresh = tmp_path / ".anchorsim-tmp-stale000", tmp_path / ".anchorsim-tmp-fresh000"
    for d in (stale, fresh):
        d.mkdir()
        (d / ".anchorsim-temporary").touch()
        (d / "big.parquet").write_bytes(b"0" * 1000)
    past = time.time() - 2 * YOUNG_S
    os.utime(stale, (past, past))
    with atomic_output_dir(out) as tmp:
        (tmp / "summary.json").write_text("{}")
    assert not stale.exists() and fresh.exists()


def test_sigterm_during_writing_leaves_no_temporary(tmp_path):
    code = (
        "import os, signal, sys\n"
        "from pathlib import Path\n"
        "from anchorsim import cli\n"
        "from anchorsim.output import atomic_output_dir\n"
        "signal.signal(signal.SIGTERM, cli._terminate)\n"
        f"with atomic_output_dir(Path({str(tmp_path / 'run')!r})) as tmp:\n"
        "    (tmp / 'timeseries.parquet').write_bytes(b'0' * 10000)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert r.returncode == 143
    assert list(tmp_path.iterdir()) == []  # no result, no temporary


@pytest.mark.parametrize("header", [True, False])
def test_the_time_series_csv_is_pandas_text_byte_for_byte(header):
    """``output.csv_text`` formats all-float tables a row at a time: the same bytes as
    pandas' ``to_csv`` (infinities, -0, the smallest and largest numbers, a name that
    needs quoting), and pandas itself where a field is NaN or a column is not a float."""
    import numpy as np
    import pandas as pd

    from anchorsim.output import CSV_FLOAT_FORMAT, csv_text

    rng = np.random.default_rng(3)
    values = rng.normal(size=(200, 6)) * 10.0 ** rng.integers(-12, 12, size=(200, 6))
    values[0, :] = [np.inf, -np.inf, -0.0, 5e-324, 1.7976931348623157e308, 1 / 3]
    frames = [pd.DataFrame(values, columns=["time_s", "a,b", 'q"uote', "x", "y", "z"])]
    frames.append(frames[0].iloc[:0])  # no rows
    with_nan = frames[0].copy()
    with_nan.iloc[5, 2] = np.nan  # written as an empty field
    with_int = frames[0].copy()
    with_int["cycle"] = np.arange(200)
    for df in (*frames, with_nan, with_int):
        assert csv_text(df, header) == df.to_csv(index=False, float_format=CSV_FLOAT_FORMAT,
                                                 header=header)
