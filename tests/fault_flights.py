"""Faults during flight through the real graph (one process per node): the flights themselves.

Shared by the pass/fail tests (``tests/test_faults.py``, which assert what must always hold:
the fault is handled, nothing else dies, the run folder and the counters are right) and by the
benchmark of their flight quality (``benchmarks/bench_faults.py``, which records contacts,
drones at the goal and late inputs over repeated runs: in real time one late tick can change a
path, so those are statistics, not pass/fail bounds).

Each function starts ``ros2 run swarm_sim swarm_up`` as a user would, breaks one thing while
the swarm flies, waits for the end and returns a :class:`Flight`. Faults are timed by the
simulator's ``/clock`` (a :class:`sim_clock.SimClock` started before the swarm), not the wall.
"""

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import time

import numpy as np


GOAL = np.array([3.0, 3.0])
PID_HZ = 40               # rows of states.npz per second of sim time
SILENT_LINE = r'the simulator stopped or is gone'


@dataclass
class Flight:
    """What one faulty flight left: exit code, stderr, run folder and what the test measured."""

    code: int
    stderr: str
    out: Path
    summary: dict
    positions: np.ndarray          # (T, N, 3) [m]
    extra: dict = field(default_factory=dict)

    def logs(self, pattern):
        """Return {node log name: [(wall stamp [s], line)]} of log lines matching ``pattern``."""
        found = {}
        for path in sorted((self.out / 'logs').glob('*.log')):
            for line in path.read_text().splitlines():
                match = re.match(r'\[\w+\] \[(\d+\.\d+)\] \[[^]]+\]: (.*)', line)
                if match and re.search(pattern, match.group(2)):
                    found.setdefault(path.stem, []).append((float(match.group(1)), line))
        return found

    def goal_distance(self, ids=None, step=-1):
        """Planar distance [m] to the goal of drones ``ids`` (all by default) at ``step``."""
        ids = list(range(self.positions.shape[1])) if ids is None else ids
        return np.linalg.norm(self.positions[step, ids, :2] - GOAL, axis=1)


def start_swarm(out, *args):
    command = [shutil.which('ros2'), 'run', 'swarm_sim', 'swarm_up', '--quiet', '--output',
               str(out), *args]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(process, out, timeout=300, **extra):
    """Wait for swarm_up and return its :class:`Flight`."""
    try:
        _, stderr = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    out = Path(out)
    summary = json.loads((out / 'summary.json').read_text())
    positions = np.load(out / 'states.npz')['position']
    return Flight(process.returncode, stderr, out, summary, positions, extra)


def environ_of(pid):
    """Return the environment entries (bytes) of process ``pid``; empty if it is gone."""
    try:
        return Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
    except OSError:
        return []


def in_this_domain(pids):
    """Keep the processes of this run's ROS_DOMAIN_ID (other runs on the machine have theirs)."""
    ours = f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}'.encode()
    return [int(p) for p in pids if ours in environ_of(p)]   # the whole entry: 1 is not 15


def pgrep(pattern):
    """Return the process ids of this run's domain whose command line contains ``pattern``."""
    result = subprocess.run(['pgrep', '-f', '--', pattern], capture_output=True, text=True)
    return in_this_domain(result.stdout.split())


def node_pid(label):
    """Return the process id of the node called ``label`` (e.g. /drone4/controller), or None."""
    ns, name = label.rsplit('/', 1)
    pids = pgrep(f'--ros-args -r __ns:={ns or "/"} -r __node:={name} ')
    return pids[0] if pids else None


def wait_for_flight(clock, sim_seconds, timeout=180):
    """Wait until the swarm flew ``sim_seconds`` of sim time (a real-time episode's clock starts
    only once every drone answered step 0, which can take seconds of DDS discovery)."""
    if not clock.wait_for(sim_seconds, timeout):
        raise AssertionError(f'the swarm never reached {sim_seconds} s of sim time')


def killed_controller_restarted(out, clock, kill_at_s=3.0):
    """Real time, respawn 1: drone 4's controller is killed at ``kill_at_s`` and restarted.

    At 3 s the default GNN's drone 4 is still about 2 m from the goal (the drones reach it at
    3.5-5.1 s).
    """
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime', '--duration',
                          '20', '--respawn', '1')
    wait_for_flight(clock, kill_at_s)
    os.kill(node_pid('/drone4/controller'), signal.SIGKILL)
    return finish(process, out, killed_at_sim_s=clock.now)


def killed_simulator(out, clock, kill_at_s=3.0):
    """Real time: the simulator is killed; every other node must notice its silence.

    ``extra['notice_s']``: per node, wall seconds from the kill to its log line saying so.
    """
    process = start_swarm(out, '--controller', 'boids', '--clock', 'realtime')
    wait_for_flight(clock, kill_at_s)
    killed_at = time.time()
    os.kill(node_pid('/sim'), signal.SIGKILL)
    flight = finish(process, out, killed_at=killed_at)
    flight.extra['notice_s'] = {name: lines[0][0] - killed_at
                                for name, lines in flight.logs(SILENT_LINE).items()}
    return flight


def dead_pid_realtime(out, clock, kill_at_s=2.0):
    """Real time: drone 2's PID is killed; its rotors stop, the others fly on."""
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime')
    wait_for_flight(clock, kill_at_s)
    os.kill(node_pid('/drone2/pid'), signal.SIGKILL)
    return finish(process, out, killed_at_sim_s=clock.now)


def hung_pid_lockstep(out, clock, hang_at_s=1.0):
    """Lockstep: drone 2's PID is stopped (SIGSTOP: alive for DDS, silent).

    The simulator must time out on it once, then fly the others on without waiting for it.
    ``extra['hung_at_sim_s']`` is the sim time the stop landed at (lockstep runs as fast as the
    machine allows, so that depends on the load).
    """
    process = start_swarm(out, '--controller', 'boids')
    wait_for_flight(clock, hang_at_s)
    pid = node_pid('/drone2/pid')
    os.kill(pid, signal.SIGSTOP)
    hung_at = clock.now
    try:
        return finish(process, out, hung_at_sim_s=hung_at)
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass


def flood(out, clock, rate=10000, seconds=4):
    """Real time, 24 s: ``rate`` garbage messages/s on drone 0's cmd_vel, then on drone 1's
    motor_rpm (each for ``seconds``). ``extra['floods']``: what each flood process reported."""
    process = start_swarm(out, '--controller', 'gnn', '--clock', 'realtime', '--duration', '24')
    wait_for_flight(clock, 1.0)
    floods = [subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'flood', '--topic',
                              topic, '--kind', kind, '--rate', str(rate), '--duration',
                              str(seconds)], capture_output=True, text=True, timeout=120)
              for topic, kind in (('/drone0/cmd_vel', 'nan'),
                                  ('/drone1/motor_rpm', 'wrong-id'))]
    flight = finish(process, out)
    flight.extra['floods'] = [{'code': f.returncode, 'stderr': f.stderr,
                               **(json.loads(f.stdout) if f.returncode == 0 else {})}
                              for f in floods]
    flight.extra['rejected'] = {
        name: int(re.search(r'\((\d+) rejected so far', lines[-1][1]).group(1))
        for name, lines in flight.logs(r'rejected so far').items()}
    return flight
