"""Shared by the pytest tests of the Python module: the CLI to compare with, temporary folders."""
import os
import subprocess

import pytest

CLI = os.environ.get("STRAPCAL_CLI", "strapcal")
SOURCE_DIR = os.environ.get("STRAPCAL_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))


def run_cli(*args):
    """Runs `strapcal ARGS`: (exit code, stdout, stderr)."""
    p = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture
def cli():
    return run_cli
