"""Start-up of the swarm graph: time to ready per mode and size, and where the CPU goes.

Flies short lockstep episodes with ``swarm_up`` (one process per node, and composed) and keeps,
per flight, the summary's start-up figures: ``start_wait_s`` (from the bring-up's start to step
1: every relay, controller and PID ready, step 0 answered), ``startup.ready_s`` and who was last,
whether every drone flew on its controller, and the flight's real-time factor. One process per
node runs each node under a shell that reports its CPU time (``--prefix``), so the JSON also says
how many CPU seconds each kind of node spent over its life (most of it start-up in a short
episode)::

    python benchmarks/bench_startup.py --drones 5 20 50 --json benchmarks/startup.json
    python benchmarks/bench_startup.py --drones 20 --modes processes --repeats 3
    python benchmarks/bench_startup.py --drones 50 --modes processes --startup-timeout 180

The JSON is written after every flight (atomically), so an interrupted run keeps what it
measured.
"""

import argparse
import json
import os
from pathlib import Path
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


ROLE = re.compile(r'(?:drone\d+_)?(\w+?)\.log$')
# `times` prints the shell's own user and system time, then its children's: the node's.
CPU = re.compile(r'\d+m[\d.]+s \d+m[\d.]+s\n(\d+)m([\d.]+)s (\d+)m([\d.]+)s')


def cpu_by_role(log_dir):
    """Return {role: [CPU seconds of each process]} from the /usr/bin/time lines of the logs."""
    roles = {}
    for path in sorted(Path(log_dir).glob('*.log')):
        found = CPU.search(path.read_text(errors='replace'))
        if found:
            role = ROLE.search(path.name).group(1)
            minutes_user, user, minutes_sys, system = found.groups()
            roles.setdefault(role, []).append(
                60 * int(minutes_user) + float(user) + 60 * int(minutes_sys) + float(system))
    return roles


def fly(n, mode, duration, out, startup_timeout=None, clock='lockstep'):
    """Fly one episode; return its row."""
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(out), '--drones', str(n), '--duration', str(duration), '--clock', clock]
    if startup_timeout is not None:
        command += ['--startup-timeout', str(startup_timeout)]
    if mode == 'composed':
        command.append('--compose')
    else:
        # bash reports its child's CPU time once the node exited; it ignores the stop's SIGINT
        # and SIGTERM itself (/usr/bin/time dies at the SIGTERM of a slow stop, unprinted).
        command += ['--prefix', '*=bash -c \'trap "" INT TERM; "$@"; times\' cpu']
    started = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - started
    summary_path = Path(out) / 'summary.json'
    s = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    startup = s.get('startup') or {}
    cpu = cpu_by_role(Path(out) / 'logs') if mode == 'processes' else {}
    return {
        'drones': n, 'mode': mode, 'clock': clock, 'exit_code': result.returncode,
        'wall_s': round(wall, 2),
        'start_wait_s': s.get('start_wait_s'), 'ready_s': startup.get('ready_s'),
        'step0_s': startup.get('step0_s'), 'last_ready': startup.get('last_ready'),
        'not_ready': len(startup.get('not_ready', [])),
        'setup_s_max': startup.get('setup_s_max'),
        'every_drone_on_its_controller': bool(s) and not any(
            s['failsafe_s_per_drone'] + s['rotors_stopped_s_per_drone']),
        'completed': s.get('completed'), 'failure': s.get('failure'),
        'real_time_factor': s.get('real_time_factor'),
        'cpu_s_per_process': {role: round(statistics.mean(v), 2) for role, v in cpu.items()},
        'cpu_s_total': {role: round(sum(v), 1) for role, v in cpu.items()},
    }


def write_json(path, data):
    """Write ``data`` to ``path`` atomically (the run folder's writer)."""
    from swarm_sim.tools.run_output import _atomic_write

    _atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(data, indent=1)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--drones', type=int, nargs='+', default=[5, 20, 50])
    parser.add_argument('--modes', nargs='+', choices=('processes', 'composed'),
                        default=['processes', 'composed'])
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--duration', type=float, default=2.0,
                        help='episode length [s sim time]; start-up does not depend on it')
    parser.add_argument('--startup-timeout', type=float, default=None,
                        help="swarm_up's --startup-timeout; given, one process per node is tried "
                             'beyond 32 processes a core (N = 50: 180 tries what the 2026-12-22 '
                             'figures tried)')
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--json', type=Path, help='write the rows here (after every flight)')
    args = parser.parse_args(argv)
    rows, flown = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.drones:
            for mode in args.modes:
                for k in range(args.repeats):
                    out = Path(tmp) / f'{mode}{n}_{k}'
                    row = fly(n, mode, args.duration, out, args.startup_timeout, args.clock)
                    # Lockstep: the same flight whether one process per node or composed.
                    states = out / 'states.npz'
                    if states.exists():
                        flown[mode, n, k] = np.load(states)['position']
                    if args.clock == 'lockstep' and ('processes', n, k) in flown and \
                            ('composed', n, k) in flown:
                        row['identical_to_composed'] = bool(np.array_equal(
                            flown['processes', n, k], flown['composed', n, k]))
                    rows.append(row)
                    print(f"N={n:3d} {mode:9s} start-up {row['start_wait_s']} s, exit "
                          f"{row['exit_code']}, every drone on its controller "
                          f"{row['every_drone_on_its_controller']}, "
                          f"{row['real_time_factor'] or 0:.2f}x, CPU/process "
                          f"{row['cpu_s_per_process']}", file=sys.stderr, flush=True)
                    if args.json:
                        write_json(args.json, {
                            'machine': f'{os.cpu_count()} cores',
                            'date': time.strftime('%Y-%m-%d'),
                            'command': 'python benchmarks/bench_startup.py '
                                       + ' '.join(argv or sys.argv[1:]),
                            'rows': rows})
    return 0


if __name__ == '__main__':
    sys.exit(main())
