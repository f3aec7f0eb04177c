"""Missed PID periods in real time, per way of running the graph: per node, per drone, composed.

Flies the deployment scenario with N drones through ``swarm_up --clock realtime`` one process
per node, one process per drone (``--per-drone``: each drone's relay, controller and PID in
one, as on real drones) and composed (``--compose``), and keeps from each run's summary the
simulator's missed periods (a tick over 1.5 PID periods after the previous one), the late
inputs, the time to every node ready and step 0, and whether every drone flew on its
controller::

    python benchmarks/bench_modes_realtime.py [--drones 5 20 50] [--repeats 1] [--seconds 8]
        [--per-drone-repeats 3] [--skip processes:50] [--json benchmarks/modes_realtime.json]

One process per node at 50 drones (152 processes) was not ready within 3 minutes on 2 cores
(``benchmarks/startup.json``): ``--skip MODE:N`` leaves such a point out. The JSON is written
after every run.
"""

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import tempfile
import time


MODES = {'processes': [], 'per-drone': ['--per-drone'], 'composed': ['--compose']}


def fly(n, mode, seconds):
    """Fly one real-time run; return its figures."""
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, '-m', 'swarm_sim.tools.swarm_up', '--quiet', '--drones',
                   str(n), '--clock', 'realtime', '--duration', str(seconds),
                   '--startup-timeout', str(60 + 6 * n), '--output', tmp, *MODES[mode]]
        started = time.monotonic()
        out = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        wall = time.monotonic() - started
        path = Path(tmp) / 'summary.json'
        if not path.exists():
            return {'drones': n, 'mode': mode, 'exit_code': out.returncode,
                    'failure': out.stderr.strip()[-500:]}
        summary = json.loads(path.read_text())
    sim = summary['diagnostics'].get('/sim', {})
    return {'drones': n, 'mode': mode, 'exit_code': out.returncode, 'wall_s': round(wall, 1),
            # the counter is absent from /sim's status until a period is missed
            'missed_periods': sim.get('missed periods', 0), 'late_inputs': summary['late_inputs'],
            'start_wait_s': summary['start_wait_s'],
            'ready_s': (summary.get('startup') or {}).get('ready_s'),
            'real_time_factor': summary['real_time_factor'],
            'completed': summary['completed'], 'failure': summary['failure'],
            'collisions': summary['collisions'], 'drones_at_goal': summary['drones_at_goal']}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--drones', type=int, nargs='+', default=[5, 20, 50])
    parser.add_argument('--modes', nargs='+', choices=tuple(MODES), default=list(MODES))
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--per-drone-repeats', type=int, default=3,
                        help='repeats of --per-drone at 20 drones (the issue asks a median of 3)')
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--skip', nargs='*', default=['processes:50'], metavar='MODE:N')
    parser.add_argument('--json', type=Path, default=None)
    args = parser.parse_args(argv)
    skip = {tuple(s.split(':')) for s in args.skip}
    data = {'benchmark': 'modes_realtime', 'date': time.strftime('%Y-%m-%d'),
            'machine': f'{os.cpu_count()} cores, {platform.processor() or platform.machine()}',
            'command': 'python benchmarks/bench_modes_realtime.py ' + ' '.join(
                argv if argv is not None else sys.argv[1:]), 'seconds': args.seconds, 'runs': []}
    for n in args.drones:
        for mode in args.modes:
            if (mode, str(n)) in skip:
                continue
            repeats = args.per_drone_repeats if (mode, n) == ('per-drone', 20) else args.repeats
            rows = []
            for _ in range(repeats):
                row = fly(n, mode, args.seconds)
                rows.append(row)
                data['runs'].append(row)
                if args.json:
                    args.json.write_text(json.dumps(data, indent=1) + '\n')
            missed = [r['missed_periods'] for r in rows if r.get('missed_periods') is not None]
            print(f"N = {n:3d} {mode:9s}: missed periods {missed} (median "
                  f"{statistics.median(missed) if missed else '-'}), late inputs "
                  f"{[r.get('late_inputs') for r in rows]}, ready "
                  f"{[r.get('ready_s') and round(r['ready_s'], 1) for r in rows]} s, completed "
                  f"{[r.get('completed') for r in rows]}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
