"""The figures: metric lines, generalization shares, closest approaches, failed episodes."""

from collections import Counter
import math

import numpy as np

from swarm_sim.tools.experiment.rows import (
    _file_label,
    _interval,
    _label,
    _number,
    CONTACT_M,
    failed,
    NEAR_MISS_M,
)
from swarm_sim.tools.experiment.runner import procedural_scenario


def plot_metric_lines(path, stats, x_key, panels, xlabel, title):
    """Plot one panel per (metric, ylabel) against ``x_key``, a line per controller + CI."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.0), dpi=110)
    controllers = sorted({(s['controller'], s['model']) for s in stats})
    for ax, (metric, ylabel) in zip(np.atleast_1d(axes), panels, strict=True):
        for controller, model in controllers:
            rows = sorted((s for s in stats if (s['controller'], s['model']) ==
                           (controller, model)), key=lambda s: s[x_key])
            x = np.array([s[x_key] for s in rows])
            mean = np.array([np.nan if s[metric]['mean'] is None else s[metric]['mean']
                             for s in rows])
            ci = np.array([0.0 if s[metric]['ci95'] is None else s[metric]['ci95']
                           for s in rows])
            line, = ax.plot(x, mean, marker='o', ms=3, label=_label(controller, model))
            ax.fill_between(x, mean - ci, mean + ci, color=line.get_color(), alpha=0.2)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


_SHARE_PANELS = (('contact_free', 'contact-free', 'tab:blue'),
                 ('all_at_goal', 'all drones at the goal', 'tab:green'))


def plot_closest_approach(ax, groups):
    """Draw each group's episodes' closest approach as a cumulative share (``{label: [m]}``).

    The contact distance and the near-miss line are marked: a curve that starts left of the
    near-miss line has episodes that were contact-free by less than 3 cm.
    """
    for label, values in groups.items():
        values = np.sort([v for v in values if v is not None])
        if len(values):
            ax.step(values, np.arange(1, len(values) + 1) / len(values), where='post',
                    label=label)
    ax.axvline(CONTACT_M, color='tab:red', lw=1.0, ls='--', label=f'contact, {CONTACT_M:g} m')
    ax.axvline(NEAR_MISS_M, color='tab:orange', lw=1.0, ls=':',
               label=f'near miss, {NEAR_MISS_M:g} m')
    ax.set_xlim(0.0, 0.6)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("episode's closest approach of two drones [m]")
    ax.set_ylabel('share of episodes at or below')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower right')


def plot_generalization(path, stats, title, rows=()):
    """Plot the shares per controller, by obstacle count (Wilson CIs), and the closest approaches.

    The third panel is the distribution of each controller's closest approaches (``rows``).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (bars, lines, closest) = plt.subplots(1, 3, figsize=(17.0, 4.4), dpi=110)
    x = np.arange(len(stats))
    width = 0.38
    for j, (metric, name, color) in enumerate(_SHARE_PANELS):
        value, low, high = np.array([_interval(s[metric]) for s in stats]).T.reshape(3, -1)
        drawn = bars.bar(x + (j - 0.5) * width, value, width, yerr=[low, high], capsize=3,
                         color=color, alpha=0.85, label=name)
        bars.bar_label(drawn, [f'{100 * v:.0f} %' if math.isfinite(v) else '' for v in value],
                       fontsize=7, label_type='center')
    bars.set_xticks(x, [s['label'] for s in stats], fontsize=8,
                    rotation=20 if len(stats) > 3 else 0)
    bars.set_ylim(0.0, 1.2)
    bars.set_ylabel('share of episodes (95 % Wilson CI)')
    bars.grid(axis='y', alpha=0.3)
    bars.legend(fontsize=8, loc='upper center', ncol=2)
    colors = plt.cm.tab10(np.arange(len(stats)) % 10)
    offsets = 0.06 * (np.arange(len(stats)) - (len(stats) - 1) / 2)
    for i, s in enumerate(stats):   # contact-free only: the bars have both shares overall
        counts = np.array(sorted(int(k) for k in s['by_obstacles']))
        value, low, high = np.array([_interval(s['by_obstacles'][str(k)]['contact_free'])
                                     for k in counts]).T.reshape(3, -1)
        lines.errorbar(counts + offsets[i], value, yerr=[low, high], fmt='-o', ms=4,
                       capsize=2, color=colors[i], label=s['label'])
        lines.set_xticks(counts)
    lines.set_xlabel('obstacles in the scenario')
    lines.set_ylabel('contact-free share (95 % Wilson CI)')
    lines.set_ylim(0.0, 1.25)
    lines.grid(alpha=0.3)
    lines.legend(fontsize=7, loc='upper center', ncol=3)
    plot_closest_approach(closest, {
        s['label']: [_number(r['min_pair_distance_m']) for r in rows
                     if (r['controller'], r['model']) == (s['controller'], s['model'])]
        for s in stats})
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, format='png')
    plt.close(fig)


def _plot_failure(path, row, position, duration):
    from swarm_sim.core.world import world_arrays
    from swarm_sim.tools.run_output import plot_trajectories

    scenario = procedural_scenario(int(row['seed']), duration)
    n = scenario.n_drones
    what = []
    if not int(row['contact_free']):
        plural = 's' if int(row['collisions']) != 1 else ''
        what.append(f'{row["collisions"]} contact{plural} (first at '
                    f'{float(row["first_collision_time_s"]):g} s)')
    if not int(row['all_at_goal']):
        what.append(f'{row["drones_at_goal"]}/{n} at the goal')
    title = (f'{_label(row["controller"], row["model"])}, seed {row["seed"]} ({n} drones, '
             f'{len(scenario.obstacles)} obstacles): {", ".join(what)}')
    plot_trajectories(path, np.asarray(position), world_arrays(scenario), title=title)


class _FailurePlots:
    """Plot the first ``limit`` failed episodes per controller into ``folder`` as they finish.

    Plots an earlier run of the same experiment left there count towards the limit.
    """

    def __init__(self, folder, limit, duration):
        self.folder, self.limit, self.duration = folder, limit, duration
        self.count = Counter()
        if limit > 0:
            folder.mkdir(exist_ok=True)
            for plot in folder.glob('*.png'):
                label, _, seed = plot.stem.rpartition('_')
                if seed.isdigit():
                    self.count[label] += 1

    def __call__(self, row, position):
        label = _file_label(row['controller'], row['model'])
        if position is None or not failed(row) or self.count[label] >= self.limit:
            return
        _plot_failure(self.folder / f'{label}_{row["seed"]}.png', row, position,
                      self.duration)
        self.count[label] += 1


def _plot_scale_trajectories(out_dir, positions, scenario):
    from swarm_sim.core.world import world_arrays
    from swarm_sim.tools.run_output import plot_trajectories

    world = world_arrays(scenario)
    folder = out_dir / 'trajectories'
    folder.mkdir(exist_ok=True)
    for (controller, model, n), position in positions.items():
        plot_trajectories(folder / f'{_file_label(controller, model)}_n{n}.png', position,
                          world, title=f'{_label(controller, model)}, N = {n}')
