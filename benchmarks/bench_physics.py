"""Throughput of the swarm physics + PID core without ROS, in drone-steps per second.

One drone-step is one drone advanced by one physics step (240 Hz).  The loop is the one the
simulator node runs: every PID period (40 Hz, 6 physics steps) read the state, compute the
rotor speeds of all drones with the vectorised PID, then step the physics 6 times.  Drones
start in the thesis layout at 0.5 m and fly a constant 0.3 m/s formation velocity (no
contacts), with the deployment scenario's sphere in the world.

Usage: python benchmarks/bench_physics.py [--json OUT] [--sizes 1 10 50 100] [--runs 7]
"""

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import time

import numpy as np


sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'swarm_sim'))

from swarm_sim.core.physics import SwarmPhysics  # noqa: E402
from swarm_sim.core.pid import VelocityPid  # noqa: E402
from swarm_sim.core.scenario import default_start_positions, Obstacle, PhysicsOptions  # noqa: E402


PHYSICS_HZ, PID_HZ, ALTITUDE = 240, 40, 0.5
SUBSTEPS = PHYSICS_HZ // PID_HZ


def build(n, effects):
    xy = np.array(default_start_positions(n))
    start = np.column_stack([xy, np.full(n, ALTITUDE)])
    options = PhysicsOptions(True, True, True) if effects else PhysicsOptions()
    sim = SwarmPhysics(start, [Obstacle('sphere', (1.5, 1.5, ALTITUDE), 0.5)], PHYSICS_HZ,
                       options)
    return sim, VelocityPid(n, pid_hz=PID_HZ), np.tile([0.3, 0.0], (n, 1))


def run_once(n, seconds, effects):
    """Return drone-steps/s of one timed run and the time split [s] of its parts."""
    sim, pid, velocity = build(n, effects)
    try:
        for _ in range(10):  # warm-up: caches, first allocations
            sim.step(pid.compute(sim.state(), velocity, ALTITUDE), SUBSTEPS)
        pid_steps = int(seconds * PID_HZ)
        split = {'state': 0.0, 'pid': 0.0, 'physics': 0.0}
        clock = time.perf_counter
        start = clock()
        for _ in range(pid_steps):
            t0 = clock()
            state = sim.state()
            t1 = clock()
            rpm = pid.compute(state, velocity, ALTITUDE)
            t2 = clock()
            sim.step(rpm, SUBSTEPS)
            t3 = clock()
            split['state'] += t1 - t0
            split['pid'] += t2 - t1
            split['physics'] += t3 - t2
        wall = clock() - start
        assert sim.active_contacts() == (), 'benchmark drones collided'
        return n * pid_steps * SUBSTEPS / wall, wall, split
    finally:
        sim.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', type=Path, help='write the results to this file')
    parser.add_argument('--sizes', type=int, nargs='+', default=[1, 10, 50, 100])
    parser.add_argument('--runs', type=int, default=7, help='timed runs per size')
    parser.add_argument('--seconds', type=float, default=2.0, help='sim time per run [s]')
    parser.add_argument('--effects', action='store_true',
                        help='switch drag, ground effect and downwash on')
    args = parser.parse_args(argv)

    rows = []
    print(f'physics {PHYSICS_HZ} Hz, PID {PID_HZ} Hz, {args.runs} runs x {args.seconds} s sim '
          f'time, effects {"on" if args.effects else "off"}')
    print(f'{"N":>4} {"median":>10} {"min":>10} {"max":>10}  {"us/step":>8} '
          f'{"us/drone-step":>13}  {"state":>5} {"pid":>5} {"phys":>5}')
    for n in args.sizes:
        runs = [run_once(n, args.seconds, args.effects) for _ in range(args.runs)]
        rates = [r[0] for r in runs]
        median = statistics.median(rates)
        walls = [r[1] for r in runs]
        split = {k: sum(r[2][k] for r in runs) / sum(walls) for k in runs[0][2]}
        per_step_us = 1e6 * n / median  # wall time of one physics step of the whole swarm
        row = {
            'n_drones': n, 'drone_steps_per_s': {'median': median, 'min': min(rates),
                                                 'max': max(rates), 'runs': rates},
            'us_per_physics_step': per_step_us, 'us_per_drone_step': per_step_us / n,
            'time_share': split,
        }
        rows.append(row)
        print(f'{n:>4} {median:>10,.0f} {min(rates):>10,.0f} {max(rates):>10,.0f}  '
              f'{per_step_us:>8.1f} {per_step_us / n:>13.2f}  '
              f'{split["state"]:>5.0%} {split["pid"]:>5.0%} {split["physics"]:>5.0%}')
    result = {
        'benchmark': 'swarm_sim physics + PID core, drone-steps per second',
        'physics_hz': PHYSICS_HZ, 'pid_hz': PID_HZ, 'effects': args.effects,
        'runs': args.runs, 'sim_seconds_per_run': args.seconds,
        'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                    'cpus': os.cpu_count(), 'numpy': np.__version__},
        'results': rows,
    }
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + '\n')
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
