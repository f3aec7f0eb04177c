"""The README's shell blocks, run as a user types them: each block in a fresh shell set up by
the README's own line (``source scripts/setup.bash``), from the checkout's root.

Commands keep their flags; a few get shorter runs through flags they already have (a 2 s
episode, one trial, 16 demonstrations; see ``SHORTER``), and their outputs go to a temporary
folder instead of ``results/``, ``data/`` and ``models/``. A ``swarm_up`` line whose flight
another test flies (``FLOWN_ELSEWHERE``, with the test) is checked with ``--dry-run``: its
arguments, scenario, model and installed nodes, and the graph it would start. A block is, by
the HTML comment before it:

- (none): one command a line (``\\`` continues it), one after the other, in one shell that
  stops at the first failure;
- ``<!-- readme-test: one script -->``: the whole block in one shell (background jobs, ``wait``);
- ``<!-- readme-test: nodes that fly together -->``: long-running nodes, one shell each, all at
  once; the drone they make must take off and fly towards the goal;
- ``<!-- readme-test: nodes -->``: long-running nodes, each started alone; each must come up (be
  seen in the graph) and stay up, without an error line, until stopped.

The commands that cannot run here are in ``EXCLUDED``, with the reason.
"""

import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import sys
import time

import numpy as np
import pytest


ROOT = Path(__file__).resolve().parents[1]
SETUP_LINE = 'source scripts/setup.bash'
BLOCK = re.compile(r'(?:<!-- readme-test: (?P<kind>[a-z ]+) -->\n)?```bash\n(?P<body>.*?)```',
                   re.S)

#: Commands not run, with the reason (matched against the start of the command).
EXCLUDED = {
    './scripts/test': 'it is the command that runs this test',
    './scripts/test-stress': 'it runs the system tests, this one included, K times (an hour); '
                             'tests/test_scripts.py runs it on one test',
    "ros2 run swarm_sim swarm_up --prefix '/drone[01]/*=ip netns exec host1'":
        'needs a network namespace called host1 (tests/test_netns.py makes its own)',
}

#: (pattern, extra arguments): a command matching the pattern runs shorter with these appended
#: (argparse takes the last value of an option given twice).
SHORTER = [
    (r'^\./scripts/demo\b', ['--duration', '2']),
    # The live block's flight must outlast its two `inject` calls: at 8 s, in CI on a loaded
    # 2-core machine, the flight began 14 s after launch and had ended before the second
    # inject reached the third relay (one reply was lost and waited for; inject now asks again).
    (r'^ros2 run swarm_sim swarm_up\b.*--duration 60\b', ['--duration', '15']),
    (r'^ros2 run swarm_sim swarm_up\b', ['--duration', '2']),
    (r'^ros2 run swarm_sim experiment noise-sweep\b',
     ['--sigmas', '0.5', '--trials', '1', '--duration', '2']),
    (r'^ros2 run swarm_sim experiment scale\b',
     ['--trials', '1', '--drones', '5', '--scaled-drones', '5', '--duration', '2']),
    (r'^ros2 run swarm_sim experiment missions\b', ['--episodes', '1', '--workers', '1']),
    (r'^ros2 run swarm_sim experiment generalization\b',
     ['--episodes', '1', '--duration', '2', '--workers', '1']),
    (r'^ros2 run swarm_gnn_controller dagger\b',
     ['--rounds', '1', '--episodes-per-round', '1', '--duration', '2', '--epochs-per-round', '1',
      '--workers', '1']),
    (r'^ros2 run boids_expert generate\b', ['--trajectories', '16']),
    (r'^python benchmarks/bench_tracker\.py\b', ['--seeds', '2000:2004', '--sigmas', '0.8']),
    (r'^python benchmarks/bench_noise_variants\.py\b',
     ['--seeds', '600:601', '--variants', 'kf,imm', '--workers', '1']),
    (r'^python benchmarks/bench_tracker_flight\.py\b', ['--seeds', '1200:1201', '--workers', '1']),
    (r'^python benchmarks/bench_noise_progress\.py\b', ['--seeds', '600:601', '--workers', '1']),
    (r'^ros2 run swarm_gnn_controller train_rl\b',
     ['--episodes', '2', '--pretrain-episodes', '2', '--n-envs', '2', '--eval-episodes', '1']),
    (r'^ros2 run swarm_gnn_controller train\b', ['--curriculum', '1:1']),
]
OUTPUT_FOLDERS = ('results/', 'data/', 'models/')
#: swarm_up lines whose flight another test flies, as (pattern, the test that flies it): they
#: run with --dry-run here (arguments, scenario, model, installed nodes, the planned graph).
FLOWN_ELSEWHERE = [
    (r'--drones 8 --model gnn_scaled\b',
     'tests/test_experiments.py::test_ros_and_inproc_transports_agree (scale, gnn_scaled, ros)'),
    (r'swarm_up --model gnn_noise\b',
     'tests/test_experiments.py::test_ros_and_inproc_transports_agree (gnn_noise, ros)'),
    (r'--no-shield\b', 'tests/test_graph.py::test_the_gnn_flies_shielded_by_default'),
    (r'--controller boids\b',
     'tests/test_graph.py::test_swarm_reaches_the_goal_without_collisions'),
    (r'swarm_up --compose --record --output', 'src/swarm_sim/test/ros/test_recorder.py::'
                                               'test_recorded_flight_reads_back_completely'),
    (r'swarm_up --noise 0.8 --output\b', 'tests/test_graph.py::'
     'test_noise_alone_flies_the_noise_configuration_without_contact'),
    (r'--model gnn_robust --noise 0.8 --filter-sigma 0.8\b', 'tests/test_graph.py::'
     'test_noise_alone_flies_the_noise_configuration_without_contact (the same flight)'),
    (r'--clock realtime --respawn\b',
     'tests/test_faults.py::test_killed_controller_hovers_then_rejoins_when_restarted'),
    (r'--dropout 0.5\b', 'tests/test_faults.py::'
                         'test_relays_losing_half_the_observations_still_reach_the_goal'),
    (r'--foxglove\b', 'tests/test_live.py::'
                      'test_live_server_streams_markers_and_odometry_of_the_flight'),
    (r'swarm_up --markers\b', 'src/swarm_sim/test/ros/test_recorder.py (--record turns the '
                              'markers on and checks every array)'),
]


def readme_blocks(path=ROOT / 'README.md'):
    """Return [(kind, [command, ...])] of the bash blocks of a Markdown file, in order."""
    blocks = []
    for match in BLOCK.finditer(Path(path).read_text()):
        text = match.group('body').replace('\\\n', ' ')
        commands = []
        for line in text.splitlines():
            tokens = shlex.split(line, comments=True)
            if tokens:
                commands.append(shlex.join(tokens))
        blocks.append((match.group('kind') or 'commands', commands))
    return blocks


def excluded(command):
    return next((why for start, why in EXCLUDED.items() if command.startswith(start)), None)


def flown_elsewhere(command):
    """Return the test that flies ``command``'s flight, or None."""
    return next((test for pattern, test in FLOWN_ELSEWHERE if re.search(pattern, command)), None)


def prepared(command, scratch):
    """Return ``command`` with its outputs in ``scratch`` and its shorter-run flags (or
    ``--dry-run`` when another test flies its flight)."""
    tokens = shlex.split(command)
    tokens = [str(scratch / t) if t.startswith(OUTPUT_FOLDERS) else t for t in tokens]
    if tokens and tokens[-1] == '&':
        tokens.pop()
        return prepared(shlex.join(tokens), scratch) + ' &'
    if flown_elsewhere(command):
        return shlex.join([*tokens, '--dry-run'])
    for pattern, extra in SHORTER:
        if re.search(pattern, command):
            tokens += extra
            break
    return shlex.join(tokens)


def fresh_shell_env():
    """The environment of a new login shell: none of the workspace's variables.

    ROS_DOMAIN_ID stays (this run's isolation from other runs on the machine, which setup.bash
    keeps when set).
    """
    venv = str(ROOT / '.venv')
    path = [p for p in os.environ['PATH'].split(':') if p and not p.startswith(venv)]
    env = {k: os.environ[k] for k in ('HOME', 'LANG', 'TERM', 'USER', 'ROS_DOMAIN_ID')
           if k in os.environ}
    env['PATH'] = ':'.join(path)
    return env


def run_in_fresh_shell(script, timeout=600, **popen):
    """Start ``script`` in bash after the README's setup line, at the checkout's root."""
    return subprocess.Popen(['bash', '-c', f'{SETUP_LINE} && {script}'], cwd=ROOT,
                            env=fresh_shell_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            **popen)


def stop(process, timeout=20):
    """SIGINT the shell's whole process group (as Ctrl-C would), then kill what is left."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
        try:
            return process.communicate(timeout=timeout)[0]
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
    return process.communicate()[0]


class Probe:
    """A node of this process that follows one drone's odometry (best effort: real-time state)
    and the nodes that report on ``/diagnostics`` (each node does, at 1 Hz, once it spins)."""

    def __init__(self, odom_topic='/drone0/odom'):
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from swarm_sim.ros import qos

        self.positions = []
        self.reporting = set()   # fully qualified names of the nodes heard on /diagnostics
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('readme_probe', context=self._context)
        self._node.create_subscription(Odometry, odom_topic, self._on_odom, qos.SENSOR_STATE)
        self._node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def _on_odom(self, msg):
        p = msg.pose.pose.position
        self.positions.append((p.x, p.y, p.z))

    def _on_diagnostics(self, msg):
        self.reporting.update(status.name for status in msg.status)

    def spin_until(self, condition, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not condition():
            self._executor.spin_once(timeout_sec=0.05)
        return condition()

    def close(self):
        import rclpy

        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


#: The README first, then the docs pages with commands (docs/results.md holds the experiments,
#: docs/generalization.md the generalization benchmark and the default model's training,
#: docs/noise.md flying under perception noise and its models' training, docs/live.md the
#: markers, the live server and the videos, docs/commands.md the missions experiment).
BLOCKS = (readme_blocks() + readme_blocks(ROOT / 'docs' / 'results.md')
          + readme_blocks(ROOT / 'docs' / 'generalization.md')
          + readme_blocks(ROOT / 'docs' / 'noise.md') + readme_blocks(ROOT / 'docs' / 'live.md')
          + readme_blocks(ROOT / 'docs' / 'commands.md'))
#: Blocks that fly in real time (the live block, the nodes started by hand) run alone.
SERIAL_KINDS = ('one script', 'nodes that fly together')


def earlier_commands(blocks):
    """Return, per block, the commands of the command blocks before it (./scripts/demo is in
    two): such a command runs in the first block that has it. Known before any block runs, so
    the blocks may run in any order, on any pytest-xdist worker."""
    seen, earlier = set(), []
    for kind, commands in blocks:
        earlier.append(frozenset(seen))
        if kind == 'commands':
            seen.update(commands)
    return earlier


CASES = [pytest.param(kind, commands, earlier, id=f'block{index}-{kind.replace(" ", "-")}',
                      marks=[pytest.mark.serial] if kind in SERIAL_KINDS else [])
         for index, ((kind, commands), earlier)
         in enumerate(zip(BLOCKS, earlier_commands(BLOCKS), strict=True))]


def test_the_readme_has_its_setup_line_and_blocks():
    assert BLOCKS and SETUP_LINE in BLOCKS[1][1], BLOCKS[:2]
    kinds = {kind for kind, _ in BLOCKS}
    assert kinds <= {'commands', 'one script', 'nodes that fly together', 'nodes'}, kinds


def test_the_readme_is_a_newcomers_page_whose_links_resolve():
    text = (ROOT / 'README.md').read_text()
    assert len(text.splitlines()) <= 200, 'the README is at most 200 lines: move detail to docs/'
    links = re.findall(r'\]\(([^)#:]+)\)', text)
    assert links, 'no relative link found'
    missing = [link for link in links if not (ROOT / link).exists()]
    assert not missing, missing


@pytest.mark.parametrize('kind, commands, earlier', CASES)
def test_readme_block_runs_as_written(kind, commands, earlier, tmp_path):
    commands = [c for c in commands if c != SETUP_LINE]
    skipped = [c for c in commands if excluded(c)]
    commands = [c for c in commands if not excluded(c)]
    for command in skipped:
        print(f'excluded: {command}: {excluded(command)}')
    if not commands:
        pytest.skip(f'nothing to run here: {skipped}')
    if kind == 'commands':
        lines, dry_runs = [], 0
        for command in commands:
            if command in earlier and not command.startswith('mkdir '):   # folders: per block
                print(f'ran above: {command}')
                continue
            dry_runs += bool(flown_elsewhere(command))
            if flown_elsewhere(command):
                print(f'--dry-run: {command}: flown by {flown_elsewhere(command)}')
            line = prepared(command, tmp_path)
            lines += [f'echo {shlex.quote("$ " + line)}', line]
        if not lines:
            pytest.skip('every command ran in an earlier block')
        script = '\n'.join(lines)
        process = run_in_fresh_shell(f'set -e\n{script}')
        output = process.communicate(timeout=900)[0]
        assert process.returncode == 0, f'{script}\n{output[-4000:]}'
        # Each dry run printed what it would fly (then its graph, a line per node).
        assert len(re.findall(r'^\S+: \d+ drones, ', output, re.M)) == dry_runs, output[-3000:]
    elif kind == 'one script':
        script = '\n'.join(prepared(c, tmp_path) for c in commands)
        process = run_in_fresh_shell(f'set -e\n{script}')
        output = process.communicate(timeout=900)[0]
        assert process.returncode == 0, f'{script}\n{output[-4000:]}'
    elif kind == 'nodes that fly together':
        fly_together(commands)
    else:
        for command in commands:
            comes_up_and_stays_up(command)


def fly_together(commands):
    """Start every node at once; the drone must take off and fly towards the goal."""
    topic = next(f'{ns}/odom' for c in commands for ns in re.findall(r'__ns:=(\S+)', c))
    probe = Probe(topic)
    processes = [run_in_fresh_shell(c) for c in commands]
    try:
        def flown():
            if not probe.positions:
                return False
            start, now = np.array(probe.positions[0]), np.array(probe.positions[-1])
            goal = np.array([3.0, 3.0])
            return now[2] > 0.3 and (np.linalg.norm(start[:2] - goal)
                                     - np.linalg.norm(now[:2] - goal)) > 1.0

        flew = probe.spin_until(flown, timeout_s=120)
        died = [(c, p.returncode) for c, p in zip(commands, processes, strict=True)
                if p.poll() is not None]
    finally:
        outputs = [stop(p) for p in processes]
        probe.close()
    logs = '\n'.join(f'$ {c}\n{o[-1500:]}' for c, o in zip(commands, outputs, strict=True))
    assert not died, f'{died}\n{logs}'
    assert flew, f'the drone did not fly ({len(probe.positions)} odometry messages, last '\
                 f'{probe.positions[-1:]})\n{logs}'
    errors = [line for line in logs.splitlines() if '[ERROR]' in line or 'Traceback' in line]
    assert not errors, logs


def comes_up_and_stays_up(command, timeout_s=120, stay_s=3.0):
    """Start a node alone: it must come up (its first report on /diagnostics: constructed, its
    model loaded, its executor spinning), still run ``stay_s`` later and log no error."""
    ns = re.search(r'__ns:=(\S+)', command).group(1)
    probe = Probe()
    process = run_in_fresh_shell(command)
    try:
        def up():
            return process.poll() is not None or any(
                name.startswith(f'{ns}/') for name in probe.reporting)

        came_up = probe.spin_until(up, timeout_s) and process.poll() is None
        if came_up:
            probe.spin_until(lambda: process.poll() is not None, stay_s)
        alive = process.poll() is None
    finally:
        output = stop(process)
        probe.close()
    assert came_up, f'{command} never reported on /diagnostics ({process.returncode})\n' \
                    f'{output[-3000:]}'
    assert alive, f'{command} exited with {process.returncode}\n{output[-3000:]}'
    errors = [line for line in output.splitlines() if '[ERROR]' in line or 'Traceback' in line]
    assert not errors, f'{command}\n{output[-3000:]}'


if __name__ == '__main__':   # list what would run: python tests/test_readme.py
    for kind, commands in BLOCKS:
        print(f'[{kind}]')
        for command in commands:
            if command == SETUP_LINE:
                continue
            why = excluded(command)
            print(f'  {"-" if why else "+"} {prepared(command, Path("/tmp/x"))}'
                  + (f'   # excluded: {why}' if why else ''))
    sys.exit(0)
