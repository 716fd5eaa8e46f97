"""The paper's figure of a plan: the path in the plane and the angles against time.

:func:`plot_plan` draws, side by side,

(a) the path of the last trailer's axle in the plane with every body (the trailers and
    the car, each of length L, joined at their hitches) at the start, at the goal, at a
    few times along the way (faint ghosts) and at every singular crossing;
(b) from the top, the angles θ0, …, θn against time, then the hitch angles
    θi − θ(i−1) with the singular locus ±π/2, then the car commands v1 and v2; every
    crossing of the singular locus is marked by a vertical line and in the legend.

matplotlib is an optional dependency (extra ``plot``). It is imported only when a
figure is drawn, and only its object-oriented API with the Agg canvas is used (no
pyplot, no change of the process-wide backend).

Body geometry (the model of :mod:`.core.model`): body k's axle midpoint is
p_k = (ξ1, ξ2) + L Σ_{j<k} (cos θj, sin θj), trailer k's drawbar goes along θk from
p_k to the hitch at p_(k+1), and the car (body n) points along θn from p_n.
"""

from __future__ import annotations

from fractions import Fraction
import math
import os
from typing import Any

import numpy as np

__all__ = ['plot_plan', 'body_points', 'PlottingError']

#: Colours of the start, the goal, the ghosts and the crossing snapshots.
START_COLOUR = '#1f77b4'
GOAL_COLOUR = '#d62728'
GHOST_COLOUR = '#7f7f7f'
#: One colour per joint for the singular crossings (cycled).
JOINT_COLOURS = ('#ff7f0e', '#9467bd', '#2ca02c', '#8c564b', '#e377c2', '#17becf')


class PlottingError(ValueError):
    """matplotlib is missing, or the figure cannot be written in the requested format."""


def _matplotlib() -> tuple[Any, Any, Any]:
    """Import the pieces of matplotlib that are used (lazily); raise PlottingError."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib import patches
    except ImportError as exc:
        raise PlottingError(f'plotting needs matplotlib ({exc}); install it, e.g. '
                            f'pip install "trailer_planner_ros[plot]"') from None
    return Figure, FigureCanvasAgg, patches


def body_points(zeta: Any, hitch_length: float) -> np.ndarray:
    """Axle midpoints p_0, …, p_n of every body, from the last trailer to the car.

    Parameters
    ----------
    zeta : array_like, shape (n + 3,)
        Configuration (m, rad).
    hitch_length : float
        L in m.

    Returns
    -------
    numpy.ndarray, shape (n + 1, 2)
    """
    z = np.asarray(zeta, dtype=float)
    theta = z[2:]
    steps = hitch_length * np.column_stack([np.cos(theta[:-1]), np.sin(theta[:-1])])
    return np.vstack([z[:2], z[:2] + np.cumsum(steps, axis=0)])


def _rectangle(centre_back: np.ndarray, heading: float, length: float, width: float,
               back: float) -> np.ndarray:
    """Corners of a box along ``heading`` from ``back`` behind a point to its front."""
    u = np.array([math.cos(heading), math.sin(heading)])
    w = np.array([-u[1], u[0]]) * 0.5 * width
    rear = centre_back - back * u
    front = rear + length * u
    return np.array([rear - w, front - w, front + w, rear + w])


def _draw_bodies(ax: Any, patches: Any, zeta: np.ndarray, length: float, colour: str,
                 alpha: float, zorder: float, label: str | None = None,
                 linestyle: str = '-') -> None:
    """Draw every body of one configuration: boxes, drawbars, axles and hitches."""
    theta = zeta[2:]
    n = theta.size - 1
    points = body_points(zeta, length)
    width = 0.36 * length
    for k in range(n + 1):
        # The car is longer than a trailer and filled more strongly.
        car = k == n
        box = _rectangle(points[k], theta[k], (1.0 if car else 0.75) * length,
                         (1.2 if car else 1.0) * width, 0.2 * length)
        ax.add_patch(patches.Polygon(
            box, closed=True, facecolor=colour, edgecolor=colour,
            alpha=alpha * (0.55 if car else 0.25), zorder=zorder,
            label=label if k == 0 else None))
        ax.add_patch(patches.Polygon(box, closed=True, fill=False, edgecolor=colour,
                                     alpha=alpha, linewidth=1.0, linestyle=linestyle,
                                     zorder=zorder + 0.1))
        # The axle: a short bar across the body at p_k.
        u = np.array([math.cos(theta[k]), math.sin(theta[k])])
        w = np.array([-u[1], u[0]]) * 0.75 * width
        axle = np.array([points[k] - w, points[k] + w])
        ax.plot(axle[:, 0], axle[:, 1], color=colour, alpha=alpha, linewidth=2.2,
                solid_capstyle='butt', zorder=zorder + 0.2)
        if not car:
            # The drawbar from the box's front to the hitch on the next body's axle.
            tip = points[k] + 0.55 * length * u
            bar = np.array([tip, points[k + 1]])
            ax.plot(bar[:, 0], bar[:, 1], color=colour, alpha=alpha, linewidth=1.2,
                    linestyle=linestyle, zorder=zorder + 0.2)
            ax.plot(*points[k + 1], marker='o', markersize=3.5, color=colour, alpha=alpha,
                    zorder=zorder + 0.3)


def _pi_label(value: float) -> str:
    """Return a tick label in multiples of π, e.g. ``'3π/4'``, ``'−π/2'``, ``'0'``."""
    fraction = Fraction(value / math.pi).limit_denominator(8)
    if abs(float(fraction) * math.pi - value) > 1e-6:
        return f'{value:.2g}'
    if fraction == 0:
        return '0'
    sign = '−' if fraction < 0 else ''
    num, den = abs(fraction.numerator), fraction.denominator
    head = 'π' if num == 1 else f'{num}π'
    return sign + (head if den == 1 else f'{head}/{den}')


def _pi_ticks(ax: Any, low: float, high: float) -> None:
    """Put ticks at multiples of π/4, π/2 or π (at most about six) on the y axis."""
    span = max(high - low, 1e-9)
    for step in (math.pi / 4, math.pi / 2, math.pi, 2 * math.pi, 4 * math.pi):
        if span / step <= 5:
            break
    first = math.floor(low / step) * step
    ticks = np.arange(first, high + step, step)
    ticks = ticks[(ticks >= low - 0.01 * span) & (ticks <= high + 0.01 * span)]
    if ticks.size >= 2:
        ax.set_yticks(ticks)
        ax.set_yticklabels([_pi_label(t) for t in ticks])


def _decade_label(value: float) -> str:
    """``'0'``, ``'$10^{2}$'`` or ``'−$10^{3}$'``."""
    if value == 0.0:
        return '0'
    power = round(math.log10(abs(value)))
    return ('−' if value < 0 else '') + f'$10^{{{power}}}$'


def _symlog(ax: Any, v1: np.ndarray, v2: np.ndarray, typical: float, peak: float) -> None:
    """Symmetric log scale for violent commands, with ticks at ±10^k only."""
    threshold = 10.0 ** math.floor(math.log10(max(typical, 1e-3)))
    ax.set_yscale('symlog', linthresh=threshold, linscale=0.6)
    top = math.ceil(math.log10(peak))
    decades = list(range(int(math.log10(threshold)) + 1, top + 1))
    stride = max(1, math.ceil(len(decades) / 3))
    decades = decades[::-1][::stride][::-1]
    low, high = float(min(np.min(v1), np.min(v2))), float(max(np.max(v1), np.max(v2)))
    ticks = [0.0] + [10.0 ** k for k in decades if 10.0 ** k <= 2 * max(high, 0.0)]
    ticks += [-10.0 ** k for k in decades if -10.0 ** k >= 2 * min(low, 0.0)]
    ax.set_yticks(sorted(ticks))
    ax.set_yticklabels([_decade_label(v) for v in sorted(ticks)])
    ax.minorticks_off()


def _limits(values: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    low, high = float(np.min(values)), float(np.max(values))
    span = max(high - low, 1e-3)
    return low - pad * span, high + pad * span


def _sample_times(plan: Any, count: int = 2001) -> np.ndarray:
    """Return a dense time grid with the segment boundaries and crossings included."""
    extra = [seg.t_start for seg in plan.segments] + [c.t for c in plan.singular_crossings]
    return np.unique(np.concatenate([np.linspace(0.0, plan.duration, count), extra,
                                     [plan.duration]]))


def _default_title(plan: Any) -> str:
    n = plan.trailers
    crossings = len(plan.singular_crossings)
    return (f'{n} trailer{"s" if n != 1 else ""}, {plan.mode} plan: T = {plan.duration:.3g} s, '
            f'effort {plan.effort:.4g}, {crossings} singular crossing'
            f'{"s" if crossings != 1 else ""}, min chart margin {plan.min_chart_margin:.3g}')


def _config_text(zeta: np.ndarray) -> str:
    parts = [f'{v:.3g}' for v in zeta[:2]] + [_pi_label(float(v)) for v in zeta[2:]]
    return '(' + ', '.join(parts) + ')'


def plot_plan(plan: Any, path: str | os.PathLike, title: str | None = None, *,
              ghosts: int = 3, dpi: int = 150) -> str:
    """Draw the paper's figure of a plan and write it to ``path``.

    Parameters
    ----------
    plan : trailer_planner_ros.core.Plan
        The plan to draw.
    path : str or os.PathLike
        Output image; the format follows the extension (``.png`` when there is none).
    title : str, optional
        Figure title; by default the number of trailers, mode, duration, effort,
        crossings and margin.
    ghosts : int
        Number of faint intermediate configurations, equally spaced in time.
    dpi : int
        Resolution of raster formats.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    PlottingError
        matplotlib is missing or does not support the file's format.
    OSError
        The file cannot be written.
    """
    Figure, FigureCanvasAgg, patches = _matplotlib()
    target = os.fspath(path)
    extension = os.path.splitext(target)[1].lstrip('.').lower() or 'png'
    n = plan.trailers
    length = float(plan.hitch_length)

    # Sample the plan densely; the crossing times are on the grid.
    t = _sample_times(plan)
    zeta = plan.configuration(t)
    v1, v2 = plan.commands(t)
    theta = zeta[:, 2:]
    crossings = list(plan.singular_crossings)

    # The snapshots drawn in (a) and the box that frames them and the paths.
    ghost_times = [plan.duration * k / (ghosts + 1) for k in range(1, ghosts + 1)]
    points = zeta[:, :2]
    car = np.array([body_points(z, length)[-1] for z in zeta[::4]])
    extent = [points, car]
    for when in [0.0, plan.duration] + [c.t for c in crossings] + ghost_times:
        extent.append(body_points(plan.configuration(when), length))
    everything = np.vstack(extent)
    low, high = everything.min(axis=0) - 0.8 * length, everything.max(axis=0) + 0.8 * length
    aspect = float((high[0] - low[0]) / (high[1] - low[1]))

    # Layout: (a) on the left over all rows, as wide as its data asks (within bounds),
    # (b) on the right, one row per angle plus the hitch angles and the commands.
    rows = n + 3
    height = max(6.5, 1.35 * rows + 1.6)
    left = min(max((height - 3.0) * aspect, 4.5), 9.5)
    figure = Figure(figsize=(left + 7.0, height), layout='constrained')
    canvas = FigureCanvasAgg(figure)
    if extension not in canvas.get_supported_filetypes():
        raise PlottingError(f'cannot write {target!r}: format {extension!r} is not supported '
                            f'(use e.g. .png, .pdf or .svg)')
    grid = figure.add_gridspec(rows, 2, width_ratios=(left + 0.6, 6.4))
    ax_plane = figure.add_subplot(grid[:, 0])
    axes = [figure.add_subplot(grid[0, 1])]
    axes += [figure.add_subplot(grid[r, 1], sharex=axes[0]) for r in range(1, rows)]

    # (a) The last trailer's path, coloured by time, and the car's path, dashed.
    from matplotlib import colormaps
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap
    pieces = np.stack([points[:-1], points[1:]], axis=1)
    # Viridis without its pale yellow end, which vanishes on white.
    cmap = ListedColormap(colormaps['viridis'](np.linspace(0.0, 0.82, 256)))
    path_line = LineCollection(list(pieces), cmap=cmap, linewidths=2.4, zorder=5)
    path_line.set_array(0.5 * (t[:-1] + t[1:]))
    ax_plane.add_collection(path_line)
    ax_plane.plot(car[:, 0], car[:, 1], color='0.35', linewidth=0.9, linestyle='--',
                  zorder=4, label="car's axle path")

    # Bodies: ghosts first (underneath), then the crossings, the start and the goal.
    for k, when in enumerate(ghost_times):
        _draw_bodies(ax_plane, patches, plan.configuration(when), length, GHOST_COLOUR,
                     0.45, 2, 'along the way' if k == 0 else None)
    labelled: set[int] = set()
    for c in crossings:
        colour = JOINT_COLOURS[(c.joint - 1) % len(JOINT_COLOURS)]
        label = None if c.joint in labelled else f'at the crossings of joint {c.joint}'
        labelled.add(c.joint)
        _draw_bodies(ax_plane, patches, plan.configuration(c.t), length, colour, 0.7, 3,
                     label, linestyle='--')
    _draw_bodies(ax_plane, patches, zeta[0], length, START_COLOUR, 1.0, 6,
                 f'start {_config_text(plan.start)}')
    _draw_bodies(ax_plane, patches, zeta[-1], length, GOAL_COLOUR, 1.0, 6,
                 f'goal {_config_text(plan.goal)}')
    for c in crossings:
        colour = JOINT_COLOURS[(c.joint - 1) % len(JOINT_COLOURS)]
        where = plan.configuration(c.t)[:2]
        ax_plane.plot(*where, marker='X', markersize=9, color=colour,
                      markeredgecolor='black', markeredgewidth=0.6, zorder=8)
    ax_plane.plot(*zeta[0, :2], marker='o', color=START_COLOUR, markersize=6, zorder=9)
    ax_plane.plot(*zeta[-1, :2], marker='s', color=GOAL_COLOUR, markersize=6, zorder=9)

    # Frame everything with equal axes; the legend goes under the plane, the time
    # colour bar to its right.
    ax_plane.set_xlim(low[0], high[0])
    ax_plane.set_ylim(low[1], high[1])
    ax_plane.set_aspect('equal', adjustable='box')
    ax_plane.grid(True, linewidth=0.4, alpha=0.5)
    ax_plane.set_xlabel('ξ1 (m)')
    ax_plane.set_ylabel('ξ2 (m)')
    ax_plane.set_title("(a) path of the last trailer's axle, coloured by time;\n"
                       'every body at the start, the goal and the singular crossings',
                       fontsize=10)
    colourbar = figure.colorbar(path_line, ax=ax_plane, location='right', shrink=0.5,
                                pad=0.01, aspect=30)
    colourbar.set_label('time (s)')
    from matplotlib.transforms import offset_copy
    below = offset_copy(ax_plane.transAxes, fig=figure, y=-32.0, units='points')
    ax_plane.legend(loc='upper center', bbox_to_anchor=(0.5, 0.0), bbox_transform=below,
                    ncol=2, fontsize=8, framealpha=0.85)

    # (b) The angles, one per row, from θ0 (last trailer) to θn (car).
    for i in range(n + 1):
        ax = axes[i]
        ax.plot(t, theta[:, i], color='black', linewidth=1.4)
        low_i, high_i = _limits(theta[:, i])
        ax.set_ylim(low_i, high_i)
        _pi_ticks(ax, low_i, high_i)
        who = 'last trailer' if i == 0 else ('car' if i == n else f'trailer {n - i}')
        ax.set_ylabel(f'θ{i} (rad)\n{who}', fontsize=9)
        # Mark the crossings of the joints this angle belongs to on its curve.
        for c in crossings:
            if c.joint in (i, i + 1):
                colour = JOINT_COLOURS[(c.joint - 1) % len(JOINT_COLOURS)]
                ax.plot(c.t, plan.configuration(c.t)[2 + i], marker='o', markersize=5,
                        color=colour, markeredgecolor='black', markeredgewidth=0.5,
                        zorder=5)
    axes[0].set_title('(b) from the top: angles θ0…θ%d, hitch angles, commands' % n,
                      fontsize=10)

    # The hitch angles with the singular locus ±π/2.
    ax_hitch = axes[n + 1]
    if n > 0:
        hitch = np.diff(theta, axis=1)
        for i in range(1, n + 1):
            colour = JOINT_COLOURS[(i - 1) % len(JOINT_COLOURS)]
            ax_hitch.plot(t, hitch[:, i - 1], color=colour, linewidth=1.4,
                          label=f'θ{i} − θ{i - 1}')
        for level in (-math.pi / 2, math.pi / 2):
            ax_hitch.axhline(level, color='black', linewidth=0.8, linestyle=':')
        low_h, high_h = _limits(np.concatenate([hitch.ravel(), [-math.pi / 2, math.pi / 2]]))
        ax_hitch.set_ylim(low_h, high_h)
        _pi_ticks(ax_hitch, low_h, high_h)
        ax_hitch.legend(loc='best', fontsize=8, ncol=min(n, 3), framealpha=0.85)
    else:
        ax_hitch.text(0.5, 0.5, 'no hitches (n = 0)', ha='center', va='center',
                      transform=ax_hitch.transAxes)
    ax_hitch.set_ylabel('hitch angles\n(rad; ±π/2 dotted)', fontsize=9)

    # The commands: yaw rate and speed, on a symmetric log scale when they are violent.
    ax_cmd = axes[n + 2]
    ax_cmd.plot(t, v1, color='#1f77b4', linewidth=1.2, label='v1 yaw rate (rad/s)')
    ax_cmd.plot(t, v2, color='#d62728', linewidth=1.2, label='v2 speed (m/s)')
    peak = float(max(np.max(np.abs(v1)), np.max(np.abs(v2))))
    typical = max(float(np.median(np.abs(v1))), float(np.median(np.abs(v2))), 1e-12)
    if peak > 30.0 * typical:
        _symlog(ax_cmd, v1, v2, typical, peak)
    ax_cmd.axhline(0.0, color='black', linewidth=0.6)
    ax_cmd.set_ylabel('commands', fontsize=9)
    ax_cmd.legend(loc='best', fontsize=8, ncol=2, framealpha=0.85)
    ax_cmd.set_xlabel('time (s)')

    # Crossings and segment boundaries: vertical lines through every row of (b).
    seen: set[int] = set()
    for c in crossings:
        colour = JOINT_COLOURS[(c.joint - 1) % len(JOINT_COLOURS)]
        for ax in axes:
            ax.axvline(c.t, color=colour, linewidth=1.0, linestyle='--', alpha=0.85,
                       label=(f'singular crossing, joint {c.joint} (θ{c.joint} − θ{c.joint - 1}'
                              ' = ±π/2)') if ax is axes[0] and c.joint not in seen else None)
        seen.add(c.joint)
    for seg in plan.segments[1:]:
        for ax in axes:
            ax.axvline(seg.t_start, color='0.4', linewidth=0.8, linestyle=':',
                       label='segment boundary' if ax is axes[0] and seg is plan.segments[1]
                       else None)
    for ax in axes:
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.set_xlim(0.0, plan.duration)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    if crossings or len(plan.segments) > 1:
        axes[0].legend(loc='best', fontsize=8, framealpha=0.85)
    crossing_text = ', '.join(f'joint {c.joint} at {c.t:.3f} s' for c in crossings) or 'none'
    figure.suptitle((title if title is not None else _default_title(plan))
                    + f'\nsingular crossings: {crossing_text}', fontsize=11)

    # Write the file.
    figure.savefig(target, format=extension, dpi=dpi)
    return target
