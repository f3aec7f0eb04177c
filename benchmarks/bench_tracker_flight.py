"""
How well the neighbour trackers know the swarm in a real noisy flight, and why no tuning helps.

    python benchmarks/bench_tracker_flight.py [--seeds 1200:1220] [--sigma 0.8] \
        [--model gnn_robust] [--workers 2] [--json benchmarks/tracker_flight.json]

Flies the deployment scenario in-process (the model, each controller's filter at the noise's
sigma, the shield as shipped) and compares, on every controller tick from 2 s on, what each
drone's filter believes of every neighbour with the truth:

- ``rmse_m``: the position error's root mean square per axis, ``std_m`` the std the filter
  reports (root mean variance), ``nees``: the mean normalised squared error per axis (1 when
  the reported std can be trusted), ``beyond_3std``: the share of errors beyond three reported
  stds (0.27 % for a Gaussian), and the same for the velocity;
- ``accel_rms``: the drones' true acceleration per axis, from their velocities at the
  controller's rate (what the filters' process noise models).

Then, from that acceleration, the steady state of a constant-velocity Kalman filter at the
controller's rate (the Riccati equation, no flight): the position std it settles at for a range
of process noises. The filter's own velocity measurement (sigma per tick) caps what any
process model buys in flight. Seeds 1200-1219 were not used for any choice.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import sys
import time

from bench_tracker import parse_seeds  # this folder is the script's first sys.path entry
import numpy as np
from tqdm import tqdm


MOTIONS = ('cv', 'imm')
PROCESS_NOISES = (0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0)   # [m/s^1.5] for the Riccati table
_WORKER = {}


class _Probe:
    """Wraps a policy: pairs each drone's filtered view (command) with the truth (see_truth).

    The episode asks every drone once per tick, so the calls count the ticks; rows are kept
    from tick ``skip_ticks`` on.
    """

    uses_uncertainty = True   # it reads the filter's std of each neighbour

    def __init__(self, policy, skip_ticks):
        self.policy = policy
        self.skip_ticks = skip_ticks
        self.truth = None
        self.calls = 0
        self.rows = []   # (2, K, 4): error and reported std of x, y, vx, vy

    def see_truth(self, **inputs):
        self.truth = inputs['others']

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                others_std=None):
        tick = self.calls // (others.shape[1] + 1)
        self.calls += 1
        if tick >= self.skip_ticks:
            error = others[0] - self.truth[0]                     # (K, 4): x, y, vx, vy
            std = np.repeat(others_std[0], 2, axis=1)             # (K, 4): as both axes
            self.rows.append(np.stack([error, std]))
        return self.policy.command(own, others, others_mask, goal, obstacles, obstacle_radii,
                                   others_std=others_std)


def _init(model):
    import torch

    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    _WORKER['policy'] = policy_factory('gnn')(model)


def _fly(task):
    from swarm_sim.core.episode import fly
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import noisy_spec

    motion, sigma, seed = task
    scenario = load_scenario(scenario_path('deployment'), {'seed': seed})
    skip = round(2.0 * scenario.ctrl_hz)   # from 2 s on: the tracks have settled
    probe = _Probe(_WORKER['policy'], skip)
    result = fly(scenario, probe, noisy_spec(sigma, motion, SafetyParams()))
    every = scenario.pid_steps_per_ctrl
    v = result.velocity[::every, :, :2]
    accel = np.diff(v, axis=0) * scenario.ctrl_hz
    accel = accel[skip:]
    rows = np.concatenate(probe.rows, axis=1)   # (2, rows, 4)
    return motion, rows, accel.reshape(-1, 2)


def steady_std(accel_sigma, sigma, dt):
    """Return the (position, velocity) std [m, m/s] a CV filter settles at (Riccati)."""
    f = np.array([[1.0, dt], [0.0, 1.0]])
    q = accel_sigma ** 2 * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    r = np.eye(2) * sigma ** 2
    p = r.copy()
    for _ in range(2000):
        pp = f @ p @ f.T + q
        p = pp - pp @ np.linalg.inv(pp + r) @ pp
    return float(np.sqrt(p[0, 0])), float(np.sqrt(p[1, 1]))


def summary(rows):
    error, std = rows
    out = {}
    for name, cols in (('position', slice(0, 2)), ('velocity', slice(2, 4))):
        e, s = error[:, cols], std[:, cols]
        out[name] = {'rmse': float(np.sqrt(np.mean(e ** 2))),
                     'std': float(np.sqrt(np.mean(s ** 2))),
                     'nees': float(np.mean(e ** 2 / s ** 2)),
                     'beyond_3std': float(np.mean(np.abs(e) > 3 * s))}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seeds', default='1200:1220', type=parse_seeds,
                        help='deployment seeds START:STOP (default 1200:1220)')
    parser.add_argument('--sigma', type=float, default=0.8, help='noise sigma [m, m/s]')
    parser.add_argument('--model', default='gnn_robust', help='GNN checkpoint name or path')
    parser.add_argument('--workers', type=int, default=2, help='worker processes')
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    if not 0 < args.sigma <= 2:
        parser.error(f'--sigma {args.sigma}: give a noise sigma in (0, 2]')
    tasks = [(m, args.sigma, s) for m in MOTIONS for s in args.seeds]
    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(args.model,)) as pool:
        flown = list(tqdm(pool.map(_fly, tasks), total=len(tasks), unit='flight'))
    figures = {}
    for motion in MOTIONS:
        rows = np.concatenate([r for m, r, _ in flown if m == motion], axis=1)
        accel = np.concatenate([a for m, _, a in flown if m == motion])
        figures[motion] = {**summary(rows), 'accel_rms': float(np.sqrt(np.mean(accel ** 2))),
                           'ticks': int(rows.shape[1])}
    dt = 0.2   # the deployment scenario's controller period (5 Hz)
    riccati = [{'accel_sigma': q, **dict(zip(('position_std', 'velocity_std'),
                                            steady_std(q, args.sigma, dt), strict=True))}
               for q in PROCESS_NOISES]
    print(f'{args.model}, sigma {args.sigma:g}, deployment seeds {args.seeds.start}-'
          f'{args.seeds.stop - 1} ({time.perf_counter() - started:.0f} s), from 2 s on, per axis')
    print('| filter | position RMSE | reported std | NEES | beyond 3 std | velocity RMSE | '
          'reported std | NEES | true acceleration RMS |')
    print('|---|---|---|---|---|---|---|---|---|')
    for motion, f in figures.items():
        p, v = f['position'], f['velocity']
        print(f"| {motion} | {p['rmse']:.3f} m | {p['std']:.3f} m | {p['nees']:.2f} | "
              f"{100 * p['beyond_3std']:.2f} % | {v['rmse']:.3f} m/s | {v['std']:.3f} m/s | "
              f"{v['nees']:.2f} | {f['accel_rms']:.2f} m/s^2 |")
    print(f'Steady state of a constant-velocity filter at {1 / dt:g} Hz, sigma {args.sigma:g}:')
    for row in riccati:
        print(f"  process noise {row['accel_sigma']:4.1f} m/s^1.5: position std "
              f"{row['position_std']:.3f} m, velocity std {row['velocity_std']:.3f} m/s")
    if args.json:
        from swarm_sim.tools.run_output import _atomic_write

        out = {'date': time.strftime('%Y-%m-%d'), 'model': args.model, 'sigma': args.sigma,
               'seeds': [args.seeds.start, args.seeds.stop], 'flight': figures,
               'riccati': riccati}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=1)))
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
