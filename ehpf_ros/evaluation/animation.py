"""
A short animation of one attempt: the robot, its trail, and what moves or changes, in time.

Where things move, a still picture cannot say why the robot stopped or turned back; a GIF of
the attempt can. Each frame shows the world's walls, the doors and attempt walls standing at
that moment, the moving discs where their motion puts them (closed-form in the attempt's time,
as the simulator moves them), the robot's disk with its heading, its trail so far, and where it
waited for a return in its way. Frames are :data:`FRAME_PERIOD_S` of simulated time apart (more,
for long attempts, so that a GIF keeps to :data:`MAX_FRAMES`) and play at
:data:`PLAYBACK_FPS`. Written with matplotlib's Pillow writer (Pillow comes with matplotlib).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely
from matplotlib import animation
from matplotlib.figure import Figure
from matplotlib.patches import Circle, PathPatch
from matplotlib.path import Path as MplPath

from ehpf_ros.evaluation.report import (ATTEMPT_COLOURS, CHANGING_COLOUR, draw_start_goal,
                                        draw_walls, frame_axes)
from ehpf_ros.world.model import World

FRAME_PERIOD_S = 0.5  # [s] simulated time between two frames, at least
PLAYBACK_FPS = 10  # frames per second of the GIF: 5 times real time at the period above
MAX_FRAMES = 300  # a longer attempt gets frames further apart
FIGURE_SIZE_IN = (6.0, 6.0)  # [in]
DPI = 72


def frame_times(began_s: float, ended_s: float) -> np.ndarray:
    """Return the simulated times [s] of the frames of an attempt from ``began_s`` to its end."""
    span = max(0.0, ended_s - began_s)
    period = max(FRAME_PERIOD_S, span / (MAX_FRAMES - 1))
    count = int(math.floor(span / period + 1e-9)) + 1
    return began_s + period * np.arange(count)


def pose_at(odom: np.ndarray, t_s: float) -> np.ndarray:
    """Return the last pose (x, y, yaw) of ``odom`` (N, 4: stamp, x, y, yaw) at or before t."""
    k = max(0, int(np.searchsorted(odom[:, 0], t_s, side='right')) - 1)
    return odom[k, 1:4]


def animate_attempt(world: World, odom, began_s: float, ended_s: float, attempt: int,
                    out_gif: str | Path, waits=()) -> Path:
    """
    Write the GIF of attempt ``attempt`` (1-based) between ``began_s`` and ``ended_s`` [s].

    ``odom`` (N, 4) holds stamp [s], x, y [m], yaw [rad] in the world frame, in time order;
    ``waits`` (K, 2) are where the attempt stopped for a return in its way (drawn as rings).
    The changes' clock starts at ``began_s``, as the simulator's starts at each reset. Raises
    ValueError when no pose falls in the attempt.
    """
    odom = np.asarray(odom, dtype=float).reshape(-1, 4)
    odom = odom[(odom[:, 0] >= began_s) & (odom[:, 0] <= ended_s)]
    if not len(odom):
        raise ValueError(f'no pose between {began_s:.2f} s and {ended_s:.2f} s to animate')
    colour = ATTEMPT_COLOURS[(attempt - 1) % len(ATTEMPT_COLOURS)]
    figure = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI)
    axes = figure.add_subplot()
    draw_walls(axes, world, with_inflation=False)
    draw_start_goal(axes, world)
    frame_axes(axes, world.bounds, 0.3)
    changes = world.changes
    half = world.wall_thickness_m / 2
    changing = []
    for x1, y1, x2, y2 in changes.all_walls():
        capsule = shapely.buffer(shapely.LineString([(x1, y1), (x2, y2)]), half, quad_segs=6)
        outline = MplPath(np.asarray(capsule.exterior.coords), closed=True)
        changing.append(axes.add_patch(PathPatch(outline, facecolor=CHANGING_COLOUR,
                                                 edgecolor='none', zorder=3)))
    discs = [axes.add_patch(Circle((0.0, 0.0), disc.radius_m, facecolor=CHANGING_COLOUR,
                                   edgecolor='black', zorder=4)) for disc in changes.moving]
    waits = np.asarray(waits, dtype=float).reshape(-1, 2)
    if len(waits):
        axes.scatter(waits[:, 0], waits[:, 1], marker='o', s=40, facecolor='none',
                     edgecolor='black', zorder=7)
    trail, = axes.plot([], [], color=colour, lw=2.0, zorder=5)
    robot = axes.add_patch(Circle((0.0, 0.0), world.robot_radius_m, facecolor=colour,
                                  edgecolor='black', zorder=6))
    heading, = axes.plot([], [], color='black', lw=1.5, zorder=7)
    title = axes.set_title('')

    def draw(t_s: float):
        x, y, yaw = pose_at(odom, t_s)
        robot.center = (x, y)
        reach = 1.6 * world.robot_radius_m
        heading.set_data([x, x + reach * math.cos(yaw)], [y, y + reach * math.sin(yaw)])
        done = odom[odom[:, 0] <= t_s]
        trail.set_data(done[:, 1], done[:, 2])
        since = t_s - began_s
        for patch, stands in zip(changing, changes.standing(attempt, since)):
            patch.set_visible(bool(stands))
        for patch, (cx, cy, _) in zip(discs, changes.discs_at(since)):
            patch.center = (cx, cy)
        title.set_text(f'{world.name}: attempt {attempt}, t = {since:5.1f} s')
        return [robot, heading, trail, title, *changing, *discs]

    movie = animation.FuncAnimation(figure, draw, frames=frame_times(began_s, ended_s),
                                    blit=False)
    out_gif = Path(out_gif)
    movie.save(out_gif, writer=animation.PillowWriter(fps=PLAYBACK_FPS))
    return out_gif
