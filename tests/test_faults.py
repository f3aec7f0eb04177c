"""Faults during flight, through the real graph (one process per node, as on drones).

Each test starts ``ros2 run swarm_sim swarm_up`` as a user would and breaks something while
the swarm flies: a controller killed and restarted, the simulator killed, relays losing half
the observations, a PID killed (real time) or hung (lockstep), and a flood of garbage on the
command topics.
"""

import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from sim_clock import SimClock  # tests/sim_clock.py


GOAL = np.array([3.0, 3.0])
PID_HZ = 40
# Real time through a process per node is not repeatable: a drone passing the obstacle with a
# few cm to spare touches it now and then (1 run in 6 of bench_netns.py's plain and onboard
# flights, see the README). Lockstep flights here must have none.
REAL_TIME_CONTACTS = 1


def start_swarm(out, *args):
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(out), *args]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(process, out, timeout=300):
    """Wait for swarm_up; return (exit code, stderr, summary, positions (T, N, 3))."""
    try:
        _, stderr = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
    summary = json.loads((Path(out) / 'summary.json').read_text())
    return process.returncode, stderr, summary, np.load(Path(out) / 'states.npz')['position']


def node_pid(label):
    """Return the process id of the node called ``label`` (e.g. /drone4/controller)."""
    ns, name = label.rsplit('/', 1)
    pattern = f'--ros-args -r __ns:={ns or "/"} -r __node:={name} '
    result = subprocess.run(['pgrep', '-f', '--', pattern], capture_output=True, text=True)
    pids = [int(p) for p in result.stdout.split()]
    return pids[0] if pids else None


@pytest.fixture
def sim_clock():
    """The simulator's /clock, followed from before the test starts its swarm."""
    with SimClock() as clock:
        yield clock


def wait_for_flight(clock, sim_seconds, timeout=120):
    """Wait until the swarm flew ``sim_seconds`` of sim time.

    Sim time, not wall time: a real-time episode starts its clock only once every drone
    answered step 0, which can take seconds of DDS discovery.
    """
    assert clock.wait_for(sim_seconds, timeout), f'the swarm never reached {sim_seconds} s'


def log_lines(out, pattern):
    """Return {node log name: [(wall stamp, line)]} of the log lines matching ``pattern``."""
    found = {}
    for path in sorted((Path(out) / 'logs').glob('*.log')):
        for line in path.read_text().splitlines():
            match = re.match(r'\[\w+\] \[(\d+\.\d+)\] \[[^]]+\]: (.*)', line)
            if match and re.search(pattern, match.group(2)):
                found.setdefault(path.stem, []).append((float(match.group(1)), line))
    return found


def at_goal(positions, ids):
    final = positions[-1, ids, :2]
    return np.linalg.norm(final - GOAL, axis=1) <= 0.75


def test_killed_controller_hovers_then_rejoins_when_restarted(tmp_path, sim_clock):
    out = tmp_path / 'run'
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime', '--duration',
                          '20', '--respawn', '1')
    # Killed at 5 s, when drone 4 is past the obstacle and still 1.6 m from the goal: the
    # restarted process imports torch for seconds and, on a 2-core machine, starves the other
    # 16 processes now and then (late inputs); while the swarm skirts the obstacle (2.5-4.5 s)
    # that made a drone touch it (1 run in 4 with the kill at 2.5 s).
    wait_for_flight(sim_clock, 5.0)
    os.kill(node_pid('/drone4/controller'), signal.SIGKILL)
    code, stderr, summary, positions = finish(process, out)
    assert code == 0, stderr
    assert [d['node'] for d in summary['node_deaths']] == ['/drone4/controller'], stderr
    assert [r['node'] for r in summary['node_restarts']] == ['/drone4/controller']
    assert 'restarted /drone4/controller' in stderr
    # While it was down (from the setpoint timeout on, 1 s of it) drone 4 held its position ...
    assert summary['node_deaths'][0]['sim_time_s'] >= 5.0, summary['node_deaths']
    died = round(summary['node_deaths'][0]['sim_time_s'] * PID_HZ)
    held = positions[died + 30:died + 70, 4]
    assert np.ptp(held[:, 0]) < 0.15 and np.ptp(held[:, 1]) < 0.15
    # ... then its new controller flew it to the goal, where the others made room for it (a
    # late arrival pushes a drone of the settled swarm out, once to 0.752 m of the goal).
    drone4 = summary['per_drone'][4]
    assert drone4['reached_goal'] and drone4['time_to_goal_s'] > died / PID_HZ, drone4
    assert all(d['reached_goal'] for d in summary['per_drone']), summary['per_drone']
    centroid = positions[-1, :, :2].mean(axis=0)
    assert np.linalg.norm(centroid - GOAL) < 0.5, positions[-1]
    assert summary['collisions'] <= REAL_TIME_CONTACTS, summary['per_drone']


def test_killed_simulator_is_noticed_by_every_node_and_the_run_folder_kept(tmp_path, sim_clock):
    out = tmp_path / 'run'
    process = start_swarm(out, '--controller', 'boids', '--clock', 'realtime')
    wait_for_flight(sim_clock, 3.0)
    killed_at = time.time()
    os.kill(node_pid('/sim'), signal.SIGKILL)
    code, stderr, summary, positions = finish(process, out)
    assert code == 1 and 'the simulator (/sim) died' in stderr
    assert not summary['completed'] and 2.0 < summary['sim_time_s'] < 5.0
    assert positions.shape[0] == round(summary['sim_time_s'] * PID_HZ) + 1
    noticed = log_lines(out, r'the simulator stopped or is gone')
    others = {p.stem for p in (out / 'logs').glob('*.log')} - {'sim'}
    assert set(noticed) == others   # metrics, and every relay, controller and PID
    for name, lines in noticed.items():
        assert lines[0][0] - killed_at < 1.0, (name, lines[0][0] - killed_at)


def test_relays_losing_half_the_observations_still_reach_the_goal(tmp_path):
    out = tmp_path / 'run'
    process = start_swarm(out, '--controller', 'boids', '--dropout', '0.5', '--compose')
    code, stderr, summary, positions = finish(process, out)
    assert code == 0, stderr
    assert summary['noise']['dropout'] == 0.5
    assert summary['drones_at_goal'] == 5 and summary['collisions'] == 0


def test_dead_pid_in_real_time_is_late_and_the_others_fly_on(tmp_path, sim_clock):
    out = tmp_path / 'run'
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime')
    wait_for_flight(sim_clock, 2.0)
    os.kill(node_pid('/drone2/pid'), signal.SIGKILL)
    code, stderr, summary, positions = finish(process, out)
    assert code == 0, stderr
    assert summary['node_deaths'][0]['sim_time_s'] >= 2.0, summary['node_deaths']
    died = round(summary['node_deaths'][0]['sim_time_s'] * PID_HZ)
    assert summary['late_inputs'] >= positions.shape[0] - died - 2 * PID_HZ
    assert positions[-1, 2, 2] < 0.1                          # its rotors stopped: it fell
    others = [0, 1, 3, 4]
    assert np.all(at_goal(positions, others)), positions[-1]
    assert sum(summary['per_drone'][i]['collisions'] for i in others) <= REAL_TIME_CONTACTS


def test_hung_pid_in_lockstep_costs_one_timeout_and_the_others_fly_on(tmp_path, sim_clock):
    out = tmp_path / 'run'
    # Boids: cohesion would pull the others towards the fallen drone if it stayed in their
    # view; without FLAG_ALIVE it is out of the swarm.
    process = start_swarm(out, '--controller', 'boids')
    wait_for_flight(sim_clock, 1.0)
    pid = node_pid('/drone2/pid')
    os.kill(pid, signal.SIGSTOP)   # alive for DDS, silent: the simulator has to time out
    hung_at, started = sim_clock.now, time.monotonic()
    try:
        code, stderr, summary, positions = finish(process, out)
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
    assert code == 0, stderr
    assert time.monotonic() - started < 60   # one 5 s timeout, not one per step
    timeouts = log_lines(out, r'sent no motor command .* not waiting for them')
    assert [line for _, line in timeouts['sim']][0].count('[2]') == 1
    assert summary['late_inputs'] > 100
    print(f"hung at sim time {hung_at:.2f} s; others at the goal "
          f"{at_goal(positions, [0, 1, 3, 4]).tolist()}; contacts {summary['collisions']}")
    assert np.all(at_goal(positions, [0, 1, 3, 4])), positions[-1]


def test_flood_of_garbage_commands_is_rejected_and_nothing_crashes(tmp_path, sim_clock):
    """10,000 messages/s for 4 s on one drone's cmd_vel, then on another's motor_rpm.

    On this 2-core machine the flooding process takes a core itself; the nodes reject what
    they can take (measured about 5,000-7,000/s while flying) and the rest is dropped by DDS.
    A flood of motor_rpm also drops that drone's good commands in the simulator's reader
    (its history is shared by every writer), so that drone's commands come late: it is the
    others that must fly on.
    """
    out = tmp_path / 'run'
    # 24 s: the floods run one after the other (each process finds its subscribers, then
    # sends for 4 s) and were over 12.7-16 s into the flight (7 runs); the swarm they shook
    # needs seconds to settle again. With 15 s the flight ended with the floods, and in 1 of 6
    # runs a drone the floods did not touch was 0.752 m from the goal at the end.
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime', '--duration', '24')
    wait_for_flight(sim_clock, 1.0)
    flying_since = time.monotonic() - 1.0
    floods = [subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'flood', '--topic',
                              topic, '--kind', kind, '--rate', '10000', '--duration', '4'],
                             capture_output=True, text=True, timeout=60)
              for topic, kind in (('/drone0/cmd_vel', 'nan'),
                                  ('/drone1/motor_rpm', 'wrong-id'))]
    floods_over_s = time.monotonic() - flying_since
    code, stderr, summary, positions = finish(process, out)
    assert code == 0 and not summary['node_deaths'], stderr   # nothing crashed
    for flood in floods:
        assert flood.returncode == 0, flood.stderr
        assert json.loads(flood.stdout)['rate_hz'] > 9000
    rejected = log_lines(out, r'rejected so far')
    counts = {name: int(re.search(r'\((\d+) rejected so far', lines[-1][1]).group(1))
              for name, lines in rejected.items()}
    assert counts.get('drone0_pid', 0) > 5000 and counts.get('sim', 0) > 5000, counts
    # The simulator kept real time, and the flooded PID its 40 Hz: at most 5 % of its steps
    # late (measured over 13 runs of 15-20 s: 0-2.5 %; the drones nobody flooded 0-1.9 %: real
    # time on 2 cores, with the flooding process taking one).
    late = summary['late_inputs_per_drone']
    steps = positions.shape[0] - 1
    assert summary['real_time_factor'] > 0.95
    assert late[0] <= 0.05 * steps, late
    print(f'floods over {floods_over_s:.1f} s into the flight; late inputs per drone {late}; '
          f'rejected {counts}')
    others = [0, 2, 3, 4]
    assert np.all(at_goal(positions, others)), positions[-1]


@pytest.fixture(autouse=True)
def no_orphans():
    """Every node process of a test is gone when it ends (swarm_up stops what it started)."""
    yield
    left = subprocess.run(['pgrep', '-f', '--', '--ros-args -r __ns:='], capture_output=True,
                          text=True).stdout.split()
    mine = [p for p in left if os.path.exists(f'/proc/{p}/environ') and
            f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}'.encode()
            in Path(f'/proc/{p}/environ').read_bytes()]
    assert not mine, f'node processes left behind: {mine}'
