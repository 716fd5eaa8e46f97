"""Packaging of trailer_planner_ros (ament_python; also installable with pip).

The version lives in package.xml, which this file reads;
``trailer_planner_ros.__version__`` repeats it.

One layout for every install: ``pip install .``, ``pip install -e .``, ``colcon build``
and ``colcon build --symlink-install`` all give, under their prefix,

* ``bin/<executable>``: the console scripts (pip and setuptools put them there);
* ``lib/trailer_planner_ros/<executable>``: what ``ros2 run`` looks up, small shell
  shims (``resource/lib/``) that run ``../../bin/<executable>``;
* ``share/ament_index/resource_index/packages/trailer_planner_ros``: the ament index
  marker, and ``share/trailer_planner_ros/`` with package.xml, config, rviz, launch
  and msg_schemas.

These are ``data_files``. An editable wheel (PEP 660, what ``pip install -e`` builds)
carries no data files, so :class:`EditableWheelWithData` adds them to it (copies: a
changed config file needs the editable install run again).
"""

import base64
from glob import glob
import hashlib
import os
import re
import zipfile

from setuptools import find_packages, setup

PACKAGE = 'trailer_planner_ros'
HERE = os.path.dirname(os.path.abspath(__file__))
#: Console scripts: name -> entry point. Each has its shim in resource/lib/.
EXECUTABLES = {
    'trailer_planner': 'trailer_planner_ros.planner_node:main',
    'trailer_simulator': 'trailer_planner_ros.simulator_node:main',
    'trailer-plan': 'trailer_planner_ros.cli:main',
}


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


DATA_FILES = [
    ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
    (share(), ['package.xml']),
    (share('msg_schemas'), files('msg_schemas/*.json')),
    (share('config'), files('config/*.yaml')),
    (share('rviz'), files('rviz/*.rviz')),
    (share('launch'), files('launch/*.launch.py')),
    (os.path.join('lib', PACKAGE), [os.path.join('resource', 'lib', name)
                                    for name in EXECUTABLES]),
]


def _record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b'=')
    return f'{name},sha256={digest.decode()},{len(data)}'


def add_data_files(wheel: str, data_files: list, version: str) -> int:
    """Add ``data_files`` to the wheel file ``wheel`` (``<name>.data/data/``, RECORD).

    Files the wheel already holds are left as they are; file modes (the shims'
    executable bit) are kept. Returns the number of files added.
    """
    data_dir = f'{PACKAGE}-{version}.data/data/'
    with zipfile.ZipFile(wheel) as old:
        entries = [(info, old.read(info)) for info in old.infolist()]
    names = {info.filename for info, _ in entries}
    record_name = next(n for n in names if n.endswith('.dist-info/RECORD'))
    added = []
    for target, sources in data_files:
        for source in sources:
            name = data_dir + '/'.join([*target.split(os.sep), os.path.basename(source)])
            if name in names:
                continue
            path = os.path.join(HERE, source)
            with open(path, 'rb') as handle:
                data = handle.read()
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = (os.stat(path).st_mode & 0o777 | 0o100000) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            added.append((info, data))
    if not added:
        return 0
    record_info, record = next((i, d) for i, d in entries if i.filename == record_name)
    lines = [line for line in record.decode().splitlines() if line]
    lines += [_record_line(info.filename, data) for info, data in added]
    tmp = wheel + '.tmp'
    with zipfile.ZipFile(tmp, 'w', zipfile.ZIP_DEFLATED) as new:
        for info, data in entries:
            if info is not record_info:
                new.writestr(info, data)
        for info, data in added:
            new.writestr(info, data)
        new.writestr(record_info, ('\n'.join(lines) + '\n').encode())
    os.replace(tmp, wheel)
    return len(added)


cmdclass = {}
try:
    from setuptools.command.editable_wheel import editable_wheel
except ImportError:  # setuptools < 64: no PEP 660 editable wheels
    pass
else:
    class EditableWheelWithData(editable_wheel):
        """``editable_wheel`` whose wheel also installs the data files."""

        def run(self) -> None:
            """Build the editable wheel, then add the data files to it."""
            super().run()
            wheels = glob(os.path.join(self.dist_dir, f'{PACKAGE}-*.whl'))
            if wheels:
                add_data_files(max(wheels, key=os.path.getmtime), DATA_FILES,
                               read_version())

    cmdclass['editable_wheel'] = EditableWheelWithData

setup(
    name=PACKAGE,
    version=read_version(),
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=DATA_FILES,
    cmdclass=cmdclass,
    install_requires=['setuptools', 'numpy', 'scipy'],
    extras_require={
        'test': ['pytest', 'pytest-timeout', 'hypothesis', 'flake8', 'flake8-docstrings',
                 'mypy', 'jsonschema', 'matplotlib', 'pyyaml', 'colcon-common-extensions'],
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
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
