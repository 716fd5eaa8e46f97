"""Render docs/benchmarks.md from the benchmark results in bench/results/.

Usage: ``python scripts/render_benchmarks.py`` prints the page, ``--write`` writes
docs/benchmarks.md, ``--check`` exits with status 1 when docs/benchmarks.md differs from
what it renders (test/test_docs.py runs the same comparison).

Every ``bench/results/<name>.json`` becomes one section ``## <name>`` (so that other
pages link to ``docs/benchmarks.md#<name>``), in the order of the names:

* with a top-level ``"report"`` (the convention of ``bench/report.py``): its title,
  description, command, machine, date, tables and notes;
* without one: its scalar values, flattened to dotted keys (at most
  :data:`FALLBACK_ROWS` of them);
* a ``<name>.md`` without a ``<name>.json`` that has a report is included verbatim, its
  headings moved below the section's.

The output depends on the result files only (no time stamps of its own), so the check
fails exactly when a result changed and the page was not rendered again.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import re
import sys
from typing import Any, Iterator

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / 'bench' / 'results'
PAGE = ROOT / 'docs' / 'benchmarks.md'

sys.path.insert(0, str(ROOT / 'bench'))
from report import validate  # noqa: E402  (bench/report.py: the report's convention)

#: Largest number of flattened values shown for a result without a report.
FALLBACK_ROWS = 60

HEADER = """# Benchmarks

Every benchmark of `bench/` writes its latest result to `bench/results/`; this page is
generated from those files by `python scripts/render_benchmarks.py --write` (do not edit
it by hand: `test/test_docs.py` fails when it differs from the results). Each section
says what the benchmark runs and measures, the command that reproduces it, the machine
and the date of the run, and its tables. No test asserts a timing: the targets named in
the tables are measured here. Times are of a shared 2-core machine unless the machine
line says otherwise; compare them as ratios within one run.
"""


def _cell(value: Any) -> str:
    return str(value).replace('|', '\\|').replace('\n', ' ')


def render_table(entry: dict) -> list[str]:
    """Return the markdown lines of one report table (caption in bold, then the table)."""
    lines = [f"**{entry['caption']}**", ''] if entry['caption'] else []
    lines.append('| ' + ' | '.join(_cell(c) for c in entry['columns']) + ' |')
    lines.append('|' + '---|' * len(entry['columns']))
    lines += ['| ' + ' | '.join(_cell(c) for c in row) + ' |' for row in entry['rows']]
    return lines + ['']


def render_report(name: str, report: dict) -> list[str]:
    """Return the section of a result that carries a report."""
    lines = [f'## {name}', '', f"**{report['title']}**", '', report['description'], '',
             f"- command: `{report['command']}`",
             f"- machine: {report['machine']}",
             f"- date: {report['date']}",
             f'- result: `bench/results/{name}.json`', '']
    for entry in report['tables']:
        lines += render_table(entry)
    if report['notes']:
        lines += [f'- {note}' for note in report['notes']] + ['']
    return lines


def flatten(value: Any, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """Yield (dotted key, scalar) for every scalar leaf of a JSON value, in order."""
    if isinstance(value, dict):
        for key in value:
            yield from flatten(value[key], f'{prefix}.{key}' if prefix else str(key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from flatten(item, f'{prefix}[{index}]')
    else:
        yield prefix, value


def _number(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def render_plain(name: str, document: Any) -> list[str]:
    """Return the section of a result without a report: its flattened scalar values."""
    items = list(flatten(document))
    lines = [f'## {name}', '',
             f'`bench/results/{name}.json` carries no report; its values:', '',
             '| key | value |', '|---|---|']
    lines += [f'| `{_cell(key)}` | {_cell(_number(value))} |'
              for key, value in items[:FALLBACK_ROWS]]
    if len(items) > FALLBACK_ROWS:
        lines += ['', f'({len(items) - FALLBACK_ROWS} more values in the file.)']
    return lines + ['']


def render_markdown(name: str, text: str) -> list[str]:
    """Return the section of a markdown result, included verbatim below ``## <name>``."""
    lines = [f'## {name}', '', f'`bench/results/{name}.md`, verbatim:', '']
    for line in text.rstrip('\n').splitlines():
        lines.append(re.sub(r'^(#+)(\s)', r'###\1\2', line) if line.startswith('#') else line)
    return lines + ['']


def render(results: Path = RESULTS) -> str:
    """Return the page rendered from every result in ``results``.

    Raises
    ------
    ValueError
        If a result's JSON is malformed or its report breaks the convention.
    """
    sections: dict[str, list[str]] = {}
    reported = set()
    for path in sorted(results.glob('*.json')):
        try:
            document = json.loads(path.read_text(encoding='utf-8'))
        except json.JSONDecodeError as error:
            raise ValueError(f'{path.name}: {error}') from None
        if isinstance(document, dict) and 'report' in document:
            validate(document['report'], path.name)
            sections[path.stem] = render_report(path.stem, document['report'])
            reported.add(path.stem)
        else:
            sections[path.stem] = render_plain(path.stem, document)
    for path in sorted(results.glob('*.md')):
        if path.stem not in reported:
            key = path.stem if path.stem not in sections else path.stem + '.md'
            sections[key] = render_markdown(key, path.read_text(encoding='utf-8'))
    names = sorted(sections)
    lines = [HEADER, '## Contents', '']
    for name in names:
        lines.append(f'- [{name}](#{_anchor(name)})')
    lines.append('')
    for name in names:
        lines += sections[name]
    return '\n'.join(lines).rstrip('\n') + '\n'


def _anchor(name: str) -> str:
    """Return the anchor GitHub gives the heading ``## <name>``."""
    return re.sub(r'[^\w\- ]', '', name.lower()).replace(' ', '-')


def main(argv: list[str] | None = None) -> int:
    """Print, write or check docs/benchmarks.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--write', action='store_true', help='write docs/benchmarks.md')
    group.add_argument('--check', action='store_true',
                       help='exit 1 when docs/benchmarks.md differs from the results')
    args = parser.parse_args(argv)
    page = render()
    if args.write:
        PAGE.write_text(page, encoding='utf-8')
        return 0
    if args.check:
        current = PAGE.read_text(encoding='utf-8') if PAGE.exists() else ''
        if current != page:
            print('docs/benchmarks.md differs from bench/results/; run '
                  'python scripts/render_benchmarks.py --write', file=sys.stderr)
            return 1
        return 0
    sys.stdout.write(page)
    return 0


if __name__ == '__main__':
    sys.exit(main())
