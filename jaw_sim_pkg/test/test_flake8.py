"""Style check of jaw_sim_pkg with flake8 (configuration: [flake8] in setup.cfg)."""

from pathlib import Path
import subprocess
import sys

import pytest

PACKAGE_DIR = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = subprocess.run(
        [sys.executable, '-m', 'flake8', '--config', str(PACKAGE_DIR / 'setup.cfg'),
         str(PACKAGE_DIR)],
        capture_output=True, text=True, check=False)
    assert result.returncode == 0, (
        'flake8 found code style errors / warnings:\n' + result.stdout + result.stderr)
