"""Soak: a swarm in real time for a long while, its memory and its timing watched.

Starts ``swarm_up`` (default 10 drones, gnn_noise, real time, one process per node) for
``--minutes`` of sim time, samples the resident memory of every node process every
``--every`` seconds from /proc, and at the end reads the run folder: the simulator's missed
PID periods and late inputs (its ``/diagnostics`` counters in summary.json), every node's
rejections, whether the summary was written. Writes a JSON with the samples and a PNG of the
memory curves (total and the largest node) over time.

    python benchmarks/bench_soak.py --minutes 30 --drones 10 --out benchmarks/results/soak
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time


def tree(pid):
    """Return the pids of ``pid``'s descendants (node processes), from /proc."""
    children = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                stat = Path(f'/proc/{entry}/stat').read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def rss_mib(pid):
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def name_of(pid):
    try:
        argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return '?'
    text = [a.decode() for a in argv if a]
    for i, arg in enumerate(text):
        if arg.startswith('__ns:=') and i + 2 < len(text) and text[i + 2].startswith('__node'):
            ns = arg[6:].rstrip('/')
            return f'{ns}/{text[i + 2][8:]}'
    return Path(text[1]).name if len(text) > 1 else (text[0] if text else '?')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=30.0, help='sim (= wall) minutes')
    parser.add_argument('--drones', type=int, default=10)
    parser.add_argument('--compose', action='store_true', help='one process for every node')
    parser.add_argument('--every', type=float, default=10.0, help='memory sample period [s]')
    parser.add_argument('--out', type=Path, default=Path('benchmarks/results/soak'))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    run = args.out / 'run'
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(run), '--clock', 'realtime', '--drones', str(args.drones), '--controller',
               'gnn', '--duration', str(args.minutes * 60), '--timeout',
               str(args.minutes * 60 + 300), *(['--compose'] if args.compose else [])]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    started = time.monotonic()
    samples = []   # (t [s], {node: RSS MiB})
    while process.poll() is None:
        t = time.monotonic() - started
        samples.append((t, {name_of(p): rss_mib(p) for p in tree(process.pid)}))
        print(f'{t:7.0f} s  total {sum(samples[-1][1].values()):7.1f} MiB in '
              f'{len(samples[-1][1])} processes', flush=True)
        deadline = time.monotonic() + args.every
        while process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
    stdout, stderr = process.communicate()
    summary_path = run / 'summary.json'
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    sim = summary.get('diagnostics', {}).get('/sim', {})
    # Memory over the second half against the first sample after start-up (1 min in).
    steady = [s for s in samples if s[0] >= 60.0]
    totals = [sum(m.values()) for _, m in steady]
    result = {
        'drones': args.drones, 'minutes': args.minutes, 'composed': args.compose,
        'exit_code': process.returncode, 'summary_written': summary_path.exists(),
        'completed': summary.get('completed'), 'sim_time_s': summary.get('sim_time_s'),
        'drones_at_goal': summary.get('drones_at_goal'),
        'collisions': summary.get('collisions'),
        'late_inputs': summary.get('late_inputs'),
        'missed_periods': sim.get('missed periods'),
        'rejected_messages': {k: v for node, d in summary.get('diagnostics', {}).items()
                              for k, v in [(node, sum(x for key, x in d.items()
                                                      if key.startswith('rejected')))] if v},
        'rss_total_mib_first': totals[0] if totals else None,
        'rss_total_mib_last': totals[-1] if totals else None,
        'rss_total_mib_max': max(totals) if totals else None,
        'samples': [[round(t, 1), {k: round(v, 1) for k, v in m.items()}] for t, m in samples],
        'stderr_tail': stderr[-2000:],
    }
    (args.out / 'soak.json').write_text(json.dumps(result, indent=1) + '\n')
    plot(samples, args, args.out / 'soak_memory.png')
    print(json.dumps({k: v for k, v in result.items() if k not in ('samples', 'stderr_tail')},
                     indent=1))
    return 0 if result['summary_written'] else 1


def plot(samples, args, path):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = [s[0] / 60 for s in samples]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    ax1.plot(t, [sum(m.values()) for _, m in samples])
    ax1.set(xlabel='time [min]', ylabel='resident memory [MiB]',
            title=f'all {args.drones}-drone swarm processes')
    names = sorted({k for _, m in samples for k in m})
    largest = max(names, key=lambda k: max(m.get(k, 0) for _, m in samples))
    for key in sorted({largest, '/sim', '/swarm/metrics', 'swarm_up', '/drone0/controller',
                       '/drone0/pid', '/drone0/noise_relay'} & set(names)):
        ax2.plot(t, [m.get(key, float('nan')) for _, m in samples], label=key)
    ax2.set(xlabel='time [min]', ylabel='resident memory [MiB]', title='per process')
    ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == '__main__':
    sys.exit(main())
