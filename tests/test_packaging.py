"""The installed import names are ``anchorsim.*`` only (run from outside the checkout)."""

import subprocess
import sys


def test_only_anchorsim_packages_are_importable_outside_the_checkout(tmp_path):
    code = (
        "import importlib.util as u\n"
        "import anchorsim.model.harvester, anchorsim.optimize, anchorsim.trajectories\n"
        "from anchorsim.trajectories import load_plan\n"
        "assert load_plan('paper').links  # the plans ship as package data\n"
        "bad = [n for n in ('model', 'optimize', 'trajectories') if u.find_spec(n)]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)
