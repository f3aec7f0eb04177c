"""
How well each neighbour tracker follows synthetic tracks, and what its switching rate trades.

    python benchmarks/bench_tracker.py [--seeds 2000:2200] [--sigmas 0.4,0.8] \
        [--json benchmarks/tracker.json]

For each noise sigma, track (hovering, constant velocity, turning, stopping; see
``swarm_sim.core.tracks``) and filter (``cv``: today's constant-velocity Kalman filter;
``imm``: the interacting multiple model filter), over the seeds:

- ``rmse_m``: the 2-D position error's root mean square from 2 s on (``rmse_early_m``: the
  first 3 s);
- ``std_5s_m``: the mean position std the filter reports 5 s into the track (per axis);
- ``nees_pos``: the position NEES (2 dof), its mean from 2 s on, and the share of ticks whose
  mean over the seeds lies below and above the chi-square 95 % band.

Then the trade-off behind ``SWITCH_RATE`` at sigma 0.8: per rate, a hovering neighbour's
std at 5 s against the turning track's share of overconfident ticks and the stopping track's
error. The filter's constants were chosen on seeds 0-39 and 1000-1199; the default seeds
(2000-2199) and the tests' (100-139) were not used for any choice.
"""

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np
from tqdm import tqdm


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'swarm_sim'))

from swarm_sim.core import perception  # noqa: E402
from swarm_sim.core.tracks import chi_square_band, KINDS, score_filter  # noqa: E402


RATES = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)


def summarise(score, seeds):
    t = score['t']
    late, early = t >= 2.0, t < 3.0
    low, high = chi_square_band(2 * seeds) / seeds
    nees = score['nees_pos'][late]
    return {
        'rmse_m': float(np.sqrt(np.mean(score['rmse'][late] ** 2))),
        'rmse_early_m': float(np.sqrt(np.mean(score['rmse'][early] ** 2))),
        'std_5s_m': float(score['std'][int(np.argmin(np.abs(t - 5.0)))]),
        'nees_pos': {'mean': float(nees.mean()), 'band': [float(low), float(high)],
                     'share_below': float(np.mean(nees < low)),
                     'share_above': float(np.mean(nees > high))},
    }


def parse_seeds(text):
    """Return the seeds ``START:STOP`` as a range (an argparse type; the benchmarks share it)."""
    try:
        start, stop = (int(x) for x in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'wants START:STOP (for example 2000:2200), got {text!r}') from None
    if stop <= start:
        raise argparse.ArgumentTypeError(f'{text}: STOP must be larger than START')
    return range(start, stop)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seeds', default='2000:2200', type=parse_seeds,
                        help='noise seeds START:STOP (default 2000:2200, held out)')
    parser.add_argument('--sigmas', default='0.4,0.8',
                        help='comma-separated observation noise sigmas [m] (default 0.4,0.8)')
    parser.add_argument('--json', type=Path, help='write the figures to this file')
    args = parser.parse_args(argv)
    try:
        sigmas = [float(s) for s in args.sigmas.split(',')]
    except ValueError:
        sys.exit(f'bench_tracker: --sigmas wants numbers like 0.4,0.8, got {args.sigmas!r}')
    seeds = args.seeds
    out = {'date': time.strftime('%Y-%m-%d'), 'seeds': [seeds.start, seeds.stop],
           'constants': {name: getattr(perception, name) for name in
                         ('ACCEL_SIGMA', 'STEADY_SIGMA', 'HOVER_SPEED_SIGMA', 'SWITCH_RATE')},
           'tracks': {}, 'switch_rate_tradeoff': []}
    jobs = [(s, k, m) for s in sigmas for k in KINDS for m in ('cv', 'imm')]
    for sigma, kind, motion in tqdm(jobs, desc='tracks', unit='track'):
        score = score_filter(kind, sigma, seeds, motion=motion)
        out['tracks'].setdefault(f'{sigma:g}', {}).setdefault(kind, {})[motion] = \
            summarise(score, len(seeds))
    default_rate = perception.SWITCH_RATE
    try:
        for rate in tqdm(RATES, desc='switch rates', unit='rate'):
            perception.SWITCH_RATE = rate
            row = {'switch_rate': rate}
            for kind in ('hovering', 'turning', 'stopping'):
                row[kind] = summarise(score_filter(kind, 0.8, seeds, motion='imm'), len(seeds))
            out['switch_rate_tradeoff'].append(row)
    finally:
        perception.SWITCH_RATE = default_rate
    print_tables(out)
    if args.json:
        from swarm_sim.tools.run_output import _atomic_write

        args.json.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=1)))
        print(f'wrote {args.json}')


def print_tables(out):
    print(f"seeds {out['seeds'][0]}-{out['seeds'][1] - 1}")
    print('| sigma | track | filter | RMSE [m] | first 3 s [m] | std at 5 s [m] '
          '| position NEES (band) | ticks above band |')
    print('|---|---|---|---|---|---|---|---|')
    for sigma, kinds in out['tracks'].items():
        for kind, motions in kinds.items():
            for motion, r in motions.items():
                n = r['nees_pos']
                print(f"| {sigma} | {kind} | {motion} | {r['rmse_m']:.3f} | "
                      f"{r['rmse_early_m']:.3f} | {r['std_5s_m']:.3f} | {n['mean']:.2f} "
                      f"({n['band'][0]:.2f}-{n['band'][1]:.2f}) | {n['share_above']:.0%} |")
    print('\nsigma 0.8, imm: the switching rate')
    print('| rate [1/s] | hovering std at 5 s [m] | turning: ticks above band '
          '| stopping RMSE [m] |')
    print('|---|---|---|---|')
    for row in out['switch_rate_tradeoff']:
        print(f"| {row['switch_rate']:g} | {row['hovering']['std_5s_m']:.3f} | "
              f"{row['turning']['nees_pos']['share_above']:.0%} | "
              f"{row['stopping']['rmse_m']:.3f} |")


if __name__ == '__main__':
    main()
