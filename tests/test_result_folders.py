"""Result folders a second run cannot break: one writer per folder (a lock, tested with
two real processes), a live run's temporary never taken for a leftover however long it
runs, a publish that cannot happen refused before the work or cleaned up after it."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from anchorsim import output
from anchorsim.cli import EXIT_INPUT, EXIT_OK, main

QUICK = ["--plan", "idle", "--duration", "0.1", "--dt", "5e-4", "--no-plots"]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".anchorsim-")
                  or ".tmp-" in p.name or ".old-" in p.name)


HOLD = """
import sys, time
from pathlib import Path
from anchorsim.output import atomic_output_dir
with atomic_output_dir(Path(sys.argv[1]), "simulate") as tmp:
    (tmp / "summary.json").write_text("{}")
    print("holding", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(out: Path, seconds: float) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(out), str(seconds)],
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "holding"
    return p


def test_a_second_command_into_a_folder_being_written_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    holder = _holder(out, 30)
    try:
        for cmd in (["simulate", *QUICK], ["sweep", "slope_percent", "40", "--plan", "idle",
                                           "--duration", "0.1", "--workers", "1"]):
            assert main([*cmd, "--out", str(out)]) == EXIT_INPUT
            assert "another anchorsim run is writing" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    # the holder died mid-run: its lock died with it, the folder is free again
    assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_OK
    assert not (out / "sweep.csv").exists() and (out / "summary.json").exists()
    assert _leftovers(tmp_path) == [] or all(
        n.startswith(".anchorsim-tmp-") for n in _leftovers(tmp_path))  # young: kept


def test_a_live_runs_temporary_is_never_swept_however_old(tmp_path):
    out = tmp_path / "run"
    holder = _holder(out, 30)
    try:
        (live,) = tmp_path.glob(".anchorsim-tmp-*")
        past = time.time() - 3600  # an hour-long run: its folder looks an hour old
        os.utime(live, (past, past))
        dead = tmp_path / ".anchorsim-tmp-dead0000"
        dead.mkdir()
        (dead / ".anchorsim-temporary").touch()
        os.utime(dead, (past, past))
        with output.atomic_output_dir(tmp_path / "other") as tmp:
            (tmp / "summary.json").write_text("{}")
        assert live.is_dir() and (live / "summary.json").exists()
        assert not dead.exists()  # nobody holds it: a killed run's leftover
    finally:
        holder.kill()
        holder.wait()


def test_the_working_folder_is_refused_before_the_work(tmp_path, capsys, monkeypatch):
    here = tmp_path / "empty"
    here.mkdir()
    monkeypatch.chdir(here)
    assert main(["simulate", *QUICK, "--out", "."]) == EXIT_INPUT
    assert "the folder you are working in" in capsys.readouterr().err
    assert list(here.iterdir()) == [] and _leftovers(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may replace a write-protected folder")
def test_a_write_protected_result_is_refused_before_the_work(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_OK
    out.chmod(0o555)
    try:
        assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_INPUT
        assert "write-protected" in capsys.readouterr().err
        assert _leftovers(tmp_path) == []
    finally:
        out.chmod(0o755)


@pytest.mark.parametrize("which", [0, 1])
def test_a_failed_publish_leaves_the_earlier_result_and_nothing_else(tmp_path, capsys,
                                                                     monkeypatch, which):
    out = tmp_path / "run"
    assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_OK
    before = json.loads((out / "summary.json").read_text())
    real, calls = os.replace, []

    def failing(a, b):
        calls.append(a)
        if len(calls) == which + 1:
            raise OSError(errno.EBUSY, "Device or resource busy")
        return real(a, b)

    monkeypatch.setattr(output.os, "replace", failing)
    assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_INPUT
    assert "cannot" in capsys.readouterr().err
    monkeypatch.setattr(output.os, "replace", real)
    assert json.loads((out / "summary.json").read_text()) == before
    assert _leftovers(tmp_path) == []


def test_sighup_leaves_no_temporary(tmp_path):
    code = (
        "import os, signal, sys\n"
        "from pathlib import Path\n"
        "from anchorsim import cli\n"
        "from anchorsim.output import atomic_output_dir\n"
        "signal.signal(signal.SIGHUP, cli._terminate)\n"
        f"with atomic_output_dir(Path({str(tmp_path / 'run')!r})) as tmp:\n"
        "    (tmp / 'timeseries.parquet').write_bytes(b'0' * 10000)\n"
        "    os.kill(os.getpid(), signal.SIGHUP)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert r.returncode == 128 + signal.SIGHUP
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_handles_hup_like_term(tmp_path):
    """The real command, hung up mid-run (a closed terminal): exit 129, nothing left."""
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "anchorsim", "simulate", "--duration", "60",
                          "--dt", "1e-4", "--no-plots", "--out", str(out)],
                         stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while not list(tmp_path.glob(".anchorsim-tmp-*")) and time.time() < deadline:
        time.sleep(0.1)
    p.send_signal(signal.SIGHUP)
    assert p.wait(timeout=60) == 128 + signal.SIGHUP
    assert list(tmp_path.iterdir()) == []


def test_a_long_but_valid_out_name_works(tmp_path):
    out = tmp_path / ("r" * 250)
    assert main(["simulate", *QUICK, "--out", str(out)]) == EXIT_OK
    assert (out / "summary.json").exists() and _leftovers(tmp_path) == []


def test_a_run_without_out_gets_a_new_folder_and_never_replaces_an_unnamed_result(
        tmp_path, monkeypatch):
    """Without --out, simulate writes a new out/simulate-DATE-TIME each time; risk's
    default folder resumes the same run but refuses to replace a different one."""
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *QUICK]) == EXIT_OK
    assert main(["simulate", *QUICK]) == EXIT_OK
    made = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert len(made) == 2 and all(n.startswith("simulate-") for n in made)
    (tmp_path / "r.toml").write_text('base = "paper-fit"\n[uncertain.wheel_friction]\n'
                                     'distribution = "uniform"\nlow = 0.45\nhigh = 0.55\n')
    risk = ["risk", "--config", "r.toml", "--plan", "idle", "--duration", "0.1",
            "--samples", "2", "--workers", "1", "--no-plots"]
    assert main([*risk, "--seed", "1"]) == EXIT_OK
    assert main([*risk, "--seed", "1"]) == EXIT_OK  # the same run: resumed
    assert main([*risk, "--seed", "2"]) == EXIT_INPUT  # another: refused, not replaced
    assert '"seed": 1' in (tmp_path / "out" / "risk" / "risk.json").read_text()
    assert main([*risk, "--seed", "2", "--out", "out/risk"]) == EXIT_OK  # named: replaced


def test_an_interrupted_risk_run_into_a_named_folder_leaves_the_replaced_run_whole(
        tmp_path, monkeypatch):
    """A named --out holding another finished risk run is replaced, but only once the new
    run is written: interrupted (or failed) part-way, the old run's files come back as
    they were, and nothing of the new one stays."""
    import anchorsim.risk as risk_module
    from anchorsim.cli import EXIT_INTERRUPTED

    site = tmp_path / "r.toml"
    site.write_text('base = "paper-fit"\n[uncertain.wheel_friction]\n'
                    'distribution = "uniform"\nlow = 0.45\nhigh = 0.55\n')
    out = tmp_path / "named"
    risk = ["risk", "--config", str(site), "--plan", "idle", "--duration", "0.1",
            "--samples", "3", "--workers", "1", "--no-plots", "--out", str(out)]
    assert main([*risk, "--seed", "1"]) == EXIT_OK
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    real, calls = risk_module._sample_row, []

    def interrupted(*args, **kw):
        calls.append(1)
        if len(calls) == 2:  # one sample of the new run written, then Ctrl-C
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(risk_module, "_sample_row", interrupted)
    assert main([*risk, "--seed", "2"]) == EXIT_INTERRUPTED
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before
    monkeypatch.setattr(risk_module, "_sample_row", real)
    assert main([*risk, "--seed", "2"]) == EXIT_OK  # finished: replaced, nothing set aside
    assert '"seed": 2' in (out / "risk.json").read_text()
    assert not list(out.glob(risk_module.PREVIOUS + "*")) and _leftovers(tmp_path) == []
    # Killed part-way (nothing could put the old run back): the next run still takes the
    # folder, and its end leaves no set-aside file.
    for f in ("risk.csv", "risk.json", ".risk-definition.json"):
        (out / (risk_module.PREVIOUS + f)).write_bytes((out / f).read_bytes())
    (out / "risk.json").unlink()
    assert main([*risk, "--seed", "3"]) == EXIT_OK
    assert not list(out.glob(risk_module.PREVIOUS + "*"))
