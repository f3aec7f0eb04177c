"""
Plot a few Boids demonstrations (analogue of thesis Figure 3.1).

``ros2 run boids_expert plot demos.npz --out demos.png`` draws, for each chosen trajectory, the
boid paths (start marked by a dot, end by a triangle), the goal and the obstacles (their
radius, and the comfort margin dashed), seen from above. Uses matplotlib's Agg canvas only.
"""

import math
from pathlib import Path
import sys

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
import numpy as np

from boids_expert import dataset
from boids_expert.cli import one_line, Parser, UsageError


def _build_parser():
    parser = Parser(prog='plot', description='Draw Boids demonstration trajectories with goal '
                                              'and obstacles into a PNG.')
    parser.add_argument('file', type=Path, metavar='FILE.npz', help='demonstration file')
    parser.add_argument('--out', type=Path, metavar='PNG',
                        help='output image (default: FILE with .png suffix)')
    parser.add_argument('--count', '-k', type=int, default=6, metavar='K',
                        help='number of trajectories to draw (default: %(default)s)')
    parser.add_argument('--first', type=int, default=0, metavar='I',
                        help='index of the first trajectory drawn (default: %(default)s)')
    parser.add_argument('--dpi', type=int, default=120, help='resolution (default: %(default)s)')
    return parser


def draw(data: dataset.Demonstrations, indices, dpi: int = 120) -> Figure:
    """Return a figure with one top-view panel per trajectory index."""
    cols = min(3, len(indices))
    rows = math.ceil(len(indices) / cols)
    fig = Figure(figsize=(4.2 * cols, 4.0 * rows), dpi=dpi, layout='constrained')
    FigureCanvasAgg(fig)
    boids, boid_mask = data.boid_states()
    obstacles = data.obstacle_slice
    comfort = float(data.params.get('boids', {}).get('size', 0.0))
    for panel, b in enumerate(indices):
        ax = fig.add_subplot(rows, cols, panel + 1)
        for n in np.flatnonzero(boid_mask[b]):
            path = boids[b, :, n, :2]
            line, = ax.plot(path[:, 0], path[:, 1], lw=1.2)
            ax.plot(*path[0], 'o', ms=3.5, color=line.get_color())
            heading = math.degrees(math.atan2(*(path[-1] - path[-2])[::-1])) - 90.0
            ax.plot(*path[-1], marker=(3, 0, heading), ms=6, color=line.get_color())
        for e in range(obstacles.start, obstacles.stop):
            centre, radius = data.states[b, 0, e, :2], float(data.radii[b, e])
            ax.add_patch(Circle(centre, radius, color='0.55', alpha=0.6, lw=0))
            if comfort > 0:
                ax.add_patch(Circle(centre, radius + comfort, fill=False, ls='--', lw=0.8,
                                    color='0.45'))
        goal = data.states[b, 0, 0, :2]
        ax.plot(*goal, '*', color='crimson', ms=14, label='goal')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_title(f'trajectory {b}: {int(data.n_boids[b])} boids, '
                     f'{boids.shape[1]} steps', fontsize=9)
        ax.set_xlabel('x')
        ax.set_ylabel('y')
    fig.suptitle(f'Boids demonstrations (dt = {data.dt:g} s, seed {data.seed})', fontsize=10)
    return fig


def main(argv=None) -> int:
    """Entry point of ``ros2 run boids_expert plot``; returns the exit status."""
    tmp = None
    try:
        args = _build_parser().parse_args(argv)
        if args.count < 1:
            raise UsageError(f'--count must be >= 1, got {args.count}')
        out = args.out if args.out is not None else args.file.with_suffix('.png')
        if out.suffix.lower() != '.png':
            raise UsageError(f'--out must end in .png, got {out}')
        data = dataset.load(args.file)
        total = data.states.shape[0]
        if not 0 <= args.first < total:
            raise UsageError(f'--first must lie in [0, {total - 1}], got {args.first}')
        indices = list(range(args.first, min(args.first + args.count, total)))
        tmp = dataset.open_atomic(out)
        fig = draw(data, indices, dpi=args.dpi)
        fig.savefig(tmp, format='png')
        dataset.commit_atomic(tmp, out)
        tmp = None
    except UsageError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f'error: {one_line(exc)}', file=sys.stderr)
        return 1
    finally:
        if tmp is not None:
            dataset.discard(tmp)
    print(f'wrote {out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
