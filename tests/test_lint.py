"""The tree stays clean under the project's ruff configuration (pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

import pytest
from patience import patience_s

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    pytest.importorskip("ruff")
    # a venv made inside the checkout (CI's, or one a user names as they like) is not ours
    venvs = sorted(p.parent.name for p in ROOT.glob("*/pyvenv.cfg"))
    exclude = ["--extend-exclude", ",".join(venvs)] if venvs else []
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache",
                           "--output-format", "concise", *exclude, str(ROOT)],
                          capture_output=True, text=True, timeout=patience_s(120))
    assert done.returncode == 0, done.stdout + done.stderr
