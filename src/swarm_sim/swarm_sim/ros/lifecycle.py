"""The one node lifecycle of the stack (Jazzy idiom), with ``--help`` and clean error lines."""

import math
import os
import signal
import sys
import threading
import time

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


#: How long one teardown step (an executor's shutdown, a node's destruction, rclpy's shutdown,
#: a recorder's close) may take before the process goes on without it [s wall]. rclpy has known
#: shutdown deadlocks (seen: rclpy.try_shutdown() waiting forever on a lock in
#: Context._logging_fini after a 20-drone flight); each step normally takes milliseconds.
TEARDOWN_DEADLINE_S = 10.0


class Teardown:
    """Runs teardown steps one after the other, each with a deadline.

    A step runs in a daemon thread; one that has not returned after its deadline is left
    behind with one warning line naming it (``warn``), and the rest go on. A step that raises is
    reported the same way. Once a step blocked, the process cannot end normally (the blocked
    thread holds rclpy's locks, and interpreter shutdown would wait on them): :meth:`exit`
    then ends it with ``os._exit`` after flushing stdout and stderr. ``urgent()`` (a signal came)
    shortens every later deadline to ``urgent_deadline_s``. ``deadline_s``: each step's, by
    default :data:`TEARDOWN_DEADLINE_S`.

    A step can block while holding the GIL (seen: Fast DDS spinning in
    ``DomainParticipant::set_listener`` inside rclpy's node destruction, 20 minutes at one core,
    after a SIGINT); then no Python code runs again, deadlines included. :meth:`arm_backstop`
    covers that case with ``alarm(2)``: SIGALRM's default action ends the process in the kernel,
    without the GIL, after the whole teardown's time.
    """

    def __init__(self, deadline_s=None, warn=None, urgent=None, urgent_deadline_s=1.0):
        self.deadline_s = float(TEARDOWN_DEADLINE_S if deadline_s is None else deadline_s)
        self.urgent_deadline_s = float(urgent_deadline_s)
        self.warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self.urgent = urgent or (lambda: False)
        self.blocked = []   # names of the steps that did not finish in time
        self.failed = []    # (name, error) of the steps that raised

    def run(self, name, call, deadline_s=None):
        """Run ``call()`` as the step ``name``; return whether it finished in time."""
        deadline_s = self.deadline_s if deadline_s is None else float(deadline_s)
        errors = []

        def target():
            try:
                call()
            except BaseException as error:  # noqa: BLE001 - reported, never raised here
                errors.append(error)

        thread = threading.Thread(target=target, name=f'teardown: {name}', daemon=True)
        thread.start()
        start = time.monotonic()
        end, cut = start + deadline_s, False
        while thread.is_alive():
            if self.urgent() and not cut:
                cut = True
                end = min(end, time.monotonic() + self.urgent_deadline_s)
            left = end - time.monotonic()
            if left <= 0:
                break
            thread.join(timeout=min(left, 0.1))
        if thread.is_alive():
            self.blocked.append(name)
            waited = f'{time.monotonic() - start:.1f} s, cut short by a signal' if cut else \
                f'{deadline_s:g} s'
            self.warn(f'warning: {name} did not finish within {waited}; going on without it')
            return False
        if errors:
            self.failed.append((name, errors[0]))
            self.warn(f'warning: {name} failed: {errors[0]!r}')
        return True

    def arm_backstop(self, seconds):
        """End the process (SIGALRM, by the kernel) unless :meth:`exit` comes within ``seconds``.

        Call it from the main thread before the first step.
        """
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(max(1, math.ceil(seconds)))

    def exit(self, status):
        """Return ``status``, or end the process with it now if a step blocked."""
        signal.alarm(0)   # the teardown came to its end: no backstop needed
        if self.blocked:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(status)
        return status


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
    status = 0
    try:
        node = node_class()
        check_overrides(node, params_files)
        executor = make_executor(os.environ.get('SWARM_EXECUTOR', 'events'))
        executor.add_node(node)
        # A loop of spin_once: EventsExecutor.spin() has been seen to stall here.
        while rclpy.ok() and not stop:
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as error:
        status = 2
        print(f'error: {error}', file=sys.stderr)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # Each step with a deadline: a node stuck in rclpy's shutdown still exits (a second
        # SIGINT or SIGTERM shortens the deadlines to 1 s).
        teardown = Teardown(urgent=lambda: len(stop) > 1)
        teardown.arm_backstop(3 * teardown.deadline_s + 5.0)
        if executor is not None:
            teardown.run('executor shutdown', executor.shutdown)
        if node is not None:
            teardown.run('node destruction', node.destroy_node)
        teardown.run('rclpy shutdown', rclpy.try_shutdown)
        if teardown.blocked and sys.exc_info()[0] is not None:   # a crash: say it, then go
            import traceback

            traceback.print_exc()
            teardown.exit(1)
    return teardown.exit(status)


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
