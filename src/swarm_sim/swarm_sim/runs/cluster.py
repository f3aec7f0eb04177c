"""Episodes on a Ray cluster: the ``--ray ADDRESS|auto`` option of ``experiment`` and ``dagger``.

:class:`RayPool` stands where a ``multiprocessing`` spawn pool stands in those tools: it
connects to a running cluster (``ray.init(address=...)``; start one with ``ray start``, see
docs/cluster.md), runs a function over a list of tasks on the cluster's CPUs and hands the
results back in the order of the tasks, each worker process set up once by the same
initializer the pool would run. The caller keeps its own progress bar, updated per result.

Ray is imported only here and only when a pool is made, so a run without ``--ray`` does not
pay for it. The workers import the project's modules by name: on this machine they inherit
``PYTHONPATH`` from the shell that ran ``ray start`` (source the workspace first); on several
machines every node needs the workspace installed at the same path and sourced.
"""

import importlib
import os
import socket
import sys


class ClusterError(RuntimeError):
    """Ray is missing or the cluster cannot be reached (the message says which)."""


_STATE = {}   # per Ray worker process: the (initializer, initargs) it has run


def _call(initializer, initargs, fn, task):
    """Run ``fn(task)`` in a Ray worker, running ``initializer(*initargs)`` once per process."""
    if initializer is not None and _STATE.get('init') != (initializer, initargs):
        initializer(*initargs)
        _STATE['init'] = (initializer, initargs)
    return fn(task)


def _check_reachable(address, timeout_s=5.0):
    """Raise :class:`ClusterError` if nothing listens at ``HOST:PORT``.

    Ray itself would retry for minutes. ``auto`` and ``ray://`` addresses are left to Ray.
    """
    host, sep, port = address.rpartition(':')
    if not sep or '://' in address or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip('[]'), int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise ClusterError(f'--ray {address}: no Ray head answers there ({error}); start one '
                           'with `ray start --head` (docs/cluster.md)') from None


def _by_name(fn):
    """Return ``fn`` as an attribute of its importable module.

    Under ``python -m swarm_sim.tools.experiment`` the tool's functions live in ``__main__``,
    which Ray would pickle by value, each with its own copy of the module's globals (where the
    worker's state lives); by name, the workers import the module as the pool's workers do.
    """
    spec = getattr(sys.modules['__main__'], '__spec__', None)
    if getattr(fn, '__module__', None) != '__main__' or spec is None or not spec.name:
        return fn
    return getattr(importlib.import_module(spec.name), fn.__qualname__, fn)


class RayPool:
    """The part of ``multiprocessing.Pool`` the tools use, on a Ray cluster.

    ``imap``, ``imap_unordered``, ``close``, ``join`` and ``with``, so that a tool passes either to
    the same code. ``address`` is the cluster's ``HOST:PORT`` (``ray start --head`` prints it),
    ``auto`` (the cluster started on this machine) or a ``ray://`` client address.
    ``initializer(*initargs)`` runs once in each worker process before its first task, as the
    pool's initializer does. ``runtime_env`` (optional, Ray's own dictionary, e.g. ``working_dir``
    or ``py_modules``) ships code to nodes that do not have the workspace. Usage statistics and the
    dashboard stay off. Raises :class:`ClusterError` when Ray is not installed or the cluster is
    not reachable.
    """

    def __init__(self, address, initializer=None, initargs=(), runtime_env=None):
        os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
        _check_reachable(address)
        try:
            import ray
        except ImportError:
            raise ClusterError('--ray needs the ray package: .venv/bin/pip install -c '
                               'requirements/constraints.txt -r requirements/python.txt') from None
        try:
            ray.init(address=address, runtime_env=runtime_env, include_dashboard=False,
                     logging_level='warning')
        except (ConnectionError, ValueError, RuntimeError) as error:
            reason = (str(error).splitlines() or [repr(error)])[0]
            raise ClusterError(f'--ray {address}: cannot connect to the Ray cluster: {reason} '
                               '(docs/cluster.md)') from None
        self._ray = ray
        self._remote = ray.remote(num_cpus=1)(_call)
        self._init = (_by_name(initializer), tuple(initargs))

    def imap(self, fn, tasks):
        """Yield ``fn(task)`` for every task, in the order of ``tasks``.

        Every task is submitted at once and Ray runs as many as the cluster has CPUs; a result
        is yielded as soon as it and those before it are done. A task's exception is raised
        here. Leaving the loop early cancels the tasks not yet done.
        """
        fn = _by_name(fn)
        refs = [self._remote.remote(*self._init, fn, task) for task in tasks]
        try:
            for index, ref in enumerate(refs):
                yield self._ray.get(ref)
                refs[index] = None   # free the result in the object store
        finally:
            for ref in refs:
                if ref is not None:
                    self._ray.cancel(ref)

    def imap_unordered(self, fn, tasks):
        """:meth:`imap`: the results come in the order of the tasks, which is one order."""
        return self.imap(fn, tasks)

    def close(self):
        """Disconnect from the cluster (it keeps running); the pool cannot be used after."""
        if self._ray.is_initialized():
            self._ray.shutdown()

    def join(self):
        """Nothing to wait for after :meth:`close` (``multiprocessing.Pool``'s interface)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def worker_pool(workers, ray='', initializer=None, initargs=()):
    """Return the pool that flies a tool's episodes, or None to fly them in this process.

    ``ray`` (an address or ``auto``): a :class:`RayPool` on that cluster; else ``workers`` > 1:
    a ``multiprocessing`` spawn pool of that many processes; else None. Each worker runs
    ``initializer(*initargs)`` once. Both pools have ``imap``, ``imap_unordered``, ``close``
    and ``join``.
    """
    if ray:
        return RayPool(ray, initializer, initargs)
    if workers > 1:
        import multiprocessing

        return multiprocessing.get_context('spawn').Pool(workers, initializer, initargs)
    return None
