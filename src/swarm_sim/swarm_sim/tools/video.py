"""An animated top-down view of a flight (GIF, or MP4 where ffmpeg is installed).

``swarm_up --video`` writes ``flight.gif`` into the run folder from the states it recorded;
:func:`main` (``ros2 run swarm_sim flight_video RUN_FOLDER``) draws one from any run folder's
``states.npz`` and ``summary.json`` afterwards. Each frame is one controller tick: the drones
(numbered), their fading trails, the goal with its tolerance circle, the obstacles, every
contact flagged where it happened (a red cross that stays a second, and a running count), and
the sim time.
"""

import argparse
import json
from pathlib import Path
import shutil
import sys

import numpy as np


CONTACT_SHOW_S = 1.0   # [s sim time] a contact's cross stays this long
TRAIL_S = 4.0          # [s sim time] each drone's trail shows this much of its path
DPI = 72               # frames are 6 x 6 inches at this resolution


def frame_steps(t, frame_dt):
    """Return the indices of ``t`` (T,) [s] at the multiples of ``frame_dt``, the last included.

    Each multiple takes the first state at or after it (a state missing there: the next one).
    """
    t = np.asarray(t, dtype=float)
    if not len(t):
        return np.zeros(0, dtype=int)
    wanted = np.arange(np.ceil(t[0] / frame_dt - 1e-9) * frame_dt, t[-1] + 1e-9, frame_dt)
    steps = np.unique(np.searchsorted(t, wanted - 1e-9))
    if steps[-1] != len(t) - 1:
        steps = np.append(steps, len(t) - 1)
    return steps


def write_video(path, t, position, world, marks=None, title='', frame_dt=0.2, fps=10):
    """Write the animation of a flight to ``path`` (.gif, or .mp4 with ffmpeg); return it.

    ``t`` (T,) [s], ``position`` (T, N, 3) [m] (rows of NaN, states never received, are
    skipped); ``world`` the episode's :class:`swarm_sim.core.arrays.WorldArrays`; ``marks`` a
    mapping as summary.json has them: ``contacts``, a sequence of ``(time_s, drone_ids)``
    (crossed), and a mission's ``legs`` (the goal of the leg in flight is drawn, and each
    obstacle once its leg added it); one frame every ``frame_dt`` s of sim time, shown at ``fps``
    frames per second (the defaults play the flight at twice real time).
    """
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import animation
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix not in ('.gif', '.mp4'):
        raise ValueError(f'{path}: write a .gif or an .mp4')
    if path.suffix == '.mp4' and shutil.which('ffmpeg') is None:
        raise ValueError(f'{path}: an MP4 needs ffmpeg on the PATH (apt-get install ffmpeg); '
                         'or write a .gif')
    t = np.asarray(t, dtype=float)
    position = np.asarray(position, dtype=float)
    valid = ~np.isnan(position[:, :, 0]).any(axis=1)
    t, position = t[valid], position[valid]
    if not len(t):
        raise ValueError('no state to draw: the flight recorded none')
    n = position.shape[1]
    marks = marks or {}
    contacts = sorted((float(s), [int(i) for i in ids]) for s, ids in marks.get('contacts', ()))
    legs = marks.get('legs') or ()

    fig, ax = plt.subplots(figsize=(6.0, 6.0), dpi=DPI)
    for centre, radius in zip(world.obstacle_centres, world.obstacle_radii, strict=True):
        ax.add_patch(plt.Circle(centre[:2], radius, color='0.55', alpha=0.7, lw=0))
    goal_ring = ax.add_patch(plt.Circle(world.goal[:2], world.goal_tolerance, fill=False,
                                        ls='--', color='tab:green', lw=1.2))
    goal_star, = ax.plot(*world.goal[:2], marker='*', ms=14, color='tab:green', ls='none')
    goals = [(leg['start_s'], leg['goal'], leg['leg']) for leg in legs
             if leg['kind'] == 'go_to' and 'goal' in leg]
    added = [(leg['start_s'], ax.add_patch(plt.Circle(leg['centre'], leg['radius'],
                                                      color='0.55', alpha=0.7, lw=0,
                                                      visible=False)))
             for leg in legs if leg['kind'] == 'add_obstacle' and leg['outcome'] == 'done']
    xy = position[:, :, :2].reshape(-1, 2)
    if goals:
        xy = np.vstack([xy, [g for _, g, _ in goals]])
    everything = np.vstack([xy, world.goal[None, :2],
                            world.obstacle_centres[:, :2] + world.obstacle_radii[:, None],
                            world.obstacle_centres[:, :2] - world.obstacle_radii[:, None]])
    low, high = everything.min(axis=0), everything.max(axis=0)
    pad = 0.1 * max(high - low) + 0.3
    middle, half = (low + high) / 2, max(high - low) / 2 + pad
    ax.set_xlim(middle[0] - half, middle[0] + half)
    ax.set_ylim(middle[1] - half, middle[1] + half)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    colors = plt.cm.tab10(np.arange(n) % 10)
    trails = [ax.plot([], [], color=colors[i], lw=1.2, alpha=0.6)[0] for i in range(n)]
    dots = ax.scatter(position[0, :, 0], position[0, :, 1], s=60, c=colors, zorder=3,
                      edgecolors='k', linewidths=0.5)
    labels = [ax.text(0, 0, str(i), fontsize=7, ha='center', va='bottom', zorder=4)
              for i in range(n)] if n <= 20 else []
    crosses = ax.scatter([], [], marker='x', s=120, c='red', linewidths=2.5, zorder=5)
    clock = ax.text(0.02, 0.97, '', transform=ax.transAxes, va='top', fontsize=10,
                    family='monospace', bbox={'facecolor': 'white', 'alpha': 0.8, 'lw': 0})
    steps = frame_steps(t, frame_dt)

    def draw(k):
        now = t[k]
        first = np.searchsorted(t, now - TRAIL_S)
        for i, line in enumerate(trails):
            line.set_data(position[first:k + 1, i, 0], position[first:k + 1, i, 1])
        dots.set_offsets(position[k, :, :2])
        for i, label in enumerate(labels):
            label.set_position((position[k, i, 0], position[k, i, 1] + 0.08))
        shown = [(s, ids) for s, ids in contacts if now - CONTACT_SHOW_S < s <= now]
        at = [position[min(np.searchsorted(t, s), len(t) - 1), i, :2]
              for s, ids in shown for i in ids if 0 <= i < n]
        crosses.set_offsets(np.array(at).reshape(-1, 2))
        so_far = sum(1 for s, _ in contacts if s <= now)
        leg = ''
        for start, goal, index in goals:   # the goal of the leg in flight
            if start <= now:
                goal_ring.center = goal
                goal_star.set_data([goal[0]], [goal[1]])
                leg = f'   leg {index}'
        for start, patch in added:
            patch.set_visible(start <= now)
        clock.set_text(f't = {now:5.1f} s   contacts {so_far}{leg}')
        return [*trails, dots, *labels, crosses, clock, goal_ring, goal_star]

    movie = animation.FuncAnimation(fig, draw, frames=steps, blit=False)
    writer = (animation.PillowWriter(fps=fps) if path.suffix == '.gif' else
              animation.FFMpegWriter(fps=fps))
    tmp = path.with_name(f'.{path.name}.tmp{path.suffix}')
    try:
        movie.save(tmp, writer=writer)
        tmp.replace(path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def build_parser():
    """Return the command-line parser of the video tool."""
    parser = argparse.ArgumentParser(
        prog='ros2 run swarm_sim flight_video',
        description="Draw the top-down animation of a run folder's flight (states.npz and "
                    'summary.json, as swarm_up writes them) into a GIF or an MP4.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('run_folder', help='a run folder of swarm_up')
    parser.add_argument('--output', default=None,
                        help='file to write (.gif or .mp4); default RUN_FOLDER/flight.gif')
    parser.add_argument('--frame-dt', type=float, default=0.2,
                        help='sim time between frames [s]')
    parser.add_argument('--fps', type=int, default=10, help='frames per second of the video')
    return parser


def main(argv=None):
    """Entry point: draw the animation of a run folder; returns the exit status."""
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.world import world_arrays

    args = build_parser().parse_args(argv)
    folder = Path(args.run_folder)
    try:
        summary = json.loads((folder / 'summary.json').read_text())
        states = np.load(folder / 'states.npz')
        scenario = load_scenario(scenario_path(summary['scenario']),
                                 {'n_drones': summary['n_drones']})
        if args.frame_dt <= 0 or args.fps < 1:
            raise ValueError('--frame-dt must be > 0 and --fps >= 1')
        out = write_video(args.output or folder / 'flight.gif', states['t'],
                          states['position'], world_arrays(scenario),
                          marks=summary,
                          title=f"{summary['scenario']}: {summary['controller']} "
                                f"({summary['model']})", frame_dt=args.frame_dt, fps=args.fps)
    except (OSError, KeyError, ValueError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
