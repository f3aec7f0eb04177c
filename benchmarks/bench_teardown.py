"""Consecutive process-per-node flights: does any hang at exit or leave its run folder incomplete?

Each run is ``ros2 run swarm_sim swarm_up --drones N --duration D`` (one process per node,
lockstep), started as a user would, one after the other. Per run it records the exit code, the
wall time, whether it hung (no exit within ``--hang-after`` seconds: it is then killed), whether
the run folder is complete (``summary.json`` with ``completed: true``, ``states.npz`` with every
step, ``trajectory.png``), the teardown warnings swarm_up printed (a step that ran past its
deadline), and the node processes left behind once it exited.

    python benchmarks/bench_teardown.py --runs 10 --drones 10 --json benchmarks/teardown.json
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from fault_flights import pgrep  # noqa: E402


def fly(out, drones, duration, hang_after):
    """Run one flight into ``out``; return its row (JSON-ready)."""
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--drones',
               str(drones), '--duration', str(duration), '--output', str(out)]
    start = time.monotonic()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True)
    try:
        _, stderr = process.communicate(timeout=hang_after)
        hung = False
    except subprocess.TimeoutExpired:
        hung = True
        os.killpg(process.pid, 9)
        _, stderr = process.communicate()
    wall = time.monotonic() - start
    time.sleep(0.5)   # what swarm_up's stop left (it waits for its children before it exits)
    left = pgrep('--ros-args -r __ns:=')
    for pid in left:
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
    summary_path = out / 'summary.json'
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    steps = round(duration * 40) + 1
    complete = bool(summary and summary.get('completed')
                    and (out / 'trajectory.png').exists() and (out / 'states.npz').exists()
                    and np.load(out / 'states.npz')['position'].shape[0] == steps)
    return {'exit_code': process.returncode, 'hung': hung, 'wall_s': round(wall, 2),
            'complete_run_folder': complete,
            'start_wait_s': summary.get('start_wait_s') if summary else None,
            'late_inputs': summary.get('late_inputs') if summary else None,
            'drones_at_goal': summary.get('drones_at_goal') if summary else None,
            'teardown_warnings': [line for line in stderr.splitlines()
                                  if 'did not finish within' in line],
            'processes_left': len(left)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='\n'.join(__doc__.splitlines()[1:]))
    parser.add_argument('--runs', type=int, default=10, help='consecutive flights')
    parser.add_argument('--drones', type=int, default=10, help='drones per flight')
    parser.add_argument('--duration', type=float, default=4.0, help='sim seconds per flight')
    parser.add_argument('--hang-after', type=float, default=600.0,
                        help='a flight that has not exited after this long [s] hung')
    parser.add_argument('--json', type=Path, help='write the results here')
    args = parser.parse_args(argv)
    if args.runs < 1 or args.drones < 1 or not args.duration > 0:
        parser.error('--runs and --drones must be at least 1, --duration positive')
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for k in range(args.runs):
            rows.append(fly(Path(scratch) / f'run{k}', args.drones, args.duration,
                            args.hang_after))
            print(f'run {k + 1}/{args.runs}: {json.dumps(rows[-1])}', flush=True)
    walls = [r['wall_s'] for r in rows]
    summary = {'runs': len(rows), 'hangs': sum(r['hung'] for r in rows),
               'exit_codes': sorted({r['exit_code'] for r in rows}),
               'complete_run_folders': sum(r['complete_run_folder'] for r in rows),
               'teardown_warnings': sum(len(r['teardown_warnings']) for r in rows),
               'processes_left': sum(r['processes_left'] for r in rows),
               'wall_s': {'median': statistics.median(walls), 'min': min(walls),
                          'max': max(walls)}}
    results = {'drones': args.drones, 'duration_s': args.duration, 'summary': summary,
               'runs': rows}
    print(json.dumps(summary))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + '\n')
    return 0 if summary['hangs'] == 0 and summary['complete_run_folders'] == len(rows) else 1


if __name__ == '__main__':
    sys.exit(main())
