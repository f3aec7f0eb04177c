"""The swarm across hosts (network namespaces) and through a slow, lossy link, measured.

Variants, each flown ``--repeats`` times in real time (demo scenario, 5 drones, gnn_noise; the
simulator and metrics on host 0, drones 0-1 on host 1, 2-3 on host 2, drone 4 on host 3):

- ``clean``: plain links;
- ``impaired``: 50 ms delay and 10 % loss each way on host 3's link, every node of drone 4
  behind it (its PID closes the 40 Hz motor loop over the link);
- ``impaired_default_dds``: the same with drone 4's PID on host 0 (on board, with the body),
  only its relay and controller behind the link, Fast DDS's default timing;
- ``impaired_onboard``: the same with config/fastdds/lossy_links.xml (50 ms heartbeats).

Prints and writes JSON (drone 4 at goal, collisions, late inputs of drone 4, its final
distance) per run. Needs root and iproute2.

    sudo python benchmarks/bench_netns.py --repeats 3 --json benchmarks/results/netns.json
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import tempfile


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from netns import fly_across, Hosts, unavailable  # noqa: E402


SPREAD = [('/drone[01]/*', 1), ('/drone[23]/*', 2)]
VARIANTS = {
    'clean': (None, [*SPREAD, ('/drone4/*', 3)], False),
    'impaired': ((0.05, 0.1), [*SPREAD, ('/drone4/*', 3)], False),
    'impaired_default_dds': ((0.05, 0.1), [*SPREAD, ('/drone4/pid', 0), ('/drone4/*', 3)],
                             False),
    'impaired_onboard': ((0.05, 0.1), [*SPREAD, ('/drone4/pid', 0), ('/drone4/*', 3)], True),
}


def fly(hosts, out, placement, lossy):
    s, _ = fly_across(hosts, out, placement, lossy, clock='realtime')
    return {'drones_at_goal': s['drones_at_goal'], 'collisions': s['collisions'],
            'drone4_late_inputs': s['late_inputs_per_drone'][4],
            'drone4_final_distance_m': s['final_goal_distance_m'][4],
            'drone4_collisions': s['per_drone'][4]['collisions']}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--variants', nargs='+', default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument('--json', type=Path, default=None)
    args = parser.parse_args(argv)
    reason = unavailable()
    if reason:
        print(f'error: {reason}', file=sys.stderr)
        return 2
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants:
            impair, placement, lossy = VARIANTS[name]
            runs = []
            for r in range(args.repeats):
                with Hosts(4) as hosts:
                    if impair:
                        hosts.impair(3, *impair)
                    runs.append(fly(hosts, Path(tmp) / f'{name}{r}', placement, lossy))
                print(name, runs[-1], flush=True)
            results[name] = {'runs': runs, 'median_drone4_late_inputs': statistics.median(
                x['drone4_late_inputs'] for x in runs),
                'all_at_goal_no_collision': sum(x['drones_at_goal'] == 5 and
                                                x['collisions'] == 0 for x in runs)}
    print(json.dumps(results, indent=1))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
