"""The examples run: the notebook-style script saves its figures, dask_batch.py calibrates a small
batch on a distributed.LocalCluster and its units recover their simulated truth."""
import json
import os
import subprocess
import sys

import pandas as pd
import pytest

import strapcal

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def run(script, *args):
    p = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), *map(str, args)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def test_the_notebook_style_example_saves_its_figures(tmp_path):
    pytest.importorskip("matplotlib")
    out = run("calibrate_and_plot.py", "--out", tmp_path, "--dwell", 60)
    for f in ("convergence.png", "allan.png"):
        assert (tmp_path / f).stat().st_size > 10_000, f
    assert "angle random walk" in out


def test_dask_batch_calibrates_simulated_units_on_a_local_cluster(tmp_path):
    pytest.importorskip("distributed")
    out = run("dask_batch.py", "--units", 4, "--workers", 2, "--dwell", 60, "--out", tmp_path)
    assert "4 units: 4 pass" in out
    df = pd.read_csv(tmp_path / "summary.csv")
    assert list(df.columns[:3]) == ["serial", "verdict", "status"] and len(df) == 4
    for col in ("gyro_sf_error_sigma_x", "gyro_bias_error_sigma_y", "accel_sf_error_sigma_z", "accel_bias_error_sigma_x"):
        assert (df[col].abs() < 5).all(), col
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["passed"] == 4 and s["workers"] == 2
    # Each unit's result is what the module gives for the same simulation, bit for bit.
    r = strapcal.calibrate(strapcal.simulate(procedure="best6", imu="paper-fog", seed=1, dwell_s=60))
    assert (tmp_path / "units" / "SIM-1.json").read_text() == r.to_json()


def test_the_stubs_name_every_public_function_and_class():
    import ast

    stub = os.path.join(os.path.dirname(strapcal.__file__), "__init__.pyi")
    tree = ast.parse(open(stub).read())
    names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    missing = [n for n in strapcal.__all__ if n not in names]
    assert not missing, missing
    for n in strapcal.__all__:
        obj = getattr(strapcal, n)
        assert obj.__doc__, n
