"""The launch file, read without ``launch``: every name it uses exists.

``launch/trailer_planner.launch.py`` is parsed with :mod:`ast` (``launch`` and
``launch_ros`` are not installed here): its nodes' package, executables and names,
the parameters it sets, the launch arguments it declares and reads, and the share
files it names must match setup.py, the parameter tables and config/params.yaml.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

from trailer_planner_ros import params

ROOT = Path(__file__).resolve().parent.parent
LAUNCH = ROOT / 'launch' / 'trailer_planner.launch.py'
PACKAGE = 'trailer_planner_ros'
ARGUMENTS = {'trailers', 'namespace', 'use_sim_time', 'params_file'}
#: Parameters every node has besides its own table.
ROS_PARAMETERS = {'use_sim_time'}
NODE_PARAMETERS = {
    'trailer_planner': {s.name for s in params.PLANNER_PARAMETERS} | ROS_PARAMETERS,
    'trailer_simulator': {s.name for s in params.SIMULATOR_PARAMETERS} | ROS_PARAMETERS,
}


def tree(path: Path) -> ast.Module:
    """Parse ``path``."""
    return ast.parse(path.read_text(encoding='utf-8'), filename=str(path))


def calls(module: ast.AST, name: str) -> list:
    """Return every call of ``name(...)`` in ``module``."""
    return [node for node in ast.walk(module) if isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name) and node.func.id == name]


def keyword(call: ast.Call, name: str) -> ast.AST:
    """Return the value of keyword argument ``name`` of ``call``."""
    for item in call.keywords:
        if item.arg == name:
            return item.value
    raise AssertionError(f'{ast.unparse(call)[:60]} has no {name}=')


def console_scripts() -> set:
    """Return the executables setup.py installs (keys of its EXECUTABLES)."""
    for node in tree(ROOT / 'setup.py').body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'EXECUTABLES' for t in node.targets):
            return set(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no EXECUTABLES')


@pytest.fixture(scope='module')
def launch() -> ast.Module:
    return tree(LAUNCH)


def test_nodes_are_executables_of_this_package_with_their_names(launch):
    nodes = calls(launch, 'Node')
    assert len(nodes) == 2
    executables = console_scripts()
    seen = set()
    for node in nodes:
        package = keyword(node, 'package')
        assert isinstance(package, ast.Name) and package.id == 'PACKAGE'
        executable = ast.literal_eval(keyword(node, 'executable'))
        assert executable in executables
        assert (ROOT / 'resource' / 'lib' / executable).is_file()  # ros2 run's entry point
        assert ast.literal_eval(keyword(node, 'name')) == executable  # the node's default
        seen.add(executable)
    assert seen == {'trailer_planner', 'trailer_simulator'}
    constant = [n for n in launch.body if isinstance(n, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == 'PACKAGE' for t in n.targets)]
    assert ast.literal_eval(constant[0].value) == PACKAGE


def test_parameters_set_by_the_launch_file_are_declared_by_the_nodes(launch):
    for node in calls(launch, 'Node'):
        executable = ast.literal_eval(keyword(node, 'executable'))
        dictionaries = [n for n in ast.walk(keyword(node, 'parameters'))
                        if isinstance(n, ast.Dict)]
        assert dictionaries, f'{executable}: no parameters'
        names = {ast.literal_eval(k) for d in dictionaries for k in d.keys}
        assert 'trailers' in names
        unknown = names - NODE_PARAMETERS[executable]
        assert not unknown, f'{executable}: undeclared parameters {unknown}'


def test_arguments_declared_and_read_are_the_same(launch):
    declared = {ast.literal_eval(c.args[0]) for c in calls(launch, 'DeclareLaunchArgument')}
    assert declared == ARGUMENTS
    read = {ast.literal_eval(c.args[0]) for c in calls(launch, 'LaunchConfiguration')}
    assert read == ARGUMENTS
    defaults = {ast.literal_eval(c.args[0]): keyword(c, 'default_value')
                for c in calls(launch, 'DeclareLaunchArgument')}
    config = yaml.safe_load((ROOT / 'config' / 'params.yaml').read_text())
    for node in NODE_PARAMETERS:
        assert int(ast.literal_eval(defaults['trailers'])) == \
            config[f'/**/{node}']['ros__parameters']['trailers']


def test_share_files_named_exist_and_are_installed(launch):
    joins = [c for c in ast.walk(launch) if isinstance(c, ast.Call)
             and ast.unparse(c.func) == 'os.path.join']
    assert joins
    setup = (ROOT / 'setup.py').read_text()
    for join in joins:
        first = join.args[0]
        assert ast.unparse(first) == 'get_package_share_directory(PACKAGE)'
        relative = Path(*[ast.literal_eval(a) for a in join.args[1:]])
        assert (ROOT / relative).is_file(), relative
        assert f"'{relative.parent}/*" in setup, f'{relative} is not installed by setup.py'
    assert "files('launch/*.launch.py')" in setup


def test_the_default_parameter_file_names_only_declared_parameters():
    config = yaml.safe_load((ROOT / 'config' / 'params.yaml').read_text())
    assert set(config) == {f'/**/{node}' for node in NODE_PARAMETERS}
    for node, names in NODE_PARAMETERS.items():
        given = set(config[f'/**/{node}']['ros__parameters'])
        assert given <= names, f'{node}: unknown parameters {given - names}'
