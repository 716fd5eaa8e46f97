"""Installs: pip (wheel and editable) and colcon (copy and symlink) give one layout.

Each install goes into a temporary prefix from a copy of the package's files (the
checkout stays clean), and is checked the way ``ros2 pkg`` and ``ros2 run`` look a
package up: the ament index marker ``share/ament_index/resource_index/packages/<pkg>``
gives the prefix, ``<prefix>/lib/<pkg>/<executable>`` must be an executable file, and
``share/<pkg>/`` holds package.xml, the parameters, the RViz config, the launch file
and msg_schemas. Each executable is then run (``--help`` of ``trailer-plan``, a
refused start-up parameter of the two nodes) through its ``lib/`` entry point.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.timeout(300)

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'trailer_planner_ros'
EXECUTABLES = ('trailer_planner', 'trailer_simulator', 'trailer-plan')
#: What a source copy needs to build (everything setup.py reads).
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'README.md', 'resource', PACKAGE,
           'msg_schemas', 'config', 'rviz', 'launch')
SHARE_FILES = ['package.xml', 'config/params.yaml', 'rviz/trailer_planner.rviz',
               'launch/trailer_planner.launch.py'] + [
    f'msg_schemas/{p.name}' for p in sorted((ROOT / 'msg_schemas').glob('*.json'))]
#: Run by ament_index_python as ros2pkg and ros2run do: the prefix of the package,
#: its share directory, and the executables under lib/<pkg> (ros2 pkg executables).
LOOKUP = textwrap.dedent('''
    import json, os, sys
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    prefix = get_package_prefix(sys.argv[1])
    folder = os.path.join(prefix, 'lib', sys.argv[1])
    executables = sorted(
        name for name in os.listdir(folder)
        if os.path.isfile(os.path.join(folder, name))
        and os.access(os.path.join(folder, name), os.X_OK))
    print(json.dumps({'prefix': prefix, 'share': get_package_share_directory(sys.argv[1]),
                      'executables': executables}))
''')


def source_copy(tmp_path: Path) -> Path:
    """Copy the files a build needs into ``tmp_path/src/<pkg>``; return that folder."""
    target = tmp_path / 'src' / PACKAGE
    target.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, target / name, ignore=ignore, symlinks=True)
        elif path.exists():
            shutil.copy2(path, target / name)
    return target


def run(command: list, cwd: Path, env: dict | None = None, timeout: float = 240.0) -> str:
    """Run ``command``; fail the test with its output when it fails."""
    result = subprocess.run(command, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, timeout=timeout)
    assert result.returncode == 0, f'{command} exited {result.returncode}:\n{result.stdout}'
    return result.stdout


def clean_environment(**extra: str) -> dict:
    """Return the environment without ament/colcon prefixes of the caller, plus ``extra``."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH')}
    env.update(extra)
    return env


def check_layout(prefix: Path, python_path: list) -> None:
    """Assert the ament layout under ``prefix`` and run each executable from lib/."""
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'no ament index marker {marker}'
    share = prefix / 'share' / PACKAGE
    missing = [name for name in SHARE_FILES if not (share / name).is_file()]
    assert not missing, f'not installed under {share}: {missing}'
    env = clean_environment(AMENT_PREFIX_PATH=str(prefix),
                            PYTHONPATH=os.pathsep.join(str(p) for p in python_path))
    found = json.loads(run([sys.executable, '-c', LOOKUP, PACKAGE], prefix, env))
    assert Path(found['prefix']) == prefix
    assert Path(found['share']) == share
    assert found['executables'] == sorted(EXECUTABLES)
    lib = prefix / 'lib' / PACKAGE
    usage = run([str(lib / 'trailer-plan'), '--help'], prefix, env, timeout=60)
    assert 'usage: trailer-plan' in usage
    # Both nodes start, read their parameters and refuse a bad one with its reason
    # (exit 2), without joining any ROS graph for long.
    for node in ('trailer_planner', 'trailer_simulator'):
        result = subprocess.run([str(lib / node), '--ros-args', '-p', 'hitch_length:=-1.0'],
                                cwd=prefix, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, timeout=60)
        assert result.returncode == 2 and 'hitch_length' in result.stdout, result.stdout


def site_packages(prefix: Path) -> Path:
    """Return ``<prefix>/lib/pythonX.Y/site-packages``."""
    return prefix / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}' / \
        'site-packages'


def scratch_venv(path: Path) -> Path:
    """Create a venv at ``path`` that also sees this interpreter's packages (ROS, pip).

    Its own site-packages comes first, so what is installed into it is what runs.
    """
    run([sys.executable, '-m', 'venv', '--without-pip', str(path)], path.parent)
    base = site_packages(Path(sys.prefix))
    (site_packages(path) / 'zz_base_packages.pth').write_text(
        f'import site; site.addsitedir({str(base)!r})\n')
    return path


@pytest.mark.parametrize('editable', [False, True], ids=['pip-install', 'pip-install-e'])
def test_pip_install_gives_the_ament_layout(tmp_path, editable):
    source = source_copy(tmp_path)
    prefix = scratch_venv(tmp_path / 'venv')
    python = str(prefix / 'bin' / 'python')
    command = [python, '-m', 'pip', 'install', '--quiet', '--no-deps']
    run(command + (['-e', str(source)] if editable else [str(source)]), tmp_path,
        clean_environment(PIP_DISABLE_PIP_VERSION_CHECK='1'))
    for name in EXECUTABLES:
        assert (prefix / 'bin' / name).is_file(), f'no console script bin/{name}'
    check_layout(prefix, [])
    where = run([python, '-c', 'import trailer_planner_ros as m; print(m.__file__)'],
                tmp_path, clean_environment())
    installed = source / PACKAGE if editable else site_packages(prefix) / PACKAGE
    assert Path(where.strip()).parent == installed


def colcon() -> str:
    """Return the colcon beside this interpreter (the test extras install it)."""
    path = Path(sys.executable).parent / 'colcon'
    if not path.exists():
        pytest.skip('colcon is not installed (pip install .[test] installs it)')
    return str(path)


@pytest.mark.parametrize('symlink', [False, True], ids=['colcon', 'colcon-symlink'])
def test_colcon_build_gives_the_ament_layout(tmp_path, symlink):
    source = source_copy(tmp_path)
    command = [colcon(), 'build', '--packages-select', PACKAGE, '--base-paths',
               str(source.parent)] + (['--symlink-install'] if symlink else [])
    run(command, tmp_path, clean_environment())
    prefix = tmp_path / 'install' / PACKAGE
    for name in EXECUTABLES:
        assert (prefix / 'bin' / name).is_file(), f'no console script bin/{name}'
    # What sourcing install/setup.bash puts on PYTHONPATH for this package.
    python_path = [site_packages(prefix)]
    if symlink:
        python_path.insert(0, tmp_path / 'build' / PACKAGE)
    check_layout(prefix, python_path)
    if symlink:
        linked = prefix / 'share' / PACKAGE / 'config' / 'params.yaml'
        assert linked.is_symlink()


def test_package_xml_declares_the_test_dependencies():
    """Each test extra of setup.py has its rosdep key in package.xml (colcon needs them)."""
    import ast
    import xml.etree.ElementTree as ElementTree
    manifest = ElementTree.parse(ROOT / 'package.xml').getroot()
    declared = {e.text for e in manifest.iter('test_depend')}
    setup = ast.parse((ROOT / 'setup.py').read_text())
    extras = next(node for node in ast.walk(setup) if isinstance(node, ast.keyword)
                  and node.arg == 'extras_require')
    test = ast.literal_eval(extras.value)['test']
    keys = {'pyyaml': 'python3-yaml'}
    wanted = {keys.get(name, f'python3-{name}') for name in test
              if name != 'colcon-common-extensions'}  # the tool itself, not a dependency
    assert wanted <= declared, f'missing test_depend: {sorted(wanted - declared)}'
    assert not declared & {'ament_flake8', 'ament_pep257'}, 'linters declared but unused'
