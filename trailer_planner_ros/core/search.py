"""The context every strategy of the planner shares during one planning call.

A :class:`SearchContext` holds what a strategy needs besides its two configurations:
the mode, the hitch length (for efforts and peaks in physical units), the counted work
(:class:`.budget.SearchBudget`), the tuned constants (:class:`.settings.PlannerSettings`),
whether folds are allowed, and the record of what failed (:class:`.failures.Failure`),
from which the reasons of chains and routes are made.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .budget import SearchBudget
from .failures import Failure, failure_of
from .settings import SETTINGS, PlannerSettings

__all__ = ['SearchContext']


@dataclass(frozen=True)
class SearchContext:
    """What the strategies of one planning call share.

    Attributes
    ----------
    mode : {'gentle', 'minimal'}
        How a segment is planned (:func:`.one_chart.single_segment`).
    hitch_length : float
        L in m (> 0), for the efforts and peaks that rank candidates.
    budget : SearchBudget
        Counts of every search and the steps of its shares.
    settings : PlannerSettings
        The tuned constants.
    allow_fold : bool
        Whether a path may carry a hitch angle through ±π.
    failures : list of Failure
        The record of what failed, in order (shared by the contexts made from this one
        with :meth:`in_mode`; :meth:`fresh` starts a new record).
    """

    mode: str
    hitch_length: float
    budget: SearchBudget
    settings: PlannerSettings = SETTINGS
    allow_fold: bool = True
    failures: list[Failure] = field(default_factory=list, compare=False, repr=False)

    def in_mode(self, mode: str) -> 'SearchContext':
        """Return this context in another mode, with the same record of failures."""
        return self if mode == self.mode else replace(self, mode=mode)

    def fresh(self) -> 'SearchContext':
        """Return this context with an empty record of failures."""
        return replace(self, failures=[])

    def failed(self, what: Failure | BaseException) -> Failure:
        """Record a failure (a record, or an error's record) and return it."""
        failure = what if isinstance(what, Failure) else failure_of(what)
        self.failures.append(failure)
        return failure

    @property
    def last_failure(self) -> Failure:
        """The failure recorded last."""
        return self.failures[-1]
