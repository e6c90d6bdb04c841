"""The fresh-machine set-up: it picks a CPython the ROS wheels exist for, or says there is none."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FIND_PYTHON = ROOT / 'tools' / 'find-python'


def _fake_python(folder: Path, name: str, version: str):
    """Write a stand-in interpreter that reports ``version`` like CPython's version check."""
    major, minor = version.split('.')
    script = folder / name
    script.write_text('#!/bin/sh\n'
                      f'if [ "$1" = "--version" ]; then echo "Python {version}.0"; exit 0; fi\n'
                      f'exec {sys.executable} -c "import sys; '
                      f'sys.exit(({major}, {minor}) not in ((3, 11), (3, 12)))"\n')
    script.chmod(0o755)


def _run(folder: Path):
    env = {'PATH': f'{folder}:/bin_absent', 'HOME': os.environ.get('HOME', '/tmp')}
    return subprocess.run(['/bin/sh', str(FIND_PYTHON)], env=env, capture_output=True,
                          text=True, timeout=30)


@pytest.mark.parametrize('default, chosen', [('3.12', 'python3'), ('3.13', 'python3.11')])
def test_takes_a_supported_python3_or_looks_past_it(tmp_path, default, chosen):
    """A python3 that is 3.12 is taken as it is; when it is 3.13, python3.11 is taken."""
    _fake_python(tmp_path, 'python3', default)
    _fake_python(tmp_path, 'python3.11', '3.11')
    result = _run(tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(tmp_path / chosen)


def test_stops_with_a_message_when_there_is_no_supported_python(tmp_path):
    """No 3.11 or 3.12: non-zero exit and a message that names the versions needed."""
    _fake_python(tmp_path, 'python3', '3.13')
    result = _run(tmp_path)
    assert result.returncode == 1
    assert '3.11 or 3.12' in result.stderr
    assert 'Python 3.13' in result.stderr


@pytest.mark.parametrize('name', ['rclpy', 'numpy', 'scipy', 'deap', 'pymunk', 'yaml'])
def test_venv_has_the_runtime_dependencies(name):
    """`make setup` installed every runtime dependency into the interpreter running the tests."""
    __import__(name)


def test_requirements_are_pinned():
    """Every requirement is pinned to one version, so every machine builds the same venv."""
    lines = [line.split('#')[0].strip() for line in (ROOT / 'requirements.txt').read_text()
             .splitlines()]
    requirements = [line for line in lines if line]
    assert requirements
    assert all('==' in line for line in requirements), requirements
