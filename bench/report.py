"""The report a benchmark writes into its result file, rendered into docs/benchmarks.md.

Every ``bench/results/<name>.json`` carries, besides its data, a top-level key
``"report"``::

    {"title": str, "command": str, "description": str, "machine": str, "date": str,
     "tables": [{"caption": str, "columns": [str, ...], "rows": [[cell, ...], ...]}],
     "notes": [str, ...]}

``command`` reproduces the run, ``description`` says in one paragraph what it runs and
measures, ``date`` is the ISO time (UTC) at which the run ended. ``scripts/render_benchmarks.py``
turns these reports into docs/benchmarks.md, so the published tables are the ones the
benchmarks wrote. The benchmarks build their tables once, as rows, and both print them
as markdown and store them here.
"""

from __future__ import annotations

from datetime import datetime, timezone
import json
import os
from pathlib import Path
import platform
import re
import sys
from typing import Any, Iterable, Sequence

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / 'bench' / 'results'

#: A paragraph right above a markdown table is its caption up to this length (characters).
CAPTION_LENGTH = 200

#: Keys of a report and the type of each.
REPORT_KEYS = {'title': str, 'command': str, 'description': str, 'machine': str,
               'date': str, 'tables': list, 'notes': list}


def _cpuinfo(key: str) -> str | None:
    """Return the value of the first line of /proc/cpuinfo named ``key``, or None."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as handle:
            for line in handle:
                name, _, value = line.partition(':')
                if name.strip().lower() == key:
                    return value.strip()
    except OSError:
        pass
    return None


def cpu_model(default: str = 'unknown') -> str:
    """Return the CPU model named in /proc/cpuinfo, or ``default`` where it names none."""
    return _cpuinfo('model name') or default


def _has_avx512() -> bool:
    """Return whether the CPU has AVX-512 (numpy then dispatches to its AVX-512 loops)."""
    return 'avx512f' in (_cpuinfo('flags') or '').split()


def machine(load: bool = True) -> str:
    """Describe this machine in one line: architecture, CPU, cores, Python, numpy, scipy.

    Parameters
    ----------
    load : bool
        Append the one-minute load average at the time of the call (the benchmarks call
        this when they start, so it is the load they started under).
    """
    parts = [platform.machine(), cpu_model('unknown CPU'), f'{os.cpu_count()} cores',
             f'Python {platform.python_version()}']
    # The libraries and the SIMD level decide the rounding, and so the plans' last bits
    # (docs/algorithm.md §6): they are named with the machine.
    for name in ('numpy', 'scipy'):
        module = sys.modules.get(name)
        if module is not None:
            parts.append(f'{name} {module.__version__}')
    parts.append('AVX-512' if _has_avx512() else 'no AVX-512')
    if load:
        try:
            parts.append(f'load average {os.getloadavg()[0]:.1f} at the start')
        except OSError:
            pass
    return ', '.join(parts)


def command(script: str, argv: Sequence[str] | None = None) -> str:
    """Return the command line that reproduces this run, e.g. ``python bench/x.py --cases 12``.

    Parameters
    ----------
    script : str
        The benchmark's path relative to the repository root.
    argv : sequence of str, optional
        Its arguments (default ``sys.argv[1:]``).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    return ' '.join(['python', script] + args)


def description(docstring: str | None) -> str:
    """Return a module docstring's paragraphs after the first line as one paragraph.

    The first line of a benchmark's docstring is its title; the rest says what it runs
    and measures. Markup of reStructuredText literals (double back-quotes) becomes
    Markdown's single back-quotes.
    """
    lines = (docstring or '').strip().splitlines()[1:]
    text = ' '.join(line.strip() for line in lines if line.strip())
    text = re.sub(r':\w+:`\.?([^`]+)`', r'`\1`', text.replace('``', '`').replace('::', ':'))
    return re.sub(r'(^|\s)\* ', r'\1', text)


def table(caption: str, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> dict:
    """Return one table of a report; cells become strings.

    Raises
    ------
    ValueError
        If a row's length differs from the number of columns.
    """
    columns = [str(c) for c in columns]
    body = [[str(cell) for cell in row] for row in rows]
    for row in body:
        if len(row) != len(columns):
            raise ValueError(f'table {caption!r}: row {row} has {len(row)} cells, '
                             f'{len(columns)} columns')
    return {'caption': caption, 'columns': columns, 'rows': body}


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip('|').split('|')]


def tables_from_markdown(text: str) -> tuple[list[dict], list[str]]:
    """Split markdown into its pipe tables and the other paragraphs.

    A table's caption is the heading or paragraph right above it (which is then not a
    note); every other paragraph, heading marks removed, is a note.

    Returns
    -------
    tables : list of dict
        As :func:`table` returns.
    notes : list of str
        The remaining paragraphs, in order.
    """
    blocks: list[list[str]] = []
    current: list[str] = []
    for line in text.splitlines():
        is_table = line.lstrip().startswith('|')
        if not line.strip() or (current and is_table != current[0].lstrip().startswith('|')):
            if current:
                blocks.append(current)
            current = [line] if line.strip() else []
        else:
            current.append(line)
    if current:
        blocks.append(current)
    tables: list[dict] = []
    notes: list[str] = []
    last_was_note = False
    for block in blocks:
        if block[0].lstrip().startswith('|') and len(block) >= 2:
            caption = ''
            if last_was_note and len(notes[-1]) <= CAPTION_LENGTH:
                caption = notes.pop()
            rows = [_cells(line) for line in block[2:]]
            tables.append(table(caption, _cells(block[0]), rows))
            last_was_note = False
        else:
            notes.append(re.sub(r'^#+\s*', '', ' '.join(line.strip() for line in block)))
            last_was_note = True
    return tables, notes


def markdown(tables: Iterable[dict]) -> str:
    """Render tables in Markdown: caption, header, rule and rows, a blank line between."""
    parts = []
    for entry in tables:
        lines = [entry['caption'], ''] if entry['caption'] else []
        lines.append('| ' + ' | '.join(entry['columns']) + ' |')
        lines.append('|' + '---|' * len(entry['columns']))
        lines += ['| ' + ' | '.join(row) + ' |' for row in entry['rows']]
        parts.append('\n'.join(lines))
    return '\n\n'.join(parts) + '\n'


def make_report(title: str, command_line: str, about: str, tables: Sequence[dict],
                notes: Sequence[str] = (), machine_line: str | None = None,
                date: str | None = None) -> dict:
    """Assemble and check a report (see the module docstring); the date defaults to now (UTC)."""
    report = {'title': title, 'command': command_line, 'description': about,
              'machine': machine_line if machine_line is not None else machine(),
              'date': date or datetime.now(timezone.utc).isoformat(timespec='seconds'),
              'tables': list(tables), 'notes': list(notes)}
    validate(report)
    return report


def validate(report: Any, where: str = 'report') -> None:
    """Check a report's keys, types and table shapes.

    Raises
    ------
    ValueError
        Naming ``where`` and what is wrong.
    """
    if not isinstance(report, dict):
        raise ValueError(f'{where}: not an object')
    for key, kind in REPORT_KEYS.items():
        if not isinstance(report.get(key), kind):
            raise ValueError(f'{where}: "{key}" missing or not a {kind.__name__}')
    for entry in report['tables']:
        if not isinstance(entry, dict) or not isinstance(entry.get('columns'), list) \
                or not isinstance(entry.get('rows'), list) \
                or not isinstance(entry.get('caption'), str):
            raise ValueError(f'{where}: a table needs caption, columns and rows')
        for row in entry['rows']:
            if not isinstance(row, list) or len(row) != len(entry['columns']):
                raise ValueError(f'{where}: table {entry["caption"]!r} has a row of '
                                 f'the wrong length')
    if not all(isinstance(note, str) for note in report['notes']):
        raise ValueError(f'{where}: notes must be strings')


def write_result(path: str | os.PathLike, data: dict, report: dict) -> Path:
    """Write ``data`` with its ``report`` as one JSON document (``data``'s keys first).

    Non-finite floats in ``data`` are written as Python's json module writes them
    (``Infinity``, ``NaN``), which its reader, and so the renderer, accepts.
    """
    validate(report)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    document = dict(data)
    document['report'] = report
    target.write_text(json.dumps(document, indent=1) + '\n', encoding='utf-8')
    return target
