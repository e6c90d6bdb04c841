"""flake8 over the package, as `ros2 pkg create` ships it (ament_flake8: 99 columns)."""

from pathlib import Path

import pytest
from ament_flake8.main import main_with_errors

ROOT = Path(__file__).resolve().parent.parent
CHECKED = [str(ROOT / p) for p in ('ehpf_ros', 'test', 'bench', 'launch', 'tools', 'setup.py')
           if (ROOT / p).exists()]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """Find no flake8 error in the package, its tests, benchmarks and launch files."""
    rc, errors = main_with_errors(argv=CHECKED)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
