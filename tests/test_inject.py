"""``ros2 run swarm_sim inject --all`` against a graph whose relays appear late, or never.

The simulator and the relays are composed in this process (no PIDs, no controllers: the
simulator steps on without them and publishes its states); ``inject`` runs as a user runs it,
in a subprocess. Seen: ``inject --all`` changed the first relay it saw and exited 0.
"""

import shutil
import subprocess

import pytest
import rclpy
from rclpy.parameter import Parameter
from swarm_testing import spin_until, write_scenario

from swarm_sim.ros.nodes.noise_relay_node import NoiseRelayNode
from swarm_sim.ros.nodes.sim_node import SimNode


THREE = [[-1.0, 1.0], [-1.0, 0.5], [-1.0, 0.0]]
SIGMA = 0.3


def _inject(*args):
    return subprocess.Popen([shutil.which('ros2'), 'run', 'swarm_sim', 'inject', '--all',
                             '--sigma', str(SIGMA), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


class Graph:
    """A simulator of three drones and the relays started so far, on one executor."""

    def __init__(self, context, executor, tmp_path):
        self.context, self.executor = context, executor
        scenario = write_scenario(tmp_path, THREE, duration=600.0)
        self.sim = SimNode(context=context, parameter_overrides=[
            Parameter('scenario', value=scenario), Parameter('startup_timeout_s', value=0.0)])
        self.probe = rclpy.create_node('probe', context=context)
        self.relays = {}
        for node in (self.sim, self.probe):
            executor.add_node(node)

    def start_relay(self, i):
        relay = NoiseRelayNode(context=self.context, namespace=f'/drone{i}')
        self.relays[i] = relay
        self.executor.add_node(relay)

    def sigma(self, i):
        return self.relays[i].get_parameter('position_sigma').value

    def nodes(self):
        return {name for name, _ in self.probe.get_node_names_and_namespaces()}

    def run(self, process, late, timeout_s=120.0):
        """Start the ``late`` relays once ``process`` runs; spin until it exits."""
        assert spin_until(self.executor, lambda: 'swarm_inject' in self.nodes(), timeout_s=60.0)
        # Late for the old inject: it took the relays seen at its first sight of one.
        spin_until(self.executor, lambda: process.poll() is not None, timeout_s=2.0)
        for i in late:
            self.start_relay(i)
        assert spin_until(self.executor, lambda: process.poll() is not None, timeout_s=timeout_s)
        out, err = process.communicate(timeout=10)
        return process.returncode, out.splitlines(), err

    def stop(self):
        for node in (*self.relays.values(), self.probe, self.sim):
            self.executor.remove_node(node)
            node.destroy_node()


@pytest.fixture
def graph(ros_context, executor, tmp_path):
    graph = Graph(ros_context, executor, tmp_path)
    try:
        yield graph
    finally:
        graph.stop()


def _changed(lines):
    return sorted(line.split(':')[0] for line in lines if line.startswith('/drone'))


def test_inject_all_waits_for_every_drones_relay(graph):
    graph.start_relay(0)
    process = _inject('--timeout', '60')
    code, out, err = graph.run(process, late=(1, 2))
    assert code == 0, err
    assert _changed(out) == [f'/drone{i}/noise_relay' for i in range(3)], out
    assert out[-1] == 'changed 3 of 3 relays', out
    spin_until(graph.executor, lambda: False, timeout_s=0.2)
    assert [graph.sigma(i) for i in range(3)] == [SIGMA] * 3


def test_inject_all_names_the_relay_that_never_came(graph):
    graph.start_relay(0)
    process = _inject('--timeout', '15')
    code, out, err = graph.run(process, late=(1,))
    assert code == 1, (out, err)
    assert _changed(out) == ['/drone0/noise_relay', '/drone1/noise_relay'], (out, err)
    assert out[-1] == 'changed 2 of 3 relays', out
    errors = [line for line in err.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and '/drone2/noise_relay' in errors[0], err
    assert 'drone0' not in errors[0] and 'drone1' not in errors[0], err
    spin_until(graph.executor, lambda: False, timeout_s=0.2)
    assert [graph.sigma(0), graph.sigma(1)] == [SIGMA, SIGMA]


def test_inject_all_without_a_simulator_says_so():
    result = subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'inject', '--all',
                             '--sigma', '0.3', '--timeout', '2'], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 1
    assert result.stderr.startswith('error: no simulator found within 2 s'), result.stderr
    assert 'ROS_DOMAIN_ID' in result.stderr
