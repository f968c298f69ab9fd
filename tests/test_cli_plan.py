"""`anchorsim plan`: outputs, exit codes and atomic output."""

import json

import pandas as pd
import pytest

from anchorsim.cli import EXIT_INPUT, EXIT_OK, main
from anchorsim.trajectories import load_plan, read_plan_file


def test_plan_writes_json_csv_png(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", "--out", str(out), "--rate", "20"]) == EXIT_OK
    text = capsys.readouterr().out
    assert "(3.8)" in text and "3.750" in text  # Tab. 2 beside Ruckig's boom end time
    assert read_plan_file(out / "plan.json").links == load_plan("paper").links
    df = pd.read_csv(out / "plan.csv")
    assert len(df) == 8.5 * 20 + 1 and df["time_s"].iloc[-1] == pytest.approx(8.5)
    assert (out / "plan.png").stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


def test_bad_plan_file_exits_2_without_traceback_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    data = {"links": {"column": {}}}
    bad.write_text(json.dumps(data))
    out = tmp_path / "out"
    assert main(["plan", "--plan", str(bad), "--out", str(out)]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "error:" in err and "column" in err and "Traceback" not in err
    assert not out.exists()


def test_bad_option_value_exits_2(tmp_path):
    assert main(["plan", "--rate", "-5", "--out", str(tmp_path / "o")]) == EXIT_INPUT


def test_help_names_units(capsys):
    assert main(["plan", "--help"]) == EXIT_OK
    assert "[Hz]" in capsys.readouterr().out


def test_debug_is_accepted_before_or_after_the_subcommand(tmp_path):
    for args in (["--debug", "plan", "--out", str(tmp_path / "a"), "--no-plots"],
                 ["plan", "--out", str(tmp_path / "b"), "--no-plots", "--debug"]):
        assert main(args) == EXIT_OK
