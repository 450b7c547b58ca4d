"""Fixtures for the runtime tests: temporary take paths and a scratch folder per test."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PUPPET_EXE = [sys.executable, "-m", "puppet"]


@pytest.fixture
def cli_env() -> dict[str, str]:
    """Environment for `puppet` subprocesses: the repo importable, pictures to files."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    env.pop("COLUMNS", None)
    return env
