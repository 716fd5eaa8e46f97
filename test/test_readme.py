"""The README's interface tables, msg_schemas/ and the nodes cannot drift apart."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_renderer():
    spec = importlib.util.spec_from_file_location(
        'render_interfaces', ROOT / 'scripts' / 'render_interfaces.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_interface_tables_match_msg_schemas():
    renderer = load_renderer()
    readme = (ROOT / 'README.md').read_text()
    current = renderer.readme_block(readme)
    assert current, 'README.md lost its interfaces markers'
    assert current == renderer.rendered_block(), (
        'README interface tables differ from msg_schemas/interfaces.json; run '
        'python scripts/render_interfaces.py --write')


def test_every_schema_entry_is_in_the_readme_and_back():
    document = json.loads((ROOT / 'msg_schemas' / 'interfaces.json').read_text())
    block = load_renderer().readme_block((ROOT / 'README.md').read_text())
    names = set()
    for node in document['nodes']:
        for kind in ('topics', 'services', 'parameters'):
            for entry in node.get(kind, []):
                names.add(entry['name'])
                assert f"`{entry['name']}`" in block
    rows = [line.split('|')[1].strip().strip('`') for line in block.splitlines()
            if line.startswith('| `')]
    assert set(rows) == names


def test_rviz_config_shows_topics_the_planner_publishes():
    yaml = __import__('yaml')
    config = yaml.safe_load((ROOT / 'rviz' / 'trailer_planner.rviz').read_text())
    document = json.loads((ROOT / 'msg_schemas' / 'interfaces.json').read_text())
    # Relative names, as RViz resolves them in its own namespace (the nodes' one).
    published = {t['name'].replace('~', node['name']): t['type']
                 for node in document['nodes'] for t in node['topics']
                 if t['direction'] == 'publishes'}
    displays = config['Visualization Manager']['Displays']
    shown = {d['Topic']['Value']: d['Class'] for d in displays if 'Topic' in d}
    assert shown == {'markers': 'rviz_default_plugins/MarkerArray',
                     'planned_path': 'rviz_default_plugins/Path',
                     'trailer_simulator/markers': 'rviz_default_plugins/MarkerArray',
                     'odom': 'rviz_default_plugins/Odometry'}
    for topic, display in shown.items():
        assert published[topic].split('/')[-1] == display.split('/')[-1], topic
    assert config['Visualization Manager']['Global Options']['Fixed Frame'] == 'odom'
