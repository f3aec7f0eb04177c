"""Real-time factor of the ROS graph in lockstep (medians of repeated runs, min and max).

Two cases, each run in a fresh process:

- ``hover``: the simulator and N PID nodes composed on one executor, no controllers (issue 4:
  the sim <-> PID lockstep handshake with physics and PID, nothing else);
- ``swarm``: the whole graph through ``swarm_up`` (sim, metrics, and per drone relay,
  controller, PID), composed in one process or one process per node;
- ``realtime``: the whole graph composed, real-time clock: the latency from the simulator's
  publication of a state to each drone's motor command for it, the tick rate the simulator
  sustains, PID periods missed (a tick more than 1.5 periods after the previous one).

Reports the real-time factor (sim time / wall time of the episode), CPU seconds per simulated
second of every process involved, and the peak resident memory of the largest process.

    python benchmarks/bench_graph.py hover --drones 1 5 20
    python benchmarks/bench_graph.py swarm --drones 5 10 20 --mode composed processes
"""

import argparse
import json
import os
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import tempfile
import time


def hover_worker(n, duration, executor_kind):
    """Compose sim + N PIDs, hover for ``duration`` sim seconds; print one JSON line."""
    import rclpy
    from rclpy.parameter import Parameter

    from swarm_sim.ros.lifecycle import make_executor
    from swarm_sim.ros.nodes.pid_node import PidNode
    from swarm_sim.ros.nodes.sim_node import SimNode

    rclpy.init()
    sim = SimNode(parameter_overrides=[
        Parameter('scenario', value='deployment'), Parameter('n_drones', value=n),
        Parameter('duration_s', value=float(duration))])
    pids = [PidNode(namespace=f'/drone{i}', parameter_overrides=[
        Parameter('wait_for_controller', value=False)]) for i in range(n)]
    executor = make_executor(executor_kind)
    for node in (sim, *pids):
        executor.add_node(node)
    while sim.step == 0:
        executor.spin_once(timeout_sec=0.05)
    start_step, start = sim.step, time.perf_counter()
    cpu0 = time.process_time()
    while not sim.finished:
        executor.spin_once(timeout_sec=0.05)
    wall = time.perf_counter() - start
    sim_time = (sim.step - start_step) / sim.scenario.pid_hz
    print(json.dumps({'rtf': sim_time / wall, 'cpu_per_sim_s': (time.process_time() - cpu0)
                      / sim_time, 'late_inputs': int(sim.late_inputs.sum())}))
    for node in (sim, *pids):
        node.destroy_node()
    rclpy.shutdown()


def realtime_worker(n, duration, executor_kind):
    """Compose the whole graph in real-time mode; print latency and timing as one JSON line."""
    import numpy as np
    import rclpy

    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.ros.lifecycle import make_executor
    from swarm_sim.tools.bringup import ComposedGraph, plan_graph

    rclpy.init()
    path = scenario_path('deployment')
    scenario = load_scenario(path, {'n_drones': n, 'clock': 'realtime', 'duration_s': duration})
    specs = plan_graph(path, scenario, EpisodeSpec(controller='gnn'))
    # No recorder in this process: the simulator waits for relays and metrics only.
    specs[0] = type(specs[0])(**{**specs[0].__dict__, 'params': tuple(
        (k, n + 1 if k == 'min_state_subscribers' else v) for k, v in specs[0].params)})
    executor = make_executor(executor_kind)
    graph = ComposedGraph(specs, executor)
    graph.start()
    sim = next(node for spec, node in graph.nodes.items() if spec.executable == 'sim_node')
    while not sim.finished:
        executor.spin_once(timeout_sec=0.05)
    latency = np.array(sim.latencies) * 1e3
    intervals = np.array(sim.tick_intervals)
    period = 1.0 / scenario.pid_hz
    print(json.dumps({
        'latency_ms_median': float(np.median(latency)),
        'latency_ms_p99': float(np.percentile(latency, 99)),
        'missed_periods': int((intervals > 1.5 * period).sum()),
        'tick_hz': float(1.0 / intervals.mean()), 'late_inputs': int(sim.late_inputs.sum())}))
    graph.stop()
    rclpy.shutdown()


def run_realtime(n, duration, executor_kind):
    out = subprocess.run([sys.executable, __file__, '_realtime', str(n), str(duration),
                          executor_kind], capture_output=True, text=True, timeout=1800)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_hover(n, duration, executor_kind):
    out = subprocess.run([sys.executable, __file__, '_hover', str(n), str(duration),
                          executor_kind], capture_output=True, text=True, timeout=1800)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return result


def run_swarm(n, mode, controller, duration, executor_kind):
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, '-m', 'swarm_sim.tools.swarm_up', '--quiet', '--drones', str(n),
                   '--controller', controller, '--duration', str(duration), '--executor',
                   executor_kind, '--output', tmp]
        if mode == 'composed':
            command.append('--compose')
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if out.returncode:
            raise RuntimeError(out.stderr[-2000:])
        summary = json.loads((Path(tmp) / 'summary.json').read_text())
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    # rtf: from step 1 on (swarm_up's real_time_factor); step 0, the start handshake (DDS
    # discovery), is start_wait_s.
    return {'rtf': summary['real_time_factor'], 'start_wait_s': summary['start_wait_s'],
            'cpu_per_sim_s': cpu / summary['sim_time_s'],
            'late_inputs': summary['late_inputs'], 'peak_rss_mb': after.ru_maxrss / 1024,
            'collisions': summary['collisions']}


def stats(values):
    """Return median, min and max of ``values``."""
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values)}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ('_hover', '_realtime'):
        worker = hover_worker if argv[0] == '_hover' else realtime_worker
        worker(int(argv[1]), float(argv[2]), argv[3])
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('case', choices=('hover', 'swarm', 'realtime'))
    parser.add_argument('--drones', nargs='+', type=int, default=[1, 5, 20])
    parser.add_argument('--mode', nargs='+', choices=('composed', 'processes'),
                        default=['composed'], help='swarm: how the nodes run')
    parser.add_argument('--controller', default='gnn', choices=('gnn', 'boids'))
    parser.add_argument('--duration', type=float, default=12.0, help='sim seconds per run')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--executor', default='events', choices=('events', 'single'))
    parser.add_argument('--json', type=Path, help='append the results to this JSON file')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    results = []
    if args.case == 'realtime':
        for n in args.drones:
            runs = [run_realtime(n, args.duration, args.executor) for _ in range(args.repeats)]
            entry = {'case': 'realtime', 'mode': 'composed', 'drones': n,
                     'executor': args.executor, 'controller': 'gnn', 'repeats': args.repeats,
                     **{k: stats([r[k] for r in runs]) for k in runs[0]}}
            results.append(entry)
            print(f'realtime  composed  N={n:3d}: odom->rpm latency median '
                  f'{entry["latency_ms_median"]["median"]:.2f} ms, p99 '
                  f'{entry["latency_ms_p99"]["median"]:.2f} ms, ticks at '
                  f'{entry["tick_hz"]["median"]:.1f} Hz, missed periods '
                  f'{entry["missed_periods"]["max"]}, late inputs '
                  f'{entry["late_inputs"]["max"]}', flush=True)
    for mode in (args.mode if args.case == 'swarm' else ['composed'] if args.case == 'hover'
                 else []):
        for n in args.drones:
            runs = [run_hover(n, args.duration, args.executor) if args.case == 'hover' else
                    run_swarm(n, mode, args.controller, args.duration, args.executor)
                    for _ in range(args.repeats)]
            entry = {'case': args.case, 'mode': mode, 'drones': n, 'executor': args.executor,
                     'controller': args.controller if args.case == 'swarm' else None,
                     'repeats': args.repeats, 'duration_s': args.duration,
                     'rtf': stats([r['rtf'] for r in runs]),
                     **({'start_wait_s': stats([r['start_wait_s'] or 0.0 for r in runs])}
                        if args.case == 'swarm' else {}),
                     'cpu_per_sim_s': stats([r['cpu_per_sim_s'] for r in runs]),
                     'peak_rss_mb': max(r['peak_rss_mb'] for r in runs),
                     'late_inputs': max(r['late_inputs'] for r in runs)}
            results.append(entry)
            rtf = entry['rtf']
            print(f'{args.case:6s} {mode:9s} N={n:3d}: {rtf["median"]:6.1f}x real time '
                  f'(min {rtf["min"]:.1f}, max {rtf["max"]:.1f}), '
                  f'{entry["cpu_per_sim_s"]["median"]:.2f} CPU s per sim s, '
                  f'peak RSS {entry["peak_rss_mb"]:.0f} MB', flush=True)
    if args.json:
        existing = json.loads(args.json.read_text()) if args.json.exists() else []
        args.json.write_text(json.dumps(existing + results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
