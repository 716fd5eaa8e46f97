"""Drift tests: running nodes ↔ msg_schemas/interfaces.json ↔ README.md.

A topic, service or parameter that exists in a node but not in the interface
description (or the other way round), with another type, QoS, default, range or
read-only flag, fails here; so does one described in msg_schemas/ but absent from the
README, and an interface row of the README that msg_schemas/ does not know.
"""

from __future__ import annotations

import json
from pathlib import Path
import re

import jsonschema
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from trailer_planner_ros import params, schemas
from trailer_planner_ros.planner_node import TrailerPlannerNode
from trailer_planner_ros.simulator_node import TrailerSimulatorNode

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parent.parent
#: Interfaces every rclpy node has; not described in msg_schemas/.
STANDARD_TOPICS = {'/rosout', '/parameter_events', '/clock'}
STANDARD_SERVICES = {'describe_parameters', 'get_parameter_types', 'get_parameters',
                     'list_parameters', 'set_parameters', 'set_parameters_atomically',
                     'get_type_description'}
STANDARD_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
TYPES = {ParameterType.PARAMETER_INTEGER: 'integer', ParameterType.PARAMETER_DOUBLE: 'double',
         ParameterType.PARAMETER_STRING: 'string', ParameterType.PARAMETER_BOOL: 'bool',
         ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array'}
CLASSES = {'TrailerPlannerNode': TrailerPlannerNode,
           'TrailerSimulatorNode': TrailerSimulatorNode}


def described(name: str) -> dict:
    for node in schemas.interfaces()['nodes']:
        if node['name'] == name:
            return node
    raise AssertionError(f'{name} not in interfaces.json')


def type_name(cls) -> str:
    module = cls.__module__.split('.')
    return f'{module[0]}/{module[1]}/{cls.__name__}'


def relative(name: str, namespace: str) -> str:
    prefix = namespace.rstrip('/') + '/'
    return name[len(prefix):] if name.startswith(prefix) else name


def test_interfaces_document_is_valid():
    schema = schemas.load('interfaces.schema.json')
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(schemas.interfaces(), schema)
    for node in schemas.interfaces()['nodes']:
        for service in node['services']:
            message = service['response']['message']
            for key in ('schema', 'schema_on_failure'):
                if key in message:
                    jsonschema.Draft202012Validator.check_schema(schemas.load(message[key]))


def test_schema_dir_is_the_package_folder():
    assert (schemas.schema_dir() / 'plan_response.schema.json').is_file()
    shipped = sorted(p.name for p in (ROOT / 'msg_schemas').glob('*.json'))
    assert shipped == sorted(p.name for p in schemas.schema_dir().glob('*.json'))


@pytest.mark.parametrize('node_name', ['trailer_planner', 'trailer_simulator'])
def test_running_node_matches_description(harness, node_name):
    doc = described(node_name)
    node = harness.add(CLASSES[doc['class']](namespace=harness.namespace,
                                             context=harness.context))
    assert node.get_name() == doc['name']
    ns = node.get_namespace()

    live = {}
    private = node.get_fully_qualified_name() + '/'
    for pub in node.publishers:
        if pub.topic_name.startswith(private):  # ~/name
            live[('~/' + pub.topic_name[len(private):], 'publishes')] = pub
        elif pub.topic_name not in STANDARD_TOPICS or (
                pub.topic_name == '/clock' and node_name == 'trailer_simulator'):
            live[(relative(pub.topic_name, ns), 'publishes')] = pub
    for sub in node.subscriptions:
        if sub.topic_name not in STANDARD_TOPICS:
            live[(relative(sub.topic_name, ns), 'subscribes')] = sub
    listed = {(t['name'], t['direction']): t for t in doc['topics']}
    assert set(live) == set(listed), 'topics differ between code and interfaces.json'
    for key, endpoint in live.items():
        entry = listed[key]
        assert type_name(endpoint.msg_type) == entry['type'], key
        qos = endpoint.qos_profile
        assert qos.depth == entry['qos']['depth'], key
        assert qos.reliability == {'reliable': ReliabilityPolicy.RELIABLE,
                                   'best_effort': ReliabilityPolicy.BEST_EFFORT}[
            entry['qos']['reliability']], key
        assert qos.durability == {'volatile': DurabilityPolicy.VOLATILE,
                                  'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}[
            entry['qos']['durability']], key

    services = {}
    for srv in node.services:
        full = node.resolve_service_name(srv.srv_name)
        short = full[len(private):] if full.startswith(private) else None
        if short in STANDARD_SERVICES:
            continue
        assert short is not None, f'{full} is not private'
        services['~/' + short] = srv
    listed_services = {s['name']: s for s in doc['services']}
    assert set(services) == set(listed_services)
    for name, srv in services.items():
        assert type_name(srv.srv_type) == listed_services[name]['type']

    declared = {n: node.describe_parameter(n) for n in node._parameters
                if n not in STANDARD_PARAMETERS}
    listed_params = {p['name']: p for p in doc['parameters']}
    assert set(declared) == set(listed_params), 'parameters differ'
    for name, descriptor in declared.items():
        entry = listed_params[name]
        assert TYPES[descriptor.type] == entry['type'], name
        assert descriptor.read_only == entry['read_only'], name
        assert entry['description'] in descriptor.description, name
        if entry['unit']:
            assert f'[{entry["unit"]}]' in descriptor.description, name
        value = node.get_parameter(name).value if entry['default'] is not None else None
        if entry['default'] is None:
            assert node.get_parameter_or(name).value is None, name
        elif isinstance(entry['default'], list):
            assert list(value) == entry['default'], name
        else:
            assert value == entry['default'], name
        ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
        if 'range' in entry:
            assert len(ranges) == 1, name
            assert (ranges[0].from_value, ranges[0].to_value) == (
                entry['range']['min'], entry['range']['max']), name
        else:
            assert not ranges, name
        if 'choices' in entry:
            assert all(c in descriptor.additional_constraints for c in entry['choices'])


def test_param_table_matches_description():
    for node, specs in (('trailer_planner', params.PLANNER_PARAMETERS),
                        ('trailer_simulator', params.SIMULATOR_PARAMETERS)):
        listed = [p['name'] for p in described(node)['parameters']]
        assert listed == [s.name for s in specs]


def readme() -> str:
    path = ROOT / 'README.md'
    if not path.is_file():
        pytest.skip('README.md not written yet')
    return path.read_text(encoding='utf-8')


def test_everything_described_is_in_the_readme():
    text = readme()
    missing = []
    for node in schemas.interfaces()['nodes']:
        for item in node['topics'] + node['services'] + node['parameters']:
            if f'`{item["name"]}`' not in text:
                missing.append(f'{node["name"]}: {item["name"]}')
    assert not missing, 'in msg_schemas/ but not in README.md (as `name`): ' + ', '.join(
        missing)


def test_every_interface_row_of_the_readme_is_described():
    text = readme()
    names = set()
    for node in schemas.interfaces()['nodes']:
        for item in node['topics'] + node['services'] + node['parameters']:
            names.add(item['name'])
    unknown = []
    ros_type = re.compile(r'\b\w+/(msg|srv)/\w+\b')
    param_type = re.compile(r'^\s*`?(integer|int|double|float|string|bool|boolean|'
                            r'double_array|double\[\]|float\[\])`?\s*$')
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if not line.lstrip().startswith('|') or len(cells) < 2:
            continue
        first = re.match(r'^`([^`]+)`$', cells[0])
        if first is None:
            continue
        if ros_type.search(cells[1]) or param_type.match(cells[1]):
            if first.group(1) not in names:
                unknown.append(first.group(1))
    assert not unknown, 'README.md rows not in msg_schemas/: ' + ', '.join(unknown)


def test_trigger_messages_are_declared_json():
    for node in schemas.interfaces()['nodes']:
        for service in node['services']:
            assert service['type'] == 'std_srvs/srv/Trigger'
            assert service['response']['message']['format'] == 'json'
    json.dumps(schemas.interfaces())


def test_params_yaml_names_every_parameter():
    yaml = pytest.importorskip('yaml')
    document = yaml.safe_load((ROOT / 'config' / 'params.yaml').read_text())
    for node in schemas.interfaces()['nodes']:
        values = document[f'/**/{node["name"]}']['ros__parameters']
        listed = {p['name']: p for p in node['parameters']}
        assert set(values) - {'use_sim_time'} == set(listed), node['name']
        for name, value in values.items():
            if name in listed and listed[name]['type'] == 'double':
                assert isinstance(value, float), f'{name}: write {value} as a float'


def test_ros_doc_tables_are_the_rendered_ones():
    """docs/ros.md carries the same generated interface tables as the README."""
    import importlib.util
    spec = importlib.util.spec_from_file_location('render_interfaces',
                                                  ROOT / 'scripts' / 'render_interfaces.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = (ROOT / 'docs' / 'ros.md').read_text(encoding='utf-8')
    assert module.readme_block(text) == module.rendered_block(), \
        'run python scripts/render_interfaces.py --write'
