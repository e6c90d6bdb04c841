"""pep257 docstring checks over the package, as `ros2 pkg create` ships them."""

from pathlib import Path

import pytest
from ament_pep257.main import main

ROOT = Path(__file__).resolve().parent.parent
CHECKED = [str(ROOT / p) for p in ('ehpf_ros', 'test', 'bench', 'launch') if (ROOT / p).exists()]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Find no pep257 docstring error."""
    rc = main(argv=CHECKED)
    assert rc == 0, 'Found code style errors / warnings'
