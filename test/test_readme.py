"""The README stays true: its first lines give the two commands, its tables match the nodes."""

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / 'README.md').read_text()


def _node_docs():
    spec = importlib.util.spec_from_file_location('node_docs', ROOT / 'tools' / 'node_docs.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules['node_docs'] = module
    spec.loader.exec_module(module)
    return module


def test_first_lines_give_demo_and_test_commands():
    """A newcomer finds `make demo` and `make test` at the top, and both targets exist."""
    head = '\n'.join(README.splitlines()[:12])
    assert 'make demo' in head and 'make test' in head
    makefile = (ROOT / 'Makefile').read_text()
    assert re.search(r'^demo:', makefile, re.M) and re.search(r'^test:', makefile, re.M)
    assert 'make test' in (ROOT / '.ci' / 'run').read_text()


@pytest.mark.parametrize('node_name', ['simulator', 'planner', 'optimiser'])
def test_interface_tables_match_the_nodes(node_name):
    """Each node's topics, services and parameters in the README are what the node declares."""
    table = _node_docs().node_tables(node_name, _node_docs().NODES[node_name])
    assert table in README, (f'README.md is out of date for {node_name}: run '
                             f'`.venv/bin/python tools/node_docs.py --write`')


def test_every_console_script_is_documented():
    """Each console script named in setup.py appears in the README."""
    setup = (ROOT / 'setup.py').read_text()
    scripts = re.findall(r"'(\w+) = ehpf_ros[\w.]*:main'", setup)
    assert scripts
    for script in scripts:
        assert f'`{script}`' in README, script
