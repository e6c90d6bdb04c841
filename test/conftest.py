"""
Shared test set-up: a private DDS domain per run, discovery on this machine, ROS fixtures.

The environment is set at import time, before any test imports rclpy, so that every node a
test creates (and every process it starts) joins this run's own ``ROS_DOMAIN_ID`` and never
talks to another machine or another test run.
"""

import importlib.util
import os
from pathlib import Path
import random
import sys
import tempfile
import time

import pytest
from hypothesis import HealthCheck, settings

# Hypothesis profiles of the fuzz tests, chosen by EHPF_HYPOTHESIS_PROFILE:
#   ci (the default): few examples, derandomised (the same on every run), so CI is reproducible;
#   long: at least 2000 examples per test, randomised, for a fuzzing run by hand, e.g.
#     EHPF_HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest test/test_fuzz_world.py
# No example database is written: a failure prints its example and the @reproduce_failure
# blob, and is kept as an explicit @example.
settings.register_profile('ci', max_examples=50, deadline=None, derandomize=True,
                          database=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile('long', max_examples=2000, deadline=None, database=None,
                          print_blob=True, suppress_health_check=[HealthCheck.too_slow])
PROFILE = os.environ.get('EHPF_HYPOTHESIS_PROFILE', 'ci')
settings.load_profile(PROFILE)
LONG_MIN_EXAMPLES = 2000  # per test in the long profile, the costly ones included
BENCH = Path(__file__).resolve().parent.parent / 'bench'


def costly_examples(divisor: int, least: int) -> int:
    """
    Return the examples of a fuzz test that costs more than most (nodes, DDS, huge messages).

    In ci a ``divisor``-th of the profile's (at least ``least``), so that CI stays quick; in
    long as many as any other test, so that every interface gets LONG_MIN_EXAMPLES.
    """
    if PROFILE == 'long':
        return max(LONG_MIN_EXAMPLES, settings.default.max_examples)
    return max(least, settings.default.max_examples // divisor)


def load_bench(name: str):
    """
    Load ``bench/<name>.py`` as the module ``name`` (bench/ is no package) and return it.

    It is entered in ``sys.modules`` under that name, where a dataclass of it looks itself up.
    """
    spec = importlib.util.spec_from_file_location(name, BENCH / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


# Valid Fast DDS domain ids on Linux are 0..101 and 215..232; 1..80 leaves 0 (the default) to
# whatever a developer runs by hand and 81..101 to campaigns. The process id keeps parallel
# runs apart.
_DOMAIN_ID = os.environ.get('EHPF_TEST_DOMAIN_ID') or str(
    1 + (os.getpid() + random.SystemRandom().randrange(80)) % 80)
os.environ['ROS_DOMAIN_ID'] = _DOMAIN_ID
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='ehpf_ros_test_log_'))
os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_report_header(config):
    """Say which DDS domain this run uses, so that a stray message can be traced."""
    return f'ROS_DOMAIN_ID={_DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'


@pytest.fixture
def ros_context():
    """Give a test its own initialised rclpy Context, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_namespace(request):
    """Give a test a topic namespace of its own, e.g. ``/test_smoke_3f2a``."""
    name = ''.join(c if c.isalnum() else '_' for c in request.node.name)[:40]
    return f'/{name}_{random.SystemRandom().randrange(16 ** 6):06x}'


def spin_until(executor, predicate, timeout_s, step_s=0.05):
    """
    Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` wall seconds pass.

    Returns the last value of the predicate, so that the caller asserts on it.
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return predicate()
        executor.spin_once(timeout_sec=step_s)
    return True


@pytest.fixture(name='spin_until')
def spin_until_fixture():
    """Give tests :func:`spin_until`."""
    return spin_until
