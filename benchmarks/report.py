"""Combine the JSON files of one ``scripts/bench`` run into results.json and a markdown table.

``results.json`` records which default GNN checkpoint the run flew (its name and SHA-256);
``--check`` exits 1, with one line, when the shipped default is another checkpoint than the
one the tables were measured with, so stale tables cannot stand (``./scripts/bench --check``;
``./scripts/bench`` runs it after writing them).
"""

import argparse
import hashlib
import json
import os
from pathlib import Path
import platform
import subprocess
import sys


def _load(folder, name):
    path = folder / f'{name}.json'
    return json.loads(path.read_text()) if path.exists() else None


def _cpu_model():
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or 'unknown CPU'


def default_model():
    """Return ``{'name', 'sha256'}`` of the default GNN checkpoint installed now."""
    from swarm_gnn_controller import CONTROLLER
    from swarm_gnn_controller.checkpoint import resolve

    name = CONTROLLER['default_model']
    return {'name': name, 'sha256': hashlib.sha256(resolve(name).read_bytes()).hexdigest()}


def stale(results, current):
    """Return the line saying why ``results`` are not of the ``current`` default, or None."""
    measured = results.get('default_model')
    if measured is None:
        return ('the tables record no default model (measured before report.py recorded it); '
                'rerun ./scripts/bench')
    if measured != current:
        return (f"the tables were measured with {measured['name']} "
                f"({measured['sha256'][:12]}), the shipped default is {current['name']} "
                f"({current['sha256'][:12]}); rerun ./scripts/bench")
    return None


def _fmt(s, unit='', digits=1):
    return f'{s["median"]:.{digits}f}{unit} ({s["min"]:.{digits}f}-{s["max"]:.{digits}f})'


def markdown(results):
    """Return the markdown tables of the results."""
    m = results['machine']
    model = results.get('default_model')
    flown = (f" The GNN rows fly the default `{model['name']}` (checkpoint SHA-256 "
             f"{model['sha256'][:12]})." if model else '')
    lines = [f'Machine: {m["cpu"]}, {m["cpus"]} cores, Python {m["python"]}; '
             f'{m["date"]}. Figures: median (min-max) of repeated runs.{flown}', '']
    physics = results.get('physics')
    if physics:
        lines += ['| physics + PID core (no ROS) | drone-steps/s |', '|---|---|']
        for row in physics['results']:
            lines.append(f'| N = {row["n_drones"]} | {_fmt(row["drone_steps_per_s"], "", 0)} |')
        lines.append('')
    graph = results.get('graph')
    if graph:
        lines += ['| ROS graph, lockstep | N | real-time factor (from step 1) | start wait [s] '
                  '| CPU s per sim s | peak RSS [MB] |', '|---|---|---|---|---|---|']
        for row in (r for r in graph if r['case'] != 'realtime'):
            what = 'sim + PIDs (hover), composed' if row['case'] == 'hover' else \
                f'whole graph ({row["controller"]}), {row["mode"]}'
            if row.get('duration_s', 12.0) != 12.0:
                what += f' ({row["duration_s"]:g} s episodes)'
            wait = _fmt(row['start_wait_s'], '', 2) if 'start_wait_s' in row else '-'
            lines.append(f'| {what} | {row["drones"]} | {_fmt(row["rtf"], "x")} | {wait} | '
                         f'{_fmt(row["cpu_per_sim_s"], "", 2)} | {row["peak_rss_mb"]:.0f} |')
        lines.append('')
    realtime = [r for r in graph or [] if r['case'] == 'realtime']
    if realtime:
        lines += ['| real time, whole graph (gnn), composed | N | odom->rpm median [ms] | '
                  'p99 [ms] | tick rate [Hz] | missed PID periods per run | late inputs per run |',
                  '|---|---|---|---|---|---|---|']
        for row in realtime:
            lines.append(f'| | {row["drones"]} | {_fmt(row["latency_ms_median"], "", 2)} | '
                         f'{_fmt(row["latency_ms_p99"], "", 1)} | '
                         f'{row["tick_hz"]["median"]:.1f} | '
                         f'{_fmt(row["missed_periods"], "", 0)} | '
                         f'{_fmt(row["late_inputs"], "", 0)} |')
        lines.append('')
    gnn = results.get('gnn')
    if gnn:
        lines += ['| GNN inference (1 thread) | median [ms] | p99 [ms] |', '|---|---|---|']
        for row in gnn['tick']:
            lines.append(f'| one drone, {row["entities"]} perceived entities | '
                         f'{_fmt(row["median_ms"], "", 3)} | {_fmt(row["p99_ms"], "", 3)} |')
        for row in gnn.get('swarm_tick', []):
            lines.append(f'| one swarm of {row["drones"]} drones, own views, one call | '
                         f'{_fmt(row["median_ms"], "", 2)} | |')
        for row in gnn['batched']:
            s = row['command_local_views_ms']
            lines.append(f'| {row["swarms"]} swarms x {row["drones_per_swarm"]} drones, '
                         f'per-drone views | {_fmt(s, "", 1)} | '
                         f'{s["drone_commands_per_s"]:.3g} commands/s |')
        lines.append('')
    boids = results.get('boids')
    if boids:
        lines += ['| demonstration generation | wall [s] | peak RSS [MB] |', '|---|---|---|']
        for case in boids['cases']:
            lines.append(f'| {case["trajectories"]} x {case["steps"]} x {case["boids"]} boids '
                         f'| {_fmt(case["wall_s"], "", 2)} | {case["peak_rss_mb"]["max"]:.0f} |')
        lines.append('')
    faults = results.get('faults')
    if faults:
        lines += [f'| faults (tests/fault_flights.py), {faults["repeats"]} flights each, '
                  f'{faults["hog"]} busy processes | contact-free flights | drones at goal | '
                  'others farthest from goal [m] | real-time factor | late inputs per drone '
                  '(max) |', '|---|---|---|---|---|---|']
        for name, fault in faults['faults'].items():
            s = fault['summary']
            lines.append(f'| {name} | {s["contact_free"]} of {s["flights"]} | '
                         f'{_fmt(s["drones_at_goal"], "", 0)} | '
                         f'{_fmt(s["others_farthest_from_goal_m"], "", 2)} | '
                         f'{_fmt(s["real_time_factor"], "", 2)} | '
                         f'{s["late_inputs_per_drone"]["max"]} |')
        notice = faults['faults'].get('simulator', {}).get('summary', {}).get('notice_s')
        if notice:
            lines.append(f'\nA dead simulator noticed by every node after {_fmt(notice, " s", 2)}'
                         f' (p99 {notice["p99"]:.2f} s over {notice["n"]} nodes x flights).')
        flood = faults['faults'].get('flood', {}).get('summary', {})
        if flood.get('flooded_late_over_bound'):
            ratio = flood['flooded_late_over_bound']
            lines.append(f'\nFlooded PID: late inputs / the test\'s bound {_fmt(ratio, "", 2)} '
                         '(1 fails the test).')
        lines.append('')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('folder', type=Path, nargs='?',
                        help="the run's JSON files; without it, --json is read back and only the "
                             'markdown is written again (after a change of this report)')
    parser.add_argument('--json', type=Path, required=True)
    parser.add_argument('--markdown', type=Path)
    parser.add_argument('--check', action='store_true',
                        help='only check that --json was measured with the shipped default '
                             'model: exit 1 with the reason if not')
    args = parser.parse_args(argv)
    if args.check:
        try:
            why = stale(json.loads(args.json.read_text()), default_model())
        except (OSError, ValueError) as error:
            why = f'cannot read {args.json}: {error}'
        if why:
            print(f'error: {args.json}: {why}', file=sys.stderr)
            return 1
        return 0
    if args.markdown is None:
        parser.error('--markdown is required (unless --check)')
    if args.folder is None:
        results = json.loads(args.json.read_text())
        args.markdown.write_text(markdown(results) + '\n')
        return 0
    date = subprocess.run(['date', '-u', '+%Y-%m-%d'], capture_output=True, text=True).stdout
    results = {
        'machine': {'cpu': _cpu_model(), 'cpus': os.cpu_count(),
                    'python': platform.python_version(), 'date': date.strip()},
        'default_model': default_model(),
        **{name: _load(args.folder, name)
           for name in ('physics', 'boids', 'gnn', 'graph', 'faults')},
    }
    args.json.write_text(json.dumps(results, indent=2) + '\n')
    args.markdown.write_text(markdown(results) + '\n')
    print(markdown(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())
