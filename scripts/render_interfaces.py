"""Render the interface tables of README.md and docs/ros.md from msg_schemas/interfaces.json.

Usage: ``python scripts/render_interfaces.py`` prints the tables; ``--write`` replaces
the block between the markers ``<!-- interfaces:begin -->`` and
``<!-- interfaces:end -->`` in each of :data:`DOCUMENTS`. test/test_readme.py and
test/test_schemas.py fail when a block differs from what this script renders, so code,
msg_schemas/ and the documents cannot drift.
"""

from __future__ import annotations

import json
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parent.parent
BEGIN = '<!-- interfaces:begin -->'
#: The documents holding the generated block.
DOCUMENTS = ('README.md', 'docs/ros.md')
END = '<!-- interfaces:end -->'


def _cell(text: object) -> str:
    return str(text).replace('|', '\\|').replace('\n', ' ')


def render(document: dict) -> str:
    """Render markdown tables of every node's topics, services and parameters."""
    lines: list[str] = []
    for node in document['nodes']:
        lines.append(f"#### `{node['name']}` (`ros2 run trailer_planner_ros "
                     f"{node['executable']}`)")
        lines.append('')
        lines.append('| topic | type | direction | use |')
        lines.append('|---|---|---|---|')
        for topic in node.get('topics', []):
            lines.append(f"| `{topic['name']}` | `{topic['type']}` | {topic['direction']} | "
                         f"{_cell(topic['description'])} |")
        lines.append('')
        if node.get('services'):
            lines.append('| service | type | use |')
            lines.append('|---|---|---|')
            for service in node['services']:
                lines.append(f"| `{service['name']}` | `{service['type']}` | "
                             f"{_cell(service['description'])} |")
            lines.append('')
        lines.append('| parameter | type | default | unit | range | description |')
        lines.append('|---|---|---|---|---|---|')
        for param in node.get('parameters', []):
            if 'range' in param:
                span = f"{param['range']['min']} … {param['range']['max']}"
            elif 'choices' in param:
                span = ', '.join(param['choices'])
            else:
                span = ''
            default = 'unset' if param.get('default') is None else f"`{param['default']}`"
            extra = ' (read-only)' if param.get('read_only') and \
                'read-only' not in param['description'] else ''
            lines.append(f"| `{param['name']}` | {param['type']} | {default} | "
                         f"{param.get('unit') or ''} | {span} | "
                         f"{_cell(param['description'])}{extra} |")
        lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def rendered_block() -> str:
    """Return the README block (markers included) for the current msg_schemas/."""
    document = json.loads((ROOT / 'msg_schemas' / 'interfaces.json').read_text())
    return f'{BEGIN}\n{render(document)}{END}'


def readme_block(text: str) -> str:
    """Return the block currently in a README text (markers included), or ''."""
    if BEGIN not in text or END not in text:
        return ''
    start = text.index(BEGIN)
    return text[start:text.index(END) + len(END)]


def main(argv: list[str]) -> int:
    """Print or write the tables."""
    block = rendered_block()
    if '--write' in argv:
        for name in DOCUMENTS:
            path = ROOT / name
            text = path.read_text()
            old = readme_block(text)
            if not old:
                print(f'{name} has no interfaces markers', file=sys.stderr)
                return 1
            if old != block:
                path.write_text(text.replace(old, block))
    else:
        print(block)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
