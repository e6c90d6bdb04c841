"""
launch/ehpf.launch.py and config/ehpf.rviz: the nodes, their parameters and remappings.

The launch description is generated only where ``launch`` and ``launch_ros`` are installed (a
Jazzy workspace, with this package built so that its share folder is found); the venv of the
PyPI wheels has neither, and the test skips there. The RViz configuration is checked anywhere.
"""

import importlib.util
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'ehpf.launch.py'


def topic_values(tree):
    """Yield every ``Topic: {Value: ...}`` of an RViz configuration, nested anywhere."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            if key == 'Topic' and isinstance(value, dict) and 'Value' in value:
                yield value['Value']
            else:
                yield from topic_values(value)
    elif isinstance(tree, list):
        for item in tree:
            yield from topic_values(item)


def test_rviz_topics_are_relative_so_that_a_namespace_shows_them():
    """No topic name starts with '/', and the fixed frame is the world file's (map)."""
    config = yaml.safe_load((ROOT / 'config' / 'ehpf.rviz').read_text())
    topics = list(topic_values(config))
    assert {'scan', 'walls', 'changing', 'ehpf/evolved_path', 'goal_pose'} <= set(topics)
    assert [t for t in topics if t.startswith('/')] == []
    assert config['Visualization Manager']['Global Options']['Fixed Frame'] == 'map'


def launched_nodes():
    """Return {node name: (package, executable, namespace, parameters, remappings)}."""
    # launch.actions, not launch: this repository's launch/ folder imports as a namespace.
    pytest.importorskip('launch.actions',
                        reason='launch is not installed here (a Jazzy install has it)')
    pytest.importorskip('launch_ros.actions', reason='launch_ros is not installed here')
    packages = pytest.importorskip('ament_index_python.packages',
                                   reason='ament_index_python is not installed here')
    try:
        packages.get_package_share_directory('ehpf_ros')
    except packages.PackageNotFoundError:
        pytest.skip('ehpf_ros is not installed in a workspace here')
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument
    from launch.utilities import perform_substitutions
    from launch_ros.actions import Node

    spec = importlib.util.spec_from_file_location('ehpf_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            context.launch_configurations[entity.name] = perform_substitutions(
                context, entity.default_value)
    context.launch_configurations['namespace'] = 'robot1'
    nodes = {}
    for entity in description.entities:
        if not isinstance(entity, Node):
            continue
        entity._perform_substitutions(context)
        parameters = {}
        for argument, is_file in entity.expanded_parameter_arguments:
            if is_file:
                for block in yaml.safe_load(Path(argument).read_text()).values():
                    parameters.update(block.get('ros__parameters', {}))
            else:
                name, _, value = argument.partition(':=')
                parameters[name] = yaml.safe_load(value)
        nodes[entity.expanded_node_name] = (
            perform_substitutions(context, entity.node_package),
            perform_substitutions(context, entity.node_executable),
            entity.expanded_node_namespace, parameters, dict(entity.expanded_remappings or []))
    return nodes


def test_the_launch_file_starts_the_three_nodes_as_the_experiment_does():
    """
    Simulator, planner and optimiser (RViz off by default) start in the namespace given.

    All three take the world; planner and optimiser simulated time, the map frame and the
    simulator's ground truth remapped onto their odom, as the experiment runs them.
    """
    nodes = launched_nodes()
    assert {'simulator', 'planner', 'optimiser'} <= set(nodes)
    for name in ('simulator', 'planner', 'optimiser'):
        package, executable, namespace, parameters, _ = nodes[name]
        assert (package, executable) == ('ehpf_ros', name)
        assert namespace == '/robot1'
        assert parameters['world'] == 'two_walls'
    for name in ('planner', 'optimiser'):
        _, _, _, parameters, remappings = nodes[name]
        assert parameters['use_sim_time'] is True and parameters['odom_frame'] == 'map'
        assert remappings == {'odom': 'ground_truth/odom'}
    assert nodes['simulator'][4] == {}
