"""ROS lint conventions, run as tests: ament_flake8 and ament_pep257 over the package."""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ['ehservo_ros', 'test', 'benchmarks', 'setup.py']


def _tool(name):
    path = Path(sys.executable).with_name(name)
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        pytest.fail(f'{name} is not installed: run `make venv`')
    return found


@pytest.mark.parametrize('tool', ['ament_flake8', 'ament_pep257'])
def test_ament_lint(tool):
    paths = [p for p in PATHS if (ROOT / p).exists()]
    proc = subprocess.run([_tool(tool), *paths], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
