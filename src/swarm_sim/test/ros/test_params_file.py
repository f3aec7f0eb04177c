"""``--ros-args --params-file FILE``: values reach the nodes, mistakes are one line, files agree.

The shipped ``config/params/*.yaml`` are generated from the node classes' ``PARAMS``
(:mod:`swarm_sim.tools.params_files`); these tests fail when the two drift apart.
"""

from importlib.metadata import entry_points
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from swarm_testing import spin_until

from swarm_sim.core.resources import scenario_path
from swarm_sim.core.scenario import load_scenario
from swarm_sim.core.spec import EpisodeSpec
from swarm_sim.ros.nodes.pid_node import PidNode
from swarm_sim.ros.params import (
    check_overrides,
    ConfigError,
    read_params_file,
    section_matches,
)
from swarm_sim.tools.bringup import check_params_file, ComposedGraph, plan_graph
from swarm_sim.tools.params_files import expected_files, graph_nodes, SOURCE_DIR


def write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


#: /**: holds a key of the simulator's (ignored by the PID) and one of the PID's.
GOOD = '''\
/**:
  ros__parameters:
    n_drones: 3
    wait_for_controller: false
/**/pid:
  ros__parameters:
    max_speed: 1.25
    ctrl_hz: 10
'''


def pid_process(params_file, *extra, ns='/drone7'):
    return subprocess.Popen(
        [sys.executable, '-m', 'swarm_sim.ros.nodes.pid_node', '--ros-args', '-r',
         f'__ns:={ns}', '--params-file', params_file, *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_files_values_reach_a_node_process(tmp_path):
    process = pid_process(write(tmp_path, GOOD))
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        probe = rclpy.create_node('params_probe', context=context)
        executor.add_node(probe)
        client = AsyncParameterClient(probe, '/drone7/pid')
        assert spin_until(executor, client.services_are_ready, timeout_s=30.0), \
            process.poll() is None or process.communicate()
        future = client.get_parameters(['max_speed', 'ctrl_hz', 'wait_for_controller',
                                        'reject_speed'])
        assert spin_until(executor, future.done, timeout_s=10.0)
        values = [parameter_value_to_python(v) for v in future.result().values]
        assert values == [1.25, 10, False, 20.0]   # the last one at its default
    finally:
        process.terminate()
        process.communicate(timeout=10)
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def test_a_files_values_reach_a_node_in_process_and_the_graphs_win_composed(tmp_path):
    path = write(tmp_path, GOOD)
    context = Context()
    rclpy.init(context=context, args=['test', '--ros-args', '--params-file', path])
    try:
        node = PidNode(context=context, namespace='/drone0')
        check_overrides(node, [path])   # n_drones of /** is the simulator's: no error
        assert node.get_parameter('max_speed').value == 1.25
        assert node.get_parameter('ctrl_hz').value == 10
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    scenario = load_scenario(scenario_path('deployment'), {'n_drones': 1})
    specs = [spec for spec in plan_graph('', scenario, EpisodeSpec(controller='boids'),
                                               params_file=path)
             if spec.label in ('/drone0/pid', '/drone0/noise_relay')]
    assert specs and all(spec.ros_args()[5:7] == ['--params-file', path] for spec in specs)
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    graph = ComposedGraph(specs, executor, context)
    try:
        graph.start()
        pid = next(node for spec, node in graph.nodes.items() if spec.name == 'pid')
        assert pid.get_parameter('max_speed').value == 1.25        # the file's
        assert pid.get_parameter('ctrl_hz').value == scenario.ctrl_hz   # the graph's
        assert pid.get_parameter('wait_for_controller').value is False
    finally:
        graph.stop()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


BAD = [
    ('/**/pid:\n  ros__parameters:\n    max_sped: 1.0\n', (), ["'max_sped'", "'max_speed'"]),
    ('/drone7/pid:\n  ros__parameters:\n    n_drones: 3\n', (), ["'n_drones'", '/drone7/pid']),
    ('/**:\n  ros__parameters:\n    kp_xyz: 3.0\n', (), ["'kp_xyz'", 'no node of the stack']),
    ('/**/pid:\n  ros__parameters:\n    max_speed: 1.0\n', ('-p', 'max_sped:=1.0'),
     ["'max_sped'", '-p']),
    ('/**/pid:\n  ros__parameters:\n    pid_hz: forty\n', (), ['pid_hz', 'an integer']),
    ('/**/pid:\n  ros__parameters:\n    pid_hz: 40.0\n', (), ['pid_hz', 'an integer']),
    ('/**/pid:\n  ros__parameters:\n    max_speed: 1\n', (), ['max_speed', 'write 1.0']),
    ('/**/pid:\n  max_speed: 1.0\n', (), ['ros__parameters']),
    ('/drone*/pid:\n  ros__parameters:\n    max_speed: 1.0\n', (), ['not a node name']),
    ('/**/pid: [\n', (), ['not valid YAML']),
]


def test_a_wrong_key_type_or_layout_is_one_error_line_and_status_2(tmp_path):
    processes = [pid_process(write(tmp_path, text, f'bad{i}.yaml'), *extra)
                 for i, (text, extra, _) in enumerate(BAD)]
    for process, (text, _, words) in zip(processes, BAD, strict=True):
        try:
            _, stderr = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            pytest.fail(f'the node did not exit on {text!r}')
        errors = [line for line in stderr.splitlines() if line.startswith('error:')]
        assert process.returncode == 2 and len(errors) == 1, (text, stderr)
        assert all(word in errors[0] for word in words), (text, errors[0])
        assert 'Traceback' not in stderr, stderr


def test_the_wildcard_forms_rcl_takes_match_as_rcl_does():
    # What rcl (Jazzy) itself gives these nodes, tried one by one; '/drone*/pid' it rejects.
    names = ['/sim', '/pid', '/swarm/metrics', '/drone0/pid', '/drone0/controller']
    for pattern, matched in [('/**', names), ('/**/*', names),
                             ('/**/pid', ['/drone0/pid', '/pid']), ('/*/pid', ['/drone0/pid']),
                             ('**/pid', ['/drone0/pid', '/pid']), ('drone0/pid', ['/drone0/pid']),
                             ('/drone0/*', ['/drone0/pid', '/drone0/controller']),
                             ('/*', ['/sim', '/pid']), ('/swarm/metrics', ['/swarm/metrics']),
                             ('/*/*', ['/swarm/metrics', '/drone0/pid', '/drone0/controller'])]:
        for fqn in names:
            assert section_matches(pattern, fqn) == (fqn in matched), (pattern, fqn)


def shipped(name):
    return SOURCE_DIR / name


def test_the_shipped_files_list_every_parameter_at_its_default():
    expected = expected_files()
    nodes = {f'{ep.name.partition(".")[2]}.yaml': ep.load()
             for ep in entry_points(group='swarm_stack.nodes')}
    assert sorted(p.name for p in SOURCE_DIR.glob('*.yaml')) == sorted(expected) == \
        sorted(nodes), 'run python -m swarm_sim.tools.params_files'
    for name, cls in nodes.items():
        (pattern, values), = read_params_file(shipped(name))
        defaults = {param.name: param.default for param in cls.PARAMS}
        assert values == defaults, f'{name} disagrees with {cls.__name__}.PARAMS'
        assert [type(v) for v in values.values()] == [type(v) for v in defaults.values()]
        assert shipped(name).read_text() == expected[name], \
            f'{name} is out of date: run python -m swarm_sim.tools.params_files'


def test_every_node_starts_with_its_shipped_file():
    started = time.monotonic()
    nodes = graph_nodes()
    kinds = list(entry_points(group='swarm_stack.nodes'))
    assert len(kinds) >= 6   # sim, metrics, relay, PID, GNN and Boids controllers at least
    for ep in kinds:
        package, _, executable = ep.name.partition('.')
        spec = nodes[(package, executable)]
        path = str(shipped(f'{executable}.yaml'))
        context = Context()
        rclpy.init(context=context, args=['test', '--ros-args', '--params-file', path])
        try:
            node = ep.load()(context=context, namespace=spec.namespace)
            check_overrides(node, [path])
            (_, values), = read_params_file(path)
            assert sorted(node._parameter_overrides) == sorted(values), ep.name  # all matched
            for name, value in values.items():
                assert node.get_parameter(name).value == value, (ep.name, name)
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
    assert time.monotonic() - started < 60


def test_swarm_up_checks_the_file_against_the_graph_before_starting(tmp_path):
    scenario = load_scenario(scenario_path('deployment'), {'n_drones': 2})
    check_params_file(write(tmp_path, GOOD), scenario, 'gnn')
    for text, words in [
            ('/**/controller:\n  ros__parameters:\n    preset: x\n', ['/drone0/controller',
                                                                   "'preset'"]),
            ('/**:\n  ros__parameters:\n    max_speed: 2\n', ['max_speed', 'write 2.0']),
            ('/sim:\n  ros__parameters:\n    realtime_factor: 500.0\n', ['/sim', 'maximum'])]:
        with pytest.raises(ConfigError) as error:
            check_params_file(write(tmp_path, text), scenario, 'gnn')
        assert all(word in str(error.value) for word in words), str(error.value)
    # What the graph sets itself never reaches the node: not checked.
    check_params_file(write(tmp_path, '/**:\n  ros__parameters:\n    pid_hz: 40.0\n'),
                      scenario, 'gnn')


def test_swarm_up_params_file_mistake_is_one_line_and_status_2(tmp_path, capsys):
    from swarm_sim.tools.swarm_up import main

    for text, word in [(None, 'No such file'),
                       ('/**/pid:\n  ros__parameters:\n    max_sped: 1.0\n', "'max_sped'")]:
        path = tmp_path / 'missing.yaml' if text is None else write(tmp_path, text)
        assert main(['--params-file', str(path), '--output', str(tmp_path / 'run'),
                     '--drones', '2']) == 2
        errors = [line for line in capsys.readouterr().err.splitlines() if line]
        assert len(errors) == 1 and errors[0].startswith('error: --params-file: ') \
            and word in errors[0], errors
