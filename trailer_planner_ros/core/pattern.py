"""Chart patterns: which formula of the paper's construction is used at each joint.

A chart of the n-trailer (paper §3) is fixed by two discrete choices made at its base
point p:

* the *branch* of the first angle coordinate: ``'tan'`` (x3 = tan θ0, x1 = ξ1,
  x2 = ξ2) when θ0^p ≠ ±π/2 mod 2π, ``'cot'`` (x3 = cot θ0, x1 = ξ2, x2 = ξ1)
  otherwise (NOTES.md item 1 fixes the order of x1, x2);
* for each joint i = 1..n, between body i − 1 and body i, the *regular* formula
  (ieee-regular-trailer-transformation) when θ_i^p − θ_{i−1}^p ≠ ±π/2 mod 2π, or the
  *singular* formula (ieee-singular-trailer-transformation) when it equals ±π/2.

The same tuple of joint kinds is the prolongation sequence of the matching
Kumpera–Ruiz normal form κ^{n+3} = σ_n ∘ … ∘ σ_1(κ³) (§1): a regular joint gives
R_0, a singular one gives S.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

from .errors import ConfigurationError, PatternError

__all__ = ['Pattern', 'SINGULAR_TOLERANCE', 'MAX_TRAILERS', 'MAX_MAGNITUDE',
           'validate_configuration', 'float_array', 'all_finite']

#: Default tolerance (rad) within which a hitch angle counts as exactly ±π/2 when a
#: pattern is read off a configuration.
SINGULAR_TOLERANCE = 1e-9

#: Largest number of trailers n the core accepts (patterns, configurations, KR
#: prolongation sequences). The chart formulas grow about threefold per trailer
#: (n = 8: about 1.4e5 expression nodes and 2 s to build per pattern; n = 10 would
#: take minutes and gigabytes), so larger n is rejected up front, not attempted.
MAX_TRAILERS = 8

#: Largest accepted |entry| of a configuration: positions in m, angles in rad. Far
#: beyond any physical use (float64 resolves 1e12 only to 1e-4), and small enough that
#: differences, squares and products of entries cannot overflow.
MAX_MAGNITUDE = 1e12

_BRANCHES = ('tan', 'cot')


@dataclass(frozen=True)
class Pattern:
    """Branch of θ0 and kind of each joint of a chart.

    Parameters
    ----------
    branch : {'tan', 'cot'}
        Branch of x3: tan θ0 or cot θ0.
    singular : tuple of bool, length n
        ``singular[i - 1]`` is True when joint i uses the singular formula.

    Raises
    ------
    PatternError
        An unknown branch, flags that are not a tuple of bools, or more than
        :data:`MAX_TRAILERS` joints.
    """

    branch: str
    singular: tuple[bool, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.branch, str) or self.branch not in _BRANCHES:
            raise PatternError(
                f"pattern branch must be 'tan' or 'cot', got {self.branch!r}")
        if not isinstance(self.singular, tuple):
            raise PatternError(
                f'pattern singular flags must be a tuple, got {type(self.singular).__name__}')
        if len(self.singular) > MAX_TRAILERS:
            raise PatternError(f'pattern has {len(self.singular)} joints; at most '
                               f'{MAX_TRAILERS} trailers are supported')
        for i, flag in enumerate(self.singular):
            if not isinstance(flag, (bool, np.bool_)):
                raise PatternError(
                    f'pattern joint {i + 1} flag must be a bool, got {flag!r}')
        object.__setattr__(self, 'singular', tuple(bool(f) for f in self.singular))

    @property
    def trailers(self) -> int:
        """Number of trailers n (the number of joints)."""
        return len(self.singular)

    @property
    def dimension(self) -> int:
        """Dimension n + 3 of the configuration and of the KR coordinates."""
        return len(self.singular) + 3

    @property
    def prolongations(self) -> str:
        """The KR prolongation sequence σ_1 … σ_n as a string of 'R' and 'S'."""
        return ''.join('S' if s else 'R' for s in self.singular)

    def __str__(self) -> str:
        return ','.join([self.branch] + ['S' if s else 'R' for s in self.singular])

    @classmethod
    def parse(cls, text: str, trailers: int | None = None) -> 'Pattern':
        """Parse ``'tan,R,S'`` (branch, then one letter per joint).

        Raises
        ------
        PatternError
            On text that is not a string, an unknown branch or joint letter, more
            than :data:`MAX_TRAILERS` joints, or a length different from ``trailers``
            when given.
        """
        if not isinstance(text, str):
            raise PatternError(f'pattern text must be a string such as "tan,R,S", got '
                               f'{text!r}')
        parts = [p.strip() for p in str(text).split(',')] if str(text).strip() else []
        if not parts:
            raise PatternError('pattern text is empty; expected e.g. "tan,R,S"')
        branch, letters = parts[0], parts[1:]
        if len(letters) > MAX_TRAILERS:
            raise PatternError(f'pattern text has {len(letters)} joints; at most '
                               f'{MAX_TRAILERS} trailers are supported')
        flags = []
        for i, letter in enumerate(letters):
            if letter not in ('R', 'S'):
                raise PatternError(
                    f"pattern joint {i + 1} must be 'R' or 'S', got {letter!r}")
            flags.append(letter == 'S')
        pattern = cls(branch, tuple(flags))
        if trailers is not None and pattern.trailers != trailers:
            raise PatternError(
                f'pattern {text!r} has {pattern.trailers} joints, expected {trailers}')
        return pattern

    @classmethod
    def at(cls, zeta: ArrayLike, tolerance: float = SINGULAR_TOLERANCE) -> 'Pattern':
        """Read the paper's pattern off a base point p.

        The tan branch unless θ0^p = ±π/2 mod 2π; a joint is singular exactly when
        θ_i^p − θ_{i−1}^p = ±π/2 mod 2π (within ``tolerance`` rad).

        Parameters
        ----------
        zeta : array_like, shape (n + 3,)
            Base point (ξ1, ξ2, θ0, …, θn).
        tolerance : float
            Angle tolerance in rad (finite, >= 0).

        Raises
        ------
        ConfigurationError
            A malformed ``zeta`` (see :func:`validate_configuration`) or tolerance.
        """
        z = validate_configuration(zeta)
        try:
            tolerance = float(tolerance)
        except (TypeError, ValueError):
            raise ConfigurationError(f'tolerance must be a number of rad, got '
                                     f'{tolerance!r}') from None
        if not (math.isfinite(tolerance) and tolerance >= 0.0):
            raise ConfigurationError(f'tolerance must be finite and >= 0 rad, got '
                                     f'{tolerance!r}')
        theta = z[2:]
        branch = 'cot' if _at_quarter_turn(theta[0], tolerance) else 'tan'
        flags = tuple(_at_quarter_turn(theta[i] - theta[i - 1], tolerance)
                      for i in range(1, theta.size))
        return cls(branch, flags)


def _at_quarter_turn(angle: float, tolerance: float) -> bool:
    """Return True when ``angle`` is ±π/2 mod 2π within ``tolerance``."""
    reduced = math.remainder(float(angle) - math.pi / 2, math.pi)
    return abs(reduced) <= tolerance


def float_array(values: object, name: str, error: type = ConfigurationError,
                copy: bool = False) -> np.ndarray:
    """Convert ``values`` to a float64 array, or raise ``error`` naming ``name``.

    Strings (also numeric ones), complex numbers, ragged nestings and objects that
    are not numbers are rejected; nothing else is checked (shape, finiteness).

    Parameters
    ----------
    values : array_like
    name : str
        Name used in error messages.
    error : type
        Exception class raised (a :class:`.errors.TrailerPlannerError` subclass).
    copy : bool
        Always return a fresh array.

    Raises
    ------
    ConfigurationError
        (or ``error``) When ``values`` are not real numbers.
    """
    if isinstance(values, np.ndarray) and values.dtype == np.float64:
        return values.copy() if copy else values
    try:
        raw = np.asarray(values)
        if raw.dtype.kind in 'USVMmc':
            raise TypeError(f'got an array of dtype {raw.dtype}')
        arr = np.array(raw, dtype=float) if copy else np.asarray(raw, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise error(f'{name} must be numbers (real, not text): {exc}') from None
    return arr


def all_finite(values: np.ndarray) -> bool:
    """Whether every entry of a float array is finite (fast for 0-d and small arrays)."""
    if values.size <= 16:       # the scalar paths: a Python loop beats a ufunc call
        return all(map(math.isfinite, values.ravel().tolist()))
    return bool(np.isfinite(values).all())


def validate_configuration(zeta: ArrayLike, trailers: int | None = None,
                           name: str = 'configuration') -> np.ndarray:
    """Check and convert one configuration ζ = (ξ1, ξ2, θ0, …, θn).

    Parameters
    ----------
    zeta : array_like, shape (n + 3,)
        Positions in m, angles in rad.
    trailers : int, optional
        Expected n (0 <= n <= :data:`MAX_TRAILERS`); the length must then be n + 3.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (n + 3,), float64

    Raises
    ------
    ConfigurationError
        Not numbers, not one-dimensional, shorter than 3, longer than
        :data:`MAX_TRAILERS` + 3, of the wrong length, not finite, or an entry larger
        than :data:`MAX_MAGNITUDE` in absolute value; ``trailers`` not an integer in
        0..:data:`MAX_TRAILERS`.
    """
    z = float_array(zeta, name)
    if z.ndim != 1:
        raise ConfigurationError(f'{name} must be one-dimensional, got shape {z.shape}')
    if trailers is not None:
        if isinstance(trailers, bool) or not isinstance(trailers, (int, np.integer)):
            raise ConfigurationError(f'number of trailers must be an integer, got '
                                     f'{trailers!r}')
        if trailers < 0:
            raise ConfigurationError(f'number of trailers must be >= 0, got {trailers}')
        if trailers > MAX_TRAILERS:
            raise ConfigurationError(f'number of trailers must be <= {MAX_TRAILERS}, got '
                                     f'{trailers}')
        if z.size != trailers + 3:
            raise ConfigurationError(
                f'{name} must have {trailers + 3} entries (x, y, theta_0..theta_{trailers})'
                f' for {trailers} trailers, got {z.size}')
    elif z.size < 3:
        raise ConfigurationError(
            f'{name} must have at least 3 entries (x, y, theta_0), got {z.size}')
    elif z.size > MAX_TRAILERS + 3:
        raise ConfigurationError(
            f'{name} has {z.size} entries, i.e. {z.size - 3} trailers; at most '
            f'{MAX_TRAILERS} trailers are supported')
    if not np.all(np.isfinite(z)):
        bad = [i for i in range(z.size) if not math.isfinite(z[i])]
        raise ConfigurationError(f'{name} has non-finite entries at indices {bad}')
    if np.any(np.abs(z) > MAX_MAGNITUDE):
        bad = np.flatnonzero(np.abs(z) > MAX_MAGNITUDE).tolist()
        raise ConfigurationError(f'{name} has entries beyond +-{MAX_MAGNITUDE:g} (m or rad) '
                                 f'at indices {bad}')
    return z
