"""The run folder of an episode: summary.json, states.npz and a trajectory plot (no ROS).

``summary.json`` is a stable interface for scripts (docs/design.md lists its keys); ``states.npz``
holds ``t`` (T,), ``position`` (T, N, 3) and ``velocity`` (T, N, 3) of every drone. Files are
written to temporary names and renamed, so a folder never holds a half-written file.
"""

import json
import os
from pathlib import Path
import tempfile

import numpy as np


SUMMARY_KEYS = (
    'n_drones', 'controller', 'model', 'seed', 'clock', 'transport', 'noise', 'drones_at_goal',
    'collisions', 'episode_reward', 'final_goal_distance_m', 'min_pair_distance_m',
    'min_obstacle_clearance_m', 'sim_time_s', 'wall_time_s', 'real_time_factor', 'late_inputs',
    'start_wait_s', 'failsafe_s_per_drone', 'late_setpoint_s_per_drone',
    'rotors_stopped_s_per_drone', 'per_drone', 'completed', 'failure',
)


def _atomic_write(path, write):
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def prepare_output_dir(path):
    """Create the run folder (and parents); raise OSError with a one-line message if not."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix='.probe.', delete=True)
        probe.close()
    except OSError as error:
        raise OSError(f'cannot write the run folder {path}: {error.strerror or error}') from None
    return path


def write_run_folder(path, summary, t, position, velocity, world, title=''):
    """Write summary.json, states.npz and trajectory.png into ``path``; return their paths."""
    path = prepare_output_dir(path)
    files = {'summary': path / 'summary.json', 'states': path / 'states.npz',
             'plot': path / 'trajectory.png'}

    def write_npz(tmp):
        with open(tmp, 'wb') as stream:
            np.savez_compressed(stream, t=np.asarray(t, float),
                                position=np.asarray(position, float),
                                velocity=np.asarray(velocity, float))

    _atomic_write(files['states'], write_npz)
    _atomic_write(files['plot'], lambda tmp: plot_trajectories(
        tmp, np.asarray(position), world, title=title, legs=summary.get('legs')))
    _atomic_write(files['summary'], lambda tmp: Path(tmp).write_text(
        json.dumps(summary, indent=2) + '\n'))
    return files


def plot_trajectories(path, position, world, title='', legs=None):
    """Draw the drones' paths (top view) with goal, tolerance and obstacles; save as PNG.

    ``legs``: a mission's leg results (summary.json's ``legs``): each go_to's goal is drawn and
    numbered with its leg, each obstacle added (hatched) with the leg that added it.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=110)
    for centre, radius in zip(world.obstacle_centres, world.obstacle_radii, strict=True):
        ax.add_patch(plt.Circle(centre[:2], radius, color='0.55', alpha=0.6, lw=0))
    if legs:
        _draw_legs(ax, legs, world.goal_tolerance)
    else:
        ax.add_patch(plt.Circle(world.goal[:2], world.goal_tolerance, fill=False, ls='--',
                                color='tab:red', lw=1.0))
        ax.plot(*world.goal[:2], marker='*', ms=14, color='tab:red', ls='none', label='goal')
    if len(position):
        colors = plt.cm.viridis(np.linspace(0.0, 0.9, position.shape[1]))
        for i in range(position.shape[1]):
            xy = position[:, i, :2]
            ax.plot(xy[:, 0], xy[:, 1], color=colors[i], lw=1.4, label=f'drone {i}')
            ax.plot(*xy[0], marker='o', ms=5, color=colors[i])
            ax.plot(*xy[-1], marker='s', ms=5, color=colors[i])
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(title or 'trajectories (o start, square end)', fontsize=10)
    ax.grid(alpha=0.3)
    if position.shape[1] <= 10 if len(position) else True:
        ax.legend(fontsize=7, loc='lower right')
    fig.tight_layout()
    fig.savefig(path, format='png')
    plt.close(fig)


def _draw_legs(ax, legs, tolerance):
    """Draw a mission's goals (numbered by leg) and the obstacles it added."""
    import matplotlib.pyplot as plt

    for leg in legs:
        if leg['kind'] == 'go_to' and 'goal' in leg:
            arrived = leg['outcome'] == 'arrived'
            color = 'tab:red' if arrived else 'tab:orange'
            ax.add_patch(plt.Circle(leg['goal'], tolerance, fill=False, ls='--', color=color,
                                    lw=1.0))
            ax.plot(*leg['goal'], marker='*', ms=12, color=color, ls='none')
            ax.annotate(f"leg {leg['leg']}" + ('' if arrived else f" ({leg['outcome']})"),
                        leg['goal'], textcoords='offset points', xytext=(6, 6), fontsize=7,
                        color=color)
        elif leg['kind'] == 'add_obstacle' and leg['outcome'] == 'done':
            ax.add_patch(plt.Circle(leg['centre'], leg['radius'], fill=False, hatch='///',
                                    color='0.35', lw=0.8))
            ax.annotate(f"added, leg {leg['leg']}", leg['centre'], fontsize=6, color='0.3',
                        ha='center', va='center')
