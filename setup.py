"""Build script of the ehpf_ros ament_python package."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'ehpf_ros'
HERE = Path(__file__).resolve().parent


def share_files(folder):
    """Map every file under ``folder`` to share/ehpf_ros/<folder>/..., keeping subfolders."""
    by_dir = {}
    for path in sorted((HERE / folder).rglob('*')):
        if path.is_file():
            rel = path.relative_to(HERE)
            by_dir.setdefault(str(Path('share', PACKAGE, rel.parent)), []).append(str(rel))
    return sorted(by_dir.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *share_files('config'),
        *share_files('launch'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ehpf_ros developers',
    maintainer_email='ehpf-ros@example.org',
    description='Evolutionary harmonic potential fields for ROS 2: simulator, planner, optimiser.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'simulator = ehpf_ros.nodes.simulator:main',
            'campaign = ehpf_ros.evaluation.campaign:main',
            'experiment = ehpf_ros.evaluation.experiment:main',
            'optimiser = ehpf_ros.nodes.optimiser:main',
            'planner = ehpf_ros.nodes.planner:main',
        ],
    },
)
