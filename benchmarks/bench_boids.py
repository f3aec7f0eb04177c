"""
Benchmark of the Boids demonstration generator, end to end (process start to file on disk).

    python benchmarks/bench_boids.py [--repeats 5] [--large-repeats 3] [--json out.json]

Cases (budgets from the boids_expert issue):
  thesis  2048 trajectories x 35 steps, 5 boids   budget 5 s
  large   50,000 trajectories x 60 steps, 10 boids budget 120 s and 2 GB peak memory

Each run is a fresh ``python -m boids_expert.generate`` process writing to a temporary
directory; wall time and the child's peak resident memory (from wait4) are recorded, and the
median, min and max over the runs are printed.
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


ROOT = Path(__file__).resolve().parents[1]
CASES = [
    dict(name='thesis', trajectories=2048, steps=35, boids=5, budget_s=5.0, budget_mb=2048),
    dict(name='large', trajectories=50_000, steps=60, boids=10, budget_s=120.0, budget_mb=2048),
]


def run_once(case, workdir):
    out = Path(workdir) / f'{case["name"]}.npz'
    cmd = [sys.executable, '-m', 'boids_expert.generate', '--out', str(out), '--quiet',
           '--trajectories', str(case['trajectories']), '--steps', str(case['steps']),
           '--min-agents', str(case['boids']), '--max-agents', str(case['boids']),
           '--seed', '0']
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(ROOT / 'src' / 'boids_expert')] + [p for p in [env.get('PYTHONPATH')] if p])
    with tempfile.TemporaryFile() as errfile:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stderr=errfile)
        _, status, usage = os.wait4(proc.pid, 0)  # per-child peak memory, unlike getrusage
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        errfile.seek(0)
        err = errfile.read().decode(errors='replace')
    if proc.returncode != 0:
        raise RuntimeError(f'{case["name"]} failed ({proc.returncode}): {err.strip()}')
    size_mb = out.stat().st_size / 2**20
    out.unlink()
    return wall, usage.ru_maxrss / 1024.0, size_mb  # ru_maxrss is in KiB on Linux


def summary(values):
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--repeats', type=int, default=5, help='runs of the thesis case')
    parser.add_argument('--large-repeats', type=int, default=3, help='runs of the large case')
    parser.add_argument('--only', choices=[c['name'] for c in CASES], help='run one case')
    parser.add_argument('--json', type=Path, help='also write the results to this JSON file')
    args = parser.parse_args(argv)

    results = {'python': platform.python_version(), 'machine': platform.machine(),
               'cpus': os.cpu_count(), 'cases': []}
    with tempfile.TemporaryDirectory(prefix='bench_boids_') as workdir:
        for case in CASES:
            if args.only and case['name'] != args.only:
                continue
            repeats = args.repeats if case['name'] == 'thesis' else args.large_repeats
            runs = [run_once(case, workdir) for _ in range(repeats)]
            wall = summary([r[0] for r in runs])
            rss = summary([r[1] for r in runs])
            ok = wall['median'] <= case['budget_s'] and rss['max'] <= case['budget_mb']
            results['cases'].append(dict(case, runs=repeats, wall_s=wall, peak_rss_mb=rss,
                                         file_mb=runs[0][2], within_budget=ok))
            print(f'{case["name"]:>6}: {case["trajectories"]} x {case["steps"]} x '
                  f'{case["boids"]} boids, {repeats} runs: wall median {wall["median"]:.2f} s '
                  f'(min {wall["min"]:.2f}, max {wall["max"]:.2f}; budget {case["budget_s"]:g}'
                  f' s), peak RSS median {rss["median"]:.0f} MB (min {rss["min"]:.0f}, max '
                  f'{rss["max"]:.0f}; budget {case["budget_mb"]} MB), file '
                  f'{runs[0][2]:.0f} MB -> {"OK" if ok else "OVER BUDGET"}', flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + '\n')
    return 0 if all(c['within_budget'] for c in results['cases']) else 1


if __name__ == '__main__':
    sys.exit(main())
