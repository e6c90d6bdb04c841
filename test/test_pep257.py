"""pep257 docstring checks over the package, as `ros2 pkg create` ships them."""

import pytest
from ament_pep257.main import main


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """Find no pep257 docstring error."""
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found code style errors / warnings'
