"""Structured records of what failed during a search, and the reasons made from them.

A strategy of the planner that fails raises an :class:`.errors.UnreachableError`, as a
rule a :class:`SearchFailure`, which carries a :class:`Failure`: its ``kind`` (a fixed
name per way of failing), the chart it concerns, its text, the non-numeric facts that
shape that text (``params``) and the failures it was caused by. The record is what the
search keeps; its text is what a user reads. A summary of many failures
(:func:`chain_failure`) groups them by :attr:`Failure.group`, i.e. by kind, facts and
causes, whatever their numbers and charts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Hashable

from .errors import UnreachableError

__all__ = ['Failure', 'SearchFailure', 'chain_failure', 'failure_of', 'short']


@dataclass(frozen=True)
class Failure:
    """One failed attempt of the search.

    Attributes
    ----------
    kind : str
        What failed, a fixed name per way of failing (e.g. ``'no-common-chart'``,
        ``'margin'``, ``'in-chart'``).
    detail : str
        The text of the failure without its ``where`` prefix.
    chart : Hashable or None
        The chart's pattern the failure concerns, if any.
    where : str
        Text put before ``detail`` (e.g. which chart failed); :attr:`text` is
        ``where + detail``, and a summary of many failures quotes ``detail`` only.
    params : tuple
        The facts other than numbers and charts that shape the text (e.g. which
        share of the budget ran out).
    causes : tuple of Failure
        The failures this one reports (e.g. why one segment failed, before via points).
    """

    kind: str
    detail: str
    chart: Hashable | None = None
    where: str = ''
    params: tuple[Hashable, ...] = ()
    causes: tuple['Failure', ...] = ()

    @property
    def text(self) -> str:
        """The failure's full text."""
        return self.where + self.detail

    @property
    def group(self) -> tuple[Any, ...]:
        """Key of failures that differ only in numbers and charts."""
        return (self.kind, self.params, tuple(cause.group for cause in self.causes))


class SearchFailure(UnreachableError):
    """An :class:`.errors.UnreachableError` that carries its :class:`Failure` record."""

    def __init__(self, failure: Failure) -> None:
        super().__init__(failure.text)
        self.failure = failure

    def __reduce__(self) -> tuple:
        """Pickle with the record (errors travel from the planning process)."""
        return (type(self), (self.failure,))


def failure_of(error: BaseException) -> Failure:
    """Return the record of an error.

    Parameters
    ----------
    error : BaseException
        An error of the search.

    Returns
    -------
    Failure
        The error's own record (:class:`SearchFailure`, :class:`.budget.WorkExhausted`),
        else a record of kind ``type(error).__name__`` and detail ``str(error)``: errors
        raised outside the search (an overflowing path, a point outside a chart) are
        grouped by their class.
    """
    record = getattr(error, 'failure', None)
    if isinstance(record, Failure):
        return record
    return Failure(type(error).__name__, str(error))


def short(text: str, limit: int = 300) -> str:
    """Cut a text to ``limit`` characters (an ellipsis marks the cut)."""
    return text if len(text) <= limit else text[:limit - 1] + '…'


#: How :func:`chain_failure` starts.
_CHAIN_HEAD = 'goal not reached within the chain limit (the most spans of a chain)'


def chain_failure(failures: list[Failure]) -> Failure:
    """Return the failure of a chain search from the failures of its spans.

    Parameters
    ----------
    failures : list of Failure
        The failed spans, in order (at least one).

    Returns
    -------
    Failure
        Kind ``'chain'``. One failed span: the chain limit, then its text. Several: their
        number, the first one's text (why a chain was needed), and the three most
        frequent groups of failures (:attr:`Failure.group`), each as 'k x <its first
        failure's detail>', cut to 300 characters each.

    Raises
    ------
    ValueError
        No failure given.
    """
    if not failures:
        raise ValueError('chain_failure needs at least one failure')
    if len(failures) == 1:
        return Failure('chain', f'{_CHAIN_HEAD}: {failures[0].text}', causes=(failures[0],))
    groups: dict[tuple[Any, ...], list[Failure]] = {}
    for failure in failures:
        groups.setdefault(failure.group, []).append(failure)
    ranked = sorted(groups.values(), key=len, reverse=True)[:3]
    parts = '; '.join(f'{len(group)} x {short(group[0].detail)}' for group in ranked)
    return Failure('chain', f'{_CHAIN_HEAD}; {len(failures)} spans failed, the first '
                   f'because {short(failures[0].text)}; most often: {parts}',
                   causes=tuple(failures))
