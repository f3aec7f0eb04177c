"""The one node lifecycle of the stack (Jazzy idiom), with ``--help`` and clean error lines."""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.utilities import remove_ros_args

from swarm_sim.params import ConfigError, help_text


def run_node(node_class, args=None, prog=None):
    """Run ``node_class()`` until shutdown; return the process exit status.

    ``node_class`` carries ``PARAMS`` (a list of :class:`swarm_sim.params.Param`) and a docstring,
    which make up its ``--help``. A :class:`ConfigError` at start-up ends the process with one
    ``error:`` line and status 2 instead of a traceback.
    """
    argv = sys.argv if args is None else args
    user_args = remove_ros_args(args=argv)[1:]
    if '-h' in user_args or '--help' in user_args:
        doc = (node_class.__doc__ or '').strip()
        print(help_text(prog or node_class.__name__, doc, node_class.PARAMS))
        return 0
    if user_args:
        print(f'error: unexpected arguments {user_args}; parameters are given as '
              '--ros-args -p NAME:=VALUE (see --help)', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    node = None
    try:
        node = node_class()
        rclpy.spin(node)
    except ConfigError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
