"""Style gate: ruff (configured in ruff.toml to follow the ament flake8/pep257 conventions)."""

from pathlib import Path
import shutil
import subprocess

import pytest


ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    ruff = shutil.which('ruff')
    if ruff is None:
        pytest.fail('ruff is not installed: it is pinned in requirements/python.txt')
    result = subprocess.run([ruff, 'check', '--no-cache', '.'], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
