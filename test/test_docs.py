"""The documentation stays short, generated where it quotes results, and free of diaries.

* README.md has at most :data:`README_LINES` lines, reaches a ROS maneuver (``ros2
  service call``) before line :data:`ROS_BY_LINE`, and links every headline figure to
  docs/benchmarks.md.
* docs/benchmarks.md is what ``scripts/render_benchmarks.py`` renders from
  bench/results/, and every report in a result is well formed.
* The package's comments and strings say what the code does, not its history: none of
  :data:`DIARY` occurs in them (benchmark anecdotes, pair numbers, issue numbers).
"""

from __future__ import annotations

import importlib.util
import io
import json
from pathlib import Path
import re
import shlex
import tokenize

import pytest

ROOT = Path(__file__).resolve().parent.parent
README_LINES = 250
ROS_BY_LINE = 120

#: Phrases of a lab notebook: when something happened, which benchmark pair or issue it
#: was, what a number went from and to. Each is a regular expression (case-insensitive)
#: matched in comments and string literals of trailer_planner_ros/**/*.py.
DIARY = (
    r'\blast round\b', r'\bthis round\b', r'\bround before\b', r'\brounds? ago\b',
    r'\bthis session\b', r'\blast session\b', r'\bin a fast spell\b',
    r'\bissues? #?\d+', r"\bthe issue'?s?\b",
    r'\bpairs? \d+\b', r'\bbenchmark pairs\b', r'\b\d+ benchmark\b',
    r'\b\d+ of (?:the )?\d+ (?:cases|pairs|plans|samples|runs)\b',
    r'\bon \d+ (?:cases|pairs|plans|samples)\b',
    r'\bwas \d', r'\(was\b', r'\bused to be\b',
    r'\bone-off\b', r'\btried this\b', r'\bdid not help\b',
    r'\d ?(?:->|→) ?\d',
    r'\bmeasured[:,]? (?:\d|about|up to)',
)
_DIARY = re.compile('|'.join(DIARY), re.IGNORECASE)

#: Sources whose cleaning their owner has still to commit: each is reported as an
#: expected failure while it has diary phrases and checked like any other once it is
#: clean (its entry then goes, so that the check keeps it clean).
PENDING_CLEANUP: frozenset = frozenset()

SOURCES = sorted(str(path.relative_to(ROOT))
                 for path in (ROOT / 'trailer_planner_ros').rglob('*.py'))


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def diary_phrases(text: str) -> list[tuple[int, str]]:
    """Return (line, phrase) for every diary phrase in the comments and strings of ``text``."""
    hits = []
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type not in (tokenize.COMMENT, tokenize.STRING):
            continue
        for offset, line in enumerate(token.string.splitlines()):
            hits += [(token.start[0] + offset, match.group(0))
                     for match in _DIARY.finditer(line)]
    return hits


def test_readme_is_short_and_reaches_ros_early() -> None:
    lines = (ROOT / 'README.md').read_text(encoding='utf-8').splitlines()
    assert len(lines) <= README_LINES, f'README.md has {len(lines)} lines'
    calls = [k + 1 for k, line in enumerate(lines) if 'ros2 service call' in line]
    assert calls and calls[0] < ROS_BY_LINE, 'the first ros2 service call comes too late'


def test_readme_headline_figures_link_to_their_benchmarks() -> None:
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    section = text.split('## Headline figures', 1)[1].split('\n## ', 1)[0]
    rows = [line for line in section.splitlines() if line.startswith('| ')][1:]
    assert rows, 'no headline figures table'
    page = (ROOT / 'docs' / 'benchmarks.md').read_text(encoding='utf-8')
    for row in rows:
        anchors = re.findall(r'\(docs/benchmarks\.md#([\w-]+)\)', row)
        assert anchors, f'a figure without a link to docs/benchmarks.md: {row}'
        for anchor in anchors:
            assert f'\n## {anchor}\n' in page, f'docs/benchmarks.md has no section {anchor}'


@pytest.mark.timeout(120)
def test_readme_python_example_runs_and_reaches_the_goal(capsys) -> None:
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    section = text.split('## Python API', 1)[1]
    code = section.split('```python\n', 1)[1].split('```', 1)[0]
    assert len(code.splitlines()) <= 10
    exec(compile(code, 'README.md', 'exec'), {})  # noqa: S102  (the README's own example)
    final = capsys.readouterr().out.split(']', 1)[1]
    values = [float(v) for v in final.replace('[', ' ').replace(']', ' ').split()]
    assert len(values) == 5
    assert max(abs(a - b) for a, b in zip(values, [0.0, 1.0, 0.0, 0.7853981633974483,
                                                   2.356194490192345])) < 1e-6


@pytest.mark.timeout(180)
def test_readme_command_lines_run(tmp_path: Path, monkeypatch, capsys) -> None:
    pytest.importorskip('matplotlib')
    from trailer_planner_ros import cli
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    section = text.split('## Command line', 1)[1]
    block = section.split('```bash\n', 1)[1].split('```', 1)[0]
    commands = [shlex.split(line) for line in block.replace('\\\n', ' ').splitlines()
                if line.strip() and not line.lstrip().startswith('#')]
    assert commands and all(words[0] == 'trailer-plan' for words in commands)
    monkeypatch.chdir(tmp_path)
    for words in commands:
        assert cli.main(words[1:]) == 0, words
    assert (tmp_path / 'figure2.png').stat().st_size > 0
    assert 'closed-loop error' in capsys.readouterr().out


def test_benchmarks_page_is_rendered_from_the_results() -> None:
    renderer = _load('render_benchmarks', ROOT / 'scripts' / 'render_benchmarks.py')
    page = (ROOT / 'docs' / 'benchmarks.md').read_text(encoding='utf-8')
    assert page == renderer.render(), (
        'docs/benchmarks.md differs from bench/results/; run '
        'python scripts/render_benchmarks.py --write')


def test_every_report_of_a_result_is_well_formed() -> None:
    report = _load('report', ROOT / 'bench' / 'report.py')
    reports = 0
    for path in sorted((ROOT / 'bench' / 'results').glob('*.json')):
        document = json.loads(path.read_text(encoding='utf-8'))
        if isinstance(document, dict) and 'report' in document:
            report.validate(document['report'], path.name)
            reports += 1
    assert reports, 'no result in bench/results carries a report'


def test_renderer_falls_back_for_results_without_a_report(tmp_path: Path) -> None:
    renderer = _load('render_benchmarks', ROOT / 'scripts' / 'render_benchmarks.py')
    (tmp_path / 'plain.json').write_text(json.dumps({'a': {'b': [1.5, 2]}, 'c': 'x'}))
    (tmp_path / 'notes.md').write_text('# Title\n\n| k | v |\n|---|---|\n| 1 | 2 |\n')
    page = renderer.render(tmp_path)
    assert '\n## plain\n' in page and '| `a.b[0]` | 1.5 |' in page
    assert '\n## notes\n' in page and '#### Title' in page and '| 1 | 2 |' in page
    (tmp_path / 'bad.json').write_text(json.dumps({'report': {'title': 'no fields'}}))
    with pytest.raises(ValueError, match='bad.json'):
        renderer.render(tmp_path)


def test_diary_phrases_are_recognised() -> None:
    flagged = ['# 157.5 -> 112.4 last round', '"""Gentle plans (issue 3)."""',
               '# it did on five-trailer pair 429', '# in 86 of 105 cases']
    clean = ['# the warp spreads the peaks out', '"""Plan a pair (p, q) in one chart."""',
             '# the gain is held to 1e5', 'x = "was"']
    assert all(diary_phrases(text) for text in flagged)
    assert not any(diary_phrases(text) for text in clean)


@pytest.mark.parametrize('source', SOURCES)
def test_sources_say_what_the_code_does_not_its_history(source: str) -> None:
    hits = diary_phrases((ROOT / source).read_text(encoding='utf-8'))
    if source in PENDING_CLEANUP and hits:
        pytest.xfail(f'{source} awaits its owner\'s cleaning: {hits[:3]}')
    assert not hits, f'{source}: diary phrases {hits}'


def test_pending_cleanup_names_existing_sources() -> None:
    assert PENDING_CLEANUP <= set(SOURCES)
