"""package.xml declares what a ROS 2 workspace must install to run the package, no more."""

import ast
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = [ROOT / 'ehpf_ros', ROOT / 'launch']  # what an installed package runs
# The rosdep key of every third-party module the sources import. A module missing here fails
# the test until its key is added (and declared in package.xml).
ROSDEP_KEYS = {
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'deap': 'python3-deap',
    'diagnostic_msgs': 'diagnostic_msgs',
    'geometry_msgs': 'geometry_msgs',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'matplotlib': 'python3-matplotlib',
    'nav_msgs': 'nav_msgs',
    'numpy': 'python3-numpy',
    'PIL': 'python3-pil',
    'pymunk': 'python3-pymunk-pip',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'rosgraph_msgs': 'rosgraph_msgs',
    'scipy': 'python3-scipy',
    'sensor_msgs': 'sensor_msgs',
    'shapely': 'python3-shapely',
    'std_msgs': 'std_msgs',
    'std_srvs': 'std_srvs',
    'tf2_msgs': 'tf2_msgs',
    'tf2_ros': 'tf2_ros_py',
    'visualization_msgs': 'visualization_msgs',
    'yaml': 'python3-yaml',
}
# Imported, but not declared on purpose: rosdep has no key, and the code works without it.
UNDECLARED = {'qdldl': 'field.py falls back to SciPy SuperLU',
              'rosbags': 'only experiment --bag needs it (bag_recorder.py)',
              'dask': 'only the campaign command needs it (campaign.py)',
              'distributed': 'only the campaign command needs it (campaign.py)'}


def third_party_imports() -> dict[str, set[str]]:
    """Return {top-level module: files importing it} for imports outside stdlib and ehpf_ros."""
    found = {}
    for folder in SOURCES:
        for path in sorted(folder.rglob('*.py')):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [alias.name for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.split('.')[0]
                    if top not in sys.stdlib_module_names and top not in ('ehpf_ros',
                                                                          '__future__'):
                        found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    return found


def declared(tag: str) -> set[str]:
    """Return the keys of package.xml's elements ``tag``."""
    return {element.text.strip() for element in
            ElementTree.parse(ROOT / 'package.xml').getroot().iter(tag)}


def test_every_imported_module_has_a_rosdep_key():
    """A new third-party import needs its key here before package.xml can be checked."""
    unknown = {name: sorted(files) for name, files in third_party_imports().items()
               if name not in ROSDEP_KEYS and name not in UNDECLARED}
    assert not unknown, f'no rosdep key known for {unknown}'


def test_exec_depends_are_exactly_the_imported_modules():
    """Nothing imported is missing from exec_depend, and no exec_depend is left unused."""
    imported = third_party_imports()
    needed = {ROSDEP_KEYS[name] for name in imported if name in ROSDEP_KEYS}
    exec_depends = declared('exec_depend')
    assert needed - exec_depends == set(), 'missing in package.xml'
    assert exec_depends - needed == set(), 'declared but imported nowhere'
    assert {'numpy', 'scipy', 'rclpy', 'shapely', 'pymunk', 'tf2_ros'} <= set(imported)
    assert not declared('depend') & exec_depends  # each key declared once


def test_the_walk_sees_imports_inside_functions():
    """Optional imports inside try blocks and functions count too (tf2_ros, qdldl)."""
    imported = third_party_imports()
    assert 'ehpf_ros/nodes/transforms.py' in imported['tf2_ros']
    assert 'ehpf_ros/field/harmonic.py' in imported['qdldl']
