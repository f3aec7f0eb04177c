"""Flight quality of the fault tests, over repeated flights: what a pass/fail test cannot bound.

The fault tests (``tests/test_faults.py``) assert what must hold in every flight: the fault is
handled, nothing else dies, the run folder and counters are right. How the flight goes besides
(contacts, drones at the goal, late inputs, the real-time factor, how fast each node notices a
dead simulator) changes with the machine's load in real time, one late tick at a time. This
script flies the same faulty flights (``tests/fault_flights.py``) ``--repeats`` times and keeps
each figure's distribution:

    python benchmarks/bench_faults.py --repeats 5 --json benchmarks/faults.json
    python benchmarks/bench_faults.py flood simulator --repeats 3 --hog 1   # a slow day
    python benchmarks/bench_faults.py --table benchmarks/faults.json   # docs/reliability.md

Faults: ``controller`` (real time, killed at 3 s and restarted), ``simulator`` (real time,
killed at 3 s), ``pid`` (real time, killed at 2 s), ``hang`` (lockstep, SIGSTOP at 1 s),
``flood`` (real time, 10,000 garbage messages/s on two drones' command topics).
"""

import argparse
import json
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

import numpy as np


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import fault_flights as ff  # noqa: E402
from sim_clock import SimClock  # noqa: E402


FAULTS = {
    'controller': ff.killed_controller_restarted,
    'simulator': ff.killed_simulator,
    'pid': ff.dead_pid_realtime,
    'hang': ff.hung_pid_lockstep,
    'flood': ff.flood,
}
#: The drones each fault leaves out of "the others" (the faulty one, and the motor_rpm flood's).
FAULTY = {'controller': [], 'simulator': [], 'pid': [2], 'hang': [2], 'flood': [0, 1]}


def figures(fault, flight):
    """Return the figures of one flight (JSON-ready)."""
    s = flight.summary
    others = [i for i in range(flight.positions.shape[1]) if i not in FAULTY[fault]]
    row = {'exit_code': flight.code, 'contacts': s['collisions'],
           'drones_at_goal': s['drones_at_goal'],
           'others_farthest_from_goal_m': float(flight.goal_distance(others).max()),
           'late_inputs_per_drone': s['late_inputs_per_drone'],
           'real_time_factor': s['real_time_factor'], 'sim_time_s': s['sim_time_s']}
    row.update({k: v for k, v in flight.extra.items() if k in ('notice_s', 'hung_at_sim_s',
                                                               'killed_at_sim_s', 'rejected')})
    if fault == 'flood':
        row['flood_rate_hz'] = [f.get('rate_hz') for f in flight.extra['floods']]
    return row


def spread(values):
    values = [v for v in values if v is not None]
    if not values:
        return None
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values),
            'p99': float(np.percentile(values, 99)), 'n': len(values)}


def summarise(fault, rows):
    """Return the distributions over the flights of one fault."""
    out = {'flights': len(rows),
           'contact_free': sum(r['contacts'] == 0 for r in rows),
           'contacts': spread([r['contacts'] for r in rows]),
           'drones_at_goal': spread([r['drones_at_goal'] for r in rows]),
           'others_farthest_from_goal_m': spread([r['others_farthest_from_goal_m']
                                                  for r in rows]),
           'real_time_factor': spread([r['real_time_factor'] for r in rows])}
    late = np.array([r['late_inputs_per_drone'] for r in rows])
    out['late_inputs_per_drone'] = {'median': np.median(late, axis=0).tolist(),
                                    'max': late.max(axis=0).tolist()}
    if fault == 'simulator':
        out['notice_s'] = spread([t for r in rows for t in r['notice_s'].values()])
    if fault == 'flood':
        # The test's bound (tests/test_faults.py): the flooded PID late on at most 60 % of the
        # steps.
        out['flooded_late_over_bound'] = spread([
            r['late_inputs_per_drone'][0] / (0.6 * r['sim_time_s'] * ff.PID_HZ) for r in rows])
    return out


def _range(entry, digits=0):
    """``median (min-max)`` of a :func:`spread` entry."""
    if entry is None:
        return '-'
    return f"{entry['median']:.{digits}f} ({entry['min']:.{digits}f}-{entry['max']:.{digits}f})"


def table(results):
    """Return the Markdown table of a results file (the figures docs/reliability.md quotes)."""
    lines = ["| fault | flights | exit codes | contact-free | drones at the goal | the others' "
             'farthest from the goal [m] | late inputs of the faulty drone | real-time factor |',
             '|---|---|---|---|---|---|---|---|']
    for fault, entry in results['faults'].items():
        s, runs = entry['summary'], entry['runs']
        codes = sorted({r['exit_code'] for r in runs})
        faulty = FAULTY[fault][:1]
        late = [r['late_inputs_per_drone'][faulty[0]] for r in runs] if faulty else []
        late_text = (f'{statistics.median(late):.0f} ({min(late)}-{max(late)}) of '
                     f"{round(runs[0]['sim_time_s'] * ff.PID_HZ)} steps" if late else '-')
        lines.append(f"| {fault} | {s['flights']} | {', '.join(map(str, codes))} | "
                     f"{s['contact_free']}/{s['flights']} | {_range(s['drones_at_goal'])} | "
                     f"{_range(s['others_farthest_from_goal_m'], 2)} | {late_text} | "
                     f"{_range(s['real_time_factor'], 2)} |")
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='\n'.join(__doc__.splitlines()[1:]))
    parser.add_argument('faults', nargs='*', metavar='FAULT',
                        help=f'faults to fly: {", ".join(FAULTS)} (default: all)')
    parser.add_argument('--repeats', type=int, default=3, help='flights per fault')
    parser.add_argument('--hog', type=int, default=0,
                        help='busy processes beside the flights (a slow day)')
    parser.add_argument('--json', type=Path, help='write the results here')
    parser.add_argument('--table', type=Path, metavar='JSON',
                        help='print the Markdown table of a results file and exit')
    args = parser.parse_args(argv)
    if args.table:
        print(table(json.loads(args.table.read_text())))
        return 0
    if args.repeats < 1:
        parser.error('--repeats must be at least 1')
    unknown = sorted(set(args.faults) - set(FAULTS))
    if unknown:
        parser.error(f'unknown fault {", ".join(unknown)} (choose from {", ".join(FAULTS)})')
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.hog)]
    results = {'hog': args.hog, 'repeats': args.repeats, 'faults': {}}
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for fault in args.faults or list(FAULTS):
                rows = []
                for k in range(args.repeats):
                    with SimClock() as clock:
                        flight = FAULTS[fault](Path(scratch) / f'{fault}{k}', clock)
                    rows.append(figures(fault, flight))
                    print(f'{fault} {k + 1}/{args.repeats}: {json.dumps(rows[-1])}', flush=True)
                results['faults'][fault] = {'summary': summarise(fault, rows), 'runs': rows}
                print(f'{fault}: {json.dumps(results["faults"][fault]["summary"])}',
                      flush=True)
                if args.json:   # after each fault: an interrupted run keeps what it flew
                    args.json.parent.mkdir(parents=True, exist_ok=True)
                    partial = args.json.with_name(f'.{args.json.name}.part')
                    partial.write_text(json.dumps(results, indent=2) + '\n')
                    partial.replace(args.json)
    finally:
        for hog in hogs:
            hog.kill()
    print(table(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
