"""The one node lifecycle of the stack (Jazzy idiom), with ``--help`` and clean error lines."""

import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from swarm_sim.ros.params import (
    check_overrides,
    ConfigError,
    help_text,
    read_params_file,
    ros_params_files,
)


def run_node(node_class, args=None, prog=None):
    """Run ``node_class()`` until shutdown; return the process exit status.

    ``node_class`` carries ``PARAMS`` (a list of :class:`swarm_sim.ros.params.Param`) and a
    docstring, which make up its ``--help``. A :class:`ConfigError` at start-up ends the process
    with one ``error:`` line and status 2 instead of a traceback; so does a parameter given
    (``--params-file``, ``-p``) that the node does not declare
    (:func:`swarm_sim.ros.params.check_given` says when a wildcard section's is ignored).
    """
    argv = sys.argv if args is None else args
    params_files = ros_params_files(argv)
    try:
        for path in params_files:   # before rcl reads them: its errors are long and cryptic
            read_params_file(path)
        user_args = remove_ros_args(args=argv)[1:]
    except ConfigError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except RuntimeError as error:   # rclpy's RCLError: a --ros-args rcl does not take
        print(f'error: {_rcl_message(error)}', file=sys.stderr)
        return 2
    if '-h' in user_args or '--help' in user_args:
        doc = (node_class.__doc__ or '').strip()
        print(help_text(prog or node_class.__name__, doc, node_class.PARAMS))
        return 0
    if user_args:
        print(f'error: unexpected arguments {user_args}; parameters are given as '
              '--ros-args -p NAME:=VALUE (see --help)', file=sys.stderr)
        return 2
    # SIGINT / SIGTERM end the loop below between callbacks: rclpy's own handler raises
    # KeyboardInterrupt inside whatever callback runs, which the executor logs as FATAL.
    stop = []
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    node = executor = None
    try:
        node = node_class()
        check_overrides(node, params_files)
        executor = make_executor(os.environ.get('SWARM_EXECUTOR', 'events'))
        executor.add_node(node)
        # A loop of spin_once: EventsExecutor.spin() has been seen to stall here.
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _rcl_message(error):
    """Return rcl's error message on one line, without its source locations."""
    return ' '.join(str(error).split(', at /')[0].split()) + ' (see --help)'


def make_executor(kind='events', context=None):
    """Return an executor: 'events' (rclpy's EventsExecutor) or 'single' (SingleThreaded)."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f'unknown executor {kind!r}: use events or single')
