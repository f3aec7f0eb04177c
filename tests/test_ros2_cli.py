"""`ros2 topic|node|param` of the stand-in (scripts/lib/ros2_standin.py) against running nodes.

One graph serves the module: the noise relay of drone 0 (``ros2 run swarm_sim noise_relay``, real
time) and a small publisher of the truth it relays, /swarm/world latched once and /swarm/states
best effort at 20 Hz, with values the tests look for. Each verb runs as a user runs it, in a
subprocess; independent ones run side by side to keep the module fast. Without a daemon each
call discovers the graph anew, and a running participant may answer it only at its next
announcement (every 3 s): the list verbs and topic info, which wait 3 s by default, get 4 s.
"""

from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml


TESTING = Path(__file__).resolve().parents[1] / 'src' / 'swarm_sim' / 'test'
SPIN = ['--spin-time', '4']
RELAY = '/drone0/noise_relay'
GOAL = {'x': 3.25, 'y': -1.5, 'z': 0.5}
POSITIONS = [1.0, 2.0, 0.5, 3.0, 4.0, 0.5]
RATE_HZ = 20.0

# The truth the relay needs: a world (latched, published once) and states on its time grid.
PUBLISHER = f'''
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from swarm_msgs.msg import SwarmState, World
from swarm_sim.ros import qos
from swarm_sim.ros.codec import fill_world

sys.path.insert(0, sys.argv[2])   # the folder of swarm_testing
from swarm_testing import sample_world  # noqa: E402

rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node('cli_test_publisher')
world = replace(sample_world(), goal=np.array([{GOAL['x']}, {GOAL['y']}, {GOAL['z']}]))
node.create_publisher(World, '/swarm/world', qos.LATCHED).publish(fill_world(World(), 0.0, world))
states = node.create_publisher(SwarmState, '/swarm/states', qos.SENSOR_STATE)
ready = Path(sys.argv[1])
step = 0


def tick():
    global step
    msg = SwarmState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * 50_000_000, 1_000_000_000)
    msg.header.frame_id = 'world'
    msg.step = step
    msg.ids = [0, 1]
    msg.positions = {POSITIONS}
    msg.velocities = [0.0] * 6
    msg.flags = [1, 1]
    states.publish(msg)
    step += 1
    if not ready.exists() and node.count_subscribers('/swarm/states') and \\
            node.count_publishers('/drone0/observed_states'):
        ready.write_text('ready')


node.create_timer({1.0 / RATE_HZ}, tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
'''


def ros2(*args, timeout=60):
    """Run ``ros2 ARGS`` to the end; return the completed process (text)."""
    return subprocess.run([shutil.which('ros2'), *args], capture_output=True, text=True,
                          timeout=timeout)


def ros2_all(commands):
    """Run several ``ros2`` commands side by side; return {command: completed process}."""
    with ThreadPoolExecutor(max_workers=len(commands)) as pool:
        futures = {command: pool.submit(ros2, *command) for command in commands}
        return {command: future.result() for command, future in futures.items()}


def stop(process, timeout=15):
    """End a child process: SIGINT, then SIGKILL if it does not go."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


BAD_INPUT = {
    ('topic', 'info', '/no/such/topic', '--spin-time', '1'): "unknown topic '/no/such/topic'",
    ('topic', 'info', 'bad name'): "invalid topic name 'bad name'",
    ('topic', 'echo', '/swarm/states', 'no_pkg/msg/Nope'): "unknown message type 'no_pkg",
    ('topic', 'echo', '/swarm/states', '--once', '--field', 'nope'): "has no field 'nope'",
    ('topic', 'echo', '/no/such/topic', '--spin-time', '1'): "topic '/no/such/topic' not found",
    ('topic', 'hz', '/no/such/topic', '--spin-time', '1'): "topic '/no/such/topic' not found",
    # a volatile reader misses the latched world: an explicit QoS wins over the publishers'
    ('topic', 'echo', '/swarm/world', '--once', '--qos-durability', 'volatile', '--timeout',
     '2'): 'no message on /swarm/world within 2 s',
    ('node', 'info', '/no_such_node', '--spin-time', '1'): "unable to find node '/no_such_node'",
    ('param', 'get', '/no_such_node', 'x', '--timeout', '1'): "node '/no_such_node' not found",
    ('param', 'set', '/no_such_node', 'x', '1', '--timeout', '1'): "node '/no_such_node' not",
    ('param', 'get', RELAY, 'no_such_param'): "parameter 'no_such_param' is not set",
}
SUBSCRIBING_BAD_INPUT = [command for command in BAD_INPUT if '--qos-durability' in command]


#: The graph behind these commands flies in real time, and `topic hz` measures its rate: alone.
pytestmark = pytest.mark.serial


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """The running relay and publisher; yields once the relay passes the truth on."""
    folder = tmp_path_factory.mktemp('ros2_cli')
    script, ready = folder / 'publisher.py', folder / 'ready'
    script.write_text(PUBLISHER)
    commands = {
        # The script imports swarm_testing: its folder goes on the script's path.
        'publisher': [sys.executable, str(script), str(ready), str(TESTING)],
        'relay': [shutil.which('ros2'), 'run', 'swarm_sim', 'noise_relay', '--ros-args', '-r',
                  '__ns:=/drone0', '-p', 'clock:=realtime'],
    }
    children = []
    with ExitStack() as logs:
        try:
            for name, command in commands.items():
                log = logs.enter_context(open(folder / f'{name}.log', 'w'))
                children.append(subprocess.Popen(command, stdout=log, stderr=log))
            deadline = time.monotonic() + 60
            while not ready.exists() and time.monotonic() < deadline:
                assert all(child.poll() is None for child in children), \
                    [(folder / f'{name}.log').read_text() for name in commands]
                time.sleep(0.1)
            assert ready.exists(), 'the relay and the publisher never found each other'
            yield folder
        finally:
            for child in children:
                stop(child)


@pytest.fixture(scope='module')
def views(graph):
    """What the verbs print about the graph, run side by side in two batches.

    The first batch subscribes to nothing, so that it counts only the graph's own endpoints;
    the second echoes and times topics.
    """
    quiet = [
        ('topic', 'list', *SPIN),
        ('topic', 'list', '-t', *SPIN),
        ('topic', 'list', '-v', *SPIN),
        ('topic', 'info', '/swarm/states', *SPIN),
        ('topic', 'info', '-v', '/swarm/world', *SPIN),
        ('node', 'list', *SPIN),
        ('node', 'info', RELAY, *SPIN),
        ('param', 'list', RELAY),
        ('param', 'list', '--param-type', '--filter', '.*_sigma', *SPIN),
        *[command for command in BAD_INPUT if command not in SUBSCRIBING_BAD_INPUT],
    ]
    listening = [
        ('topic', 'echo', '/swarm/states', '--once', '--timeout', '30'),
        ('topic', 'echo', '/swarm/world', '--once', '--timeout', '30', '--field', 'goal'),
        ('topic', 'echo', '/drone0/observed_states', '--once', '--timeout', '30', '--no-arr'),
        ('topic', 'hz', '/swarm/states', '--duration', '3'),
        *SUBSCRIBING_BAD_INPUT,
    ]
    return {**ros2_all(quiet), **ros2_all(listening)}


def output(views, *command):
    """The stdout of a command of ``views``, which must have succeeded."""
    result = views[command]
    assert result.returncode == 0, (command, result.stderr)
    return result.stdout


def first_document(text):
    """The first YAML document of `ros2 topic echo` (each ends with a line '---')."""
    assert '\n---\n' in f'\n{text}', text
    return yaml.safe_load(text.split('---\n')[0])


def test_topic_list_shows_the_running_topics(views):
    topics = output(views, 'topic', 'list', *SPIN).splitlines()
    for topic in ('/swarm/states', '/swarm/world', '/drone0/observed_states',
                  '/drone0/observed_world', '/diagnostics', '/parameter_events', '/rosout'):
        assert topic in topics
    assert topics == sorted(topics)
    typed = output(views, 'topic', 'list', '-t', *SPIN).splitlines()
    assert '/swarm/states [swarm_msgs/msg/SwarmState]' in typed
    assert '/diagnostics [diagnostic_msgs/msg/DiagnosticArray]' in typed
    published, subscribed = output(views, 'topic', 'list', '-v', *SPIN).split('\n\n')[:2]
    assert published.startswith('Published topics:\n')
    assert ' * /swarm/states [swarm_msgs/msg/SwarmState] 1 publisher' in published
    assert subscribed.startswith('Subscribed topics:\n')
    assert ' * /swarm/world [swarm_msgs/msg/World] 1 subscriber' in subscribed


def test_topic_info_counts_the_endpoints(views):
    assert output(views, 'topic', 'info', '/swarm/states', *SPIN) == (
        'Type: swarm_msgs/msg/SwarmState\nPublisher count: 1\nSubscription count: 1\n')
    verbose = output(views, 'topic', 'info', '-v', '/swarm/world', *SPIN)
    assert verbose.startswith('Type: swarm_msgs/msg/World\n\nPublisher count: 1\n\n')
    publisher, subscription = verbose.split('Subscription count: 1\n\n')
    assert 'Node name: cli_test_publisher\nNode namespace: /\n' in publisher
    assert '  Reliability: RELIABLE\n' in publisher
    assert '  Durability: TRANSIENT_LOCAL\n' in publisher
    assert 'Node name: noise_relay\nNode namespace: /drone0\n' in subscription
    assert 'Endpoint type: SUBSCRIPTION\n' in subscription


def test_topic_echo_decodes_best_effort_and_latched_messages(views):
    states = first_document(output(views, 'topic', 'echo', '/swarm/states', '--once',
                                   '--timeout', '30'))
    assert list(states) == ['header', 'step', 'ids', 'positions', 'velocities', 'orientations',
                            'flags', 'world_version']
    assert states['header']['frame_id'] == 'world'
    assert states['ids'] == [0, 1] and states['positions'] == POSITIONS
    assert states['flags'] == [1, 1] and states['orientations'] == []
    # Published once, before this subscriber existed: only a transient local reader gets it.
    goal = first_document(output(views, 'topic', 'echo', '/swarm/world', '--once', '--timeout',
                                 '30', '--field', 'goal'))
    assert goal == GOAL
    relayed = first_document(output(views, 'topic', 'echo', '/drone0/observed_states',
                                    '--once', '--timeout', '30', '--no-arr'))
    assert relayed['positions'] == '<sequence type: double, length: 6>'
    assert relayed['ids'] == '<sequence type: int32, length: 2>'


def test_topic_hz_measures_the_published_rate(views):
    text = output(views, 'topic', 'hz', '/swarm/states', '--duration', '3')
    reports = re.findall(r'average rate: (\d+\.\d{3})\n\tmin: \d+\.\d{3}s max: \d+\.\d{3}s '
                         r'std dev: \d+\.\d{5}s window: (\d+)\n', text)
    assert reports, text
    rate, window = float(reports[-1][0]), int(reports[-1][1])
    assert 0.3 * RATE_HZ <= rate <= 3 * RATE_HZ, text
    assert window >= 5, text


def test_node_list_and_info(views):
    nodes = output(views, 'node', 'list', *SPIN).splitlines()
    assert RELAY in nodes and '/cli_test_publisher' in nodes
    assert not [n for n in nodes if '_ros2cli' in n], nodes   # its own node is hidden
    info = output(views, 'node', 'info', RELAY, *SPIN)
    sections = re.split(r'^  (\w+(?: \w+)?):\n', info, flags=re.MULTILINE)
    assert sections[0] == f'{RELAY}\n'
    named = dict(zip(sections[1::2], sections[2::2], strict=True))
    assert list(named) == ['Subscribers', 'Publishers', 'Service Servers', 'Service Clients',
                           'Action Servers', 'Action Clients']
    assert '    /swarm/states: swarm_msgs/msg/SwarmState\n' in named['Subscribers']
    assert '    /swarm/world: swarm_msgs/msg/World\n' in named['Subscribers']
    assert '    /drone0/observed_states: swarm_msgs/msg/SwarmState\n' in named['Publishers']
    assert (f'    {RELAY}/set_parameters: rcl_interfaces/srv/SetParameters\n'
            in named['Service Servers'])
    assert named['Action Servers'] == '\n'   # an empty section is an empty line, as in ros2cli


def test_param_list(views):
    names = output(views, 'param', 'list', RELAY).splitlines()
    for name in ('position_sigma', 'velocity_sigma', 'model', 'delay_steps', 'use_sim_time'):
        assert f'  {name}' in names
    typed = output(views, 'param', 'list', '--param-type', '--filter', '.*_sigma', *SPIN)
    assert f'{RELAY}:\n  goal_sigma (type: double)\n' in typed
    assert '  position_sigma (type: double)\n' in typed
    assert '  model' not in typed and 'cli_test_publisher' not in typed


def test_param_set_and_get_round_trip_with_yaml_typed_values(graph):
    # The relay keeps these values to the end of the module: nothing after reads them.
    good = [('position_sigma', '0.25'), ('delay_steps', '2'), ('model', 'uniform')]
    refused = [('position_sigma', '-1.0'),   # out of the relay's range
               ('position_sigma', '-1'),     # an integer, not a double
               ('delay_steps', '0.5')]       # a double, not an integer
    sets = ros2_all([('param', 'set', RELAY, name, value) for name, value in good + refused])
    for (name, value), result in zip(good + refused, sets.values(), strict=True):
        if (name, value) in good:
            assert result.returncode == 0, (name, value, result.stderr)
            assert result.stdout == 'Set parameter successful\n'
        else:
            assert result.returncode == 1, (name, value, result.stdout)
            assert result.stdout == ''
            assert result.stderr.startswith('Setting parameter failed: '), result.stderr
            assert len(result.stderr.splitlines()) == 1
    assert 'expected' in sets['param', 'set', RELAY, 'delay_steps', '0.5'].stderr
    gets = ros2_all([('param', 'get', RELAY, 'position_sigma'),
                     ('param', 'get', RELAY, 'delay_steps'),
                     ('param', 'get', RELAY, 'model'),
                     ('param', 'get', RELAY, 'model', '--hide-type')])
    assert [result.stdout for result in gets.values()] == [
        'Double value is: 0.25\n', 'Integer value is: 2\n', 'String value is: uniform\n',
        'uniform\n'], [result.stderr for result in gets.values()]


@pytest.mark.parametrize('command', list(BAD_INPUT), ids=' '.join)
def test_bad_input_is_one_error_line(views, command):
    result = views[command]
    assert result.returncode == 1, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), result.stderr
    assert BAD_INPUT[command] in lines[0]
    assert result.stdout == ''


def test_ctrl_c_ends_echo_and_hz_cleanly(graph, tmp_path):
    outputs = {verb: (tmp_path / f'{verb}.out', tmp_path / f'{verb}.err') for verb in
               ('echo', 'hz')}
    processes = {}
    with ExitStack() as files:
        try:
            for verb, (out, err) in outputs.items():
                processes[verb] = subprocess.Popen(
                    [shutil.which('ros2'), 'topic', verb, '/swarm/states'],
                    stdout=files.enter_context(open(out, 'w')),
                    stderr=files.enter_context(open(err, 'w')))
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not (
                    '---' in outputs['echo'][0].read_text()
                    and 'average rate' in outputs['hz'][0].read_text()):
                time.sleep(0.2)
            for process in processes.values():
                process.send_signal(signal.SIGINT)
            codes = {verb: process.wait(timeout=15) for verb, process in processes.items()}
        finally:
            for process in processes.values():
                if process.poll() is None:
                    process.kill()
                    process.wait()
    assert codes == {'echo': 0, 'hz': 0}, {v: e.read_text() for v, (_, e) in outputs.items()}
    for _, err in outputs.values():
        assert err.read_text() == ''
    documents = outputs['echo'][0].read_text().split('---\n')
    assert len(documents) >= 2 and documents[-1] == ''
    assert yaml.safe_load(documents[0])['positions'] == POSITIONS
    assert 'average rate: ' in outputs['hz'][0].read_text()


@pytest.mark.parametrize('verb, options', [
    (('topic', 'list'), ['--show-types', '--spin-time']),
    (('topic', 'info'), ['--verbose', '--spin-time']),
    (('topic', 'echo'), ['--once', '--field', '--no-arr', '--qos-reliability',
                         '--qos-durability', '--timeout', 'transient local']),
    (('topic', 'hz'), ['--window', '--duration', '(stand-in)']),
    (('node', 'list'), ['--all', '--spin-time']),
    (('node', 'info'), ['--include-hidden', '--spin-time']),
    (('param', 'list'), ['--param-type', '--filter', '--timeout']),
    (('param', 'get'), ['--hide-type', '--timeout', 'Double value is: 0.3']),
    (('param', 'set'), ['YAML', 'Setting parameter failed', '--timeout']),
], ids=lambda value: ' '.join(value) if isinstance(value, tuple) else None)
def test_each_verb_explains_itself(verb, options):
    result = ros2(*verb, '--help')
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: ros2 {" ".join(verb)} ')
    text = ' '.join(result.stdout.split())
    for option in options:
        assert option in text, (option, result.stdout)


def test_the_stand_in_imports_no_rclpy_for_run_and_pkg():
    path = Path(shutil.which('ros2'))
    result = subprocess.run([sys.executable, '-X', 'importtime', str(path), 'pkg', 'prefix',
                             'swarm_sim'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'rclpy' not in result.stderr
