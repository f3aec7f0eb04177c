"""``ros2 run swarm_sim drone_stack FILE``: one drone's relay, controller and PID in one process.

``swarm_up --per-drone`` starts one of these per drone, as a drone's own computer would run its
flight stack, beside the simulator's and the metrics node's processes. ``FILE`` is a JSON list
of the nodes to compose, each ``{"package", "executable", "name", "namespace", "params":
[[name, value], ...], "params_file"}`` (what :func:`swarm_sim.tools.bringup.plan_graph` plans;
:func:`write_stack` writes it). The nodes share one executor (``SWARM_EXECUTOR``: events or
single) until SIGINT or SIGTERM; a node that cannot start is one ``error:`` line and exit 2.
"""

from dataclasses import asdict, dataclass
import json
import os
from pathlib import Path
import signal
import sys


@dataclass(frozen=True)
class StackSpec:
    """One process of ``swarm_up --per-drone``: the nodes of drone ``drone_id``.

    It stands for its nodes in :class:`swarm_sim.tools.bringup.ProcessGraph` (the same fields
    a NodeSpec gives it): ``label`` ``/drone<i>/stack``, started as ``drone_stack FILE``.
    """

    drone_id: int
    members: tuple   # the NodeSpecs of the drone
    spec_file: str   # where write_stack puts them
    package: str = 'swarm_sim'
    executable: str = 'drone_stack'
    params_file: str | None = None
    is_simulator: bool = False

    @property
    def label(self):
        """``/drone<i>/stack``: a ``--prefix`` glob such as ``/drone[01]/*`` matches it."""
        return f'/drone{self.drone_id}/stack'

    def ros_args(self):
        """Return the arguments after the executable: the stack's file."""
        return [self.spec_file]


def group_by_drone(specs, folder):
    """Return ``specs`` with each drone's nodes as one :class:`StackSpec` (files in ``folder``)."""
    out, stacks = [], {}
    for spec in specs:
        if spec.drone_id is None:
            out.append(spec)
            continue
        if spec.drone_id not in stacks:
            stacks[spec.drone_id] = []
            out.append(spec.drone_id)   # its place in the start order
        stacks[spec.drone_id].append(spec)
    return [StackSpec(s, tuple(stacks[s]), str(Path(folder) / f'drone{s}_stack.json'))
            if isinstance(s, int) else s for s in out]


def write_stack(stack):
    """Write ``stack``'s nodes to its JSON file (before its process starts)."""
    path = Path(stack.spec_file)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([asdict(member) for member in stack.members], indent=1))


def read_stack(path):
    """Return the NodeSpecs of a stack file; ValueError (one line) if it cannot be used."""
    from swarm_sim.tools.bringup import NodeSpec

    try:
        items = json.loads(Path(path).read_text())
        return [NodeSpec(item['package'], item['executable'], item['name'], item['namespace'],
                         tuple(tuple(p) for p in item['params']), item.get('params_file'))
                for item in items]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f'{path}: not a drone stack file: {error}') from None


def main(args=None):
    """Entry point: compose the nodes of a stack file; returns the exit status."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from swarm_sim.ros.lifecycle import make_executor, Teardown
    from swarm_sim.ros.params import ConfigError
    from swarm_sim.tools.bringup import ComposedGraph

    argv = sys.argv[1:] if args is None else list(args)
    if len(argv) != 1 or argv[0] in ('-h', '--help'):
        print(__doc__.split('\n\n')[0] if argv[:1] in (['-h'], ['--help']) else
              'error: give one drone stack file (swarm_up --per-drone writes them)',
              file=sys.stdout if argv[:1] in (['-h'], ['--help']) else sys.stderr)
        return 0 if argv[:1] in (['-h'], ['--help']) else 2
    try:
        specs = read_stack(argv[0])
    except ValueError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    stop = []
    rclpy.init(args=['drone_stack'], signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    executor = make_executor(os.environ.get('SWARM_EXECUTOR', 'events'))
    graph = ComposedGraph(specs, executor)
    status = 0
    try:
        graph.start()
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as error:
        status = 2
        print(f'error: {error}', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        teardown = Teardown(urgent=lambda: len(stop) > 1)
        teardown.arm_backstop(3 * teardown.deadline_s + 5.0)
        teardown.run('node destruction', graph.stop)
        teardown.run('executor shutdown', executor.shutdown)
        teardown.run('rclpy shutdown', rclpy.try_shutdown)
    return teardown.exit(status)


if __name__ == '__main__':
    sys.exit(main())
