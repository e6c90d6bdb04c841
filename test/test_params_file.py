"""config/ehpf.yaml, the launch file's parameters, names only real parameters of the right type."""

import importlib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
PARAMS = yaml.safe_load((ROOT / 'config' / 'ehpf.yaml').read_text())
MODULES = {'simulator': 'ehpf_ros.nodes.simulator', 'planner': 'ehpf_ros.nodes.planner',
           'optimiser': 'ehpf_ros.nodes.optimiser'}


SHARED = '/**'  # the block every node reads: the planner's and the optimiser's clearance model


def test_the_file_configures_the_three_nodes():
    """One ros__parameters block per node, as launch_ros expects, and one shared by all."""
    assert set(PARAMS) == set(MODULES) | {SHARED}
    assert all(set(block) == {'ros__parameters'} for block in PARAMS.values())


def test_the_shared_block_names_parameters_of_the_planner_and_the_optimiser():
    """The clearance model is set once, for both nodes, with the same type and range."""
    for node in ('planner', 'optimiser'):
        settings = importlib.import_module(MODULES[node]).SETTINGS
        for name, value in PARAMS[SHARED]['ros__parameters'].items():
            assert name in settings, f'{node}: {name} is not a parameter'
            assert type(value) is type(settings[name].default)
            assert settings[name].low <= value <= settings[name].high


@pytest.mark.parametrize('node', sorted(MODULES))
def test_every_key_is_a_parameter_of_its_node_with_its_type_and_range(node):
    """A misspelt key or a value of the wrong type or out of range would fail at launch."""
    settings = importlib.import_module(MODULES[node]).SETTINGS
    for name, value in PARAMS[node]['ros__parameters'].items():
        assert name in settings, f'{node}: {name} is not a parameter'
        setting = settings[name]
        assert type(value) is type(setting.default), f'{node}.{name}: {value!r}'
        if setting.low is not None and not isinstance(value, (bool, str)):
            assert setting.low <= value <= setting.high, f'{node}.{name}: {value} out of range'
