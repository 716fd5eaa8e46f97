"""Packaging of trailer_planner_ros (ament_python; also installable with pip).

The version lives in package.xml, which this file reads;
``trailer_planner_ros.__version__`` repeats it.
"""

from glob import glob
import os
import re

from setuptools import find_packages, setup

PACKAGE = 'trailer_planner_ros'
HERE = os.path.dirname(os.path.abspath(__file__))


def read_version() -> str:
    """Return the ``<version>`` of package.xml."""
    with open(os.path.join(HERE, 'package.xml'), encoding='utf-8') as handle:
        match = re.search(r'<version>\s*([^<\s]+)\s*</version>', handle.read())
    if match is None:
        raise RuntimeError('package.xml has no <version> element')
    return match.group(1)


def share(*parts: str) -> str:
    """Return the install path ``share/<package>/<parts>``."""
    return os.path.join('share', PACKAGE, *parts)


def files(pattern: str) -> list:
    """Return the files matching ``pattern`` relative to this directory, sorted."""
    return sorted(os.path.relpath(p, HERE) for p in glob(os.path.join(HERE, pattern)))


data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
    (share(), ['package.xml']),
    (share('msg_schemas'), files('msg_schemas/*.json')),
    (share('config'), files('config/*.yaml')),
]
if files('rviz/*.rviz'):
    data_files.append((share('rviz'), files('rviz/*.rviz')))

setup(
    name=PACKAGE,
    version=read_version(),
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=data_files,
    install_requires=['setuptools', 'numpy', 'scipy'],
    extras_require={
        'test': ['pytest', 'pytest-timeout', 'hypothesis', 'flake8', 'flake8-docstrings',
                 'mypy', 'jsonschema', 'matplotlib'],
        'plot': ['matplotlib'],
        'bench': ['casadi'],
    },
    zip_safe=True,
    maintainer='trailer_planner_ros maintainers',
    maintainer_email='trailer-planner@example.com',
    description='Exact motion planning for a car towing n trailers, with ROS 2 nodes.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'trailer_planner = trailer_planner_ros.planner_node:main',
            'trailer_simulator = trailer_planner_ros.simulator_node:main',
            'trailer-plan = trailer_planner_ros.cli:main',
        ],
    },
)
