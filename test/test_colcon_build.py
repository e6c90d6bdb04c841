"""The package builds with colcon as in a Jazzy workspace, and installs what `ros2 run` needs."""

import configparser
import os
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
COLCON = Path(sys.executable).parent / 'colcon'
PACKAGE = 'ehpf_ros'


def _declared_console_scripts():
    dist = metadata.distribution(PACKAGE)
    return sorted(ep.name for ep in dist.entry_points if ep.group == 'console_scripts')


def _source_files():
    """Return the tracked files plus new, not ignored ones (what a clone would hold)."""
    listed = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'],
                            cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return [Path(line) for line in listed.splitlines() if (ROOT / line).is_file()]


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory):
    """Build a copy of the package in a fresh workspace and return its install prefix."""
    workspace = tmp_path_factory.mktemp('colcon_ws')
    source = workspace / 'src' / PACKAGE
    for rel in _source_files():
        (source / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, source / rel)
    env = dict(os.environ, PATH=f'{COLCON.parent}{os.pathsep}{os.environ["PATH"]}')
    result = subprocess.run(
        [str(COLCON), 'build', '--base-paths', 'src', '--build-base', 'build',
         '--install-base', 'install', '--event-handlers', 'console_direct-'],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / 'install' / PACKAGE


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    """setup.cfg sends console scripts to lib/<package>, the folder `ros2 run` searches."""
    config = configparser.ConfigParser()
    config.read(ROOT / 'setup.cfg')
    assert config['develop']['script_dir'] == f'$base/lib/{PACKAGE}'
    assert config['install']['install_scripts'] == f'$base/lib/{PACKAGE}'


def test_every_console_script_is_installed(install_tree):
    """Each console script the package declares is an executable under lib/ehpf_ros/."""
    for name in _declared_console_scripts():
        script = install_tree / 'lib' / PACKAGE / name
        assert script.is_file(), f'{script} missing'
        assert os.access(script, os.X_OK)


def test_package_xml_and_ament_index_marker_are_installed(install_tree):
    """`ros2 pkg` finds the package through its marker and its manifest."""
    assert (install_tree / 'share' / PACKAGE / 'package.xml').read_text() == \
        (ROOT / 'package.xml').read_text()
    assert (install_tree / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / PACKAGE).is_file()


def test_config_and_launch_files_are_installed(install_tree):
    """Every file under config/ (worlds, parameters, RViz) and launch/ is in share/ehpf_ros/."""
    shipped = [p for p in _source_files() if p.parts[0] in ('config', 'launch')]
    assert any(p.parts[:2] == ('config', 'worlds') for p in shipped)
    for rel in shipped:
        installed = install_tree / 'share' / PACKAGE / rel
        assert installed.is_file(), f'{installed} missing'


def test_installed_package_finds_its_worlds(install_tree):
    """From the install tree, the world loader finds worlds in share/ via the ament index."""
    site = next((install_tree / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install_tree), PYTHONPATH=str(site))
    code = 'from ehpf_ros.world.model import worlds_dir, load_world; ' \
           'print(worlds_dir()); print(load_world("two_walls").name)'
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=60, cwd=install_tree)
    assert result.returncode == 0, result.stderr
    folder, name = result.stdout.split()
    assert Path(folder) == install_tree / 'share' / PACKAGE / 'config' / 'worlds'
    assert name == 'two_walls'
