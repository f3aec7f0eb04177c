"""Plug-in lookup: the controllers, node classes and policies that the installed packages offer.

A controller package declares itself through three entry-point groups of its ``setup.py``:

- ``swarm_stack.controllers``: ``NAME = module:CONTROLLER``, a dict with the node's
  ``package`` and ``executable``, the ``model_param`` that selects its model, the
  ``default_model`` (``swarm_up --controller NAME``) and, optionally, the ``noise_model``
  it flies by default under perception noise (``swarm_up --noise S``) and whether it flies
  with the safety shield by default (``shield``);
- ``swarm_stack.nodes``: ``PACKAGE.EXECUTABLE = module:NodeClass``, for composing the graph in
  one process;
- ``swarm_stack.policies``: ``NAME = module:factory``, ``factory(model) -> policy``, the
  ROS-free policy of the in-process runner.

No package name is written here: a new controller package is found once it is installed.
"""

from dataclasses import dataclass
from importlib.metadata import entry_points


@dataclass(frozen=True)
class ControllerKind:
    """A controller implementation: its node and the parameter that selects its model."""

    package: str
    executable: str
    model_param: str
    default_model: str
    noise_model: str = ''   # the model for noisy perception; '': default_model
    shield: bool = False    # whether it flies with the safety shield unless told otherwise


def controllers():
    """Return ``{name: ControllerKind}`` of every installed controller package."""
    found = {}
    for ep in entry_points(group='swarm_stack.controllers'):
        try:
            found[ep.name] = ControllerKind(**ep.load())
        except (TypeError, ImportError, AttributeError) as error:
            raise LookupError(f'controller plug-in {ep.name!r} ({ep.value}) is broken: '
                              f'{error}') from None
    return found


def node_class(package, executable):
    """Return the node class registered as ``PACKAGE.EXECUTABLE`` in ``swarm_stack.nodes``."""
    name = f'{package}.{executable}'
    for ep in entry_points(group='swarm_stack.nodes'):
        if ep.name == name:
            return ep.load()
    raise LookupError(f'no composable node {name!r}: is package {package!r} installed?')


def policy_factory(controller):
    """Return the ROS-free policy factory ``factory(model) -> policy`` of ``controller``."""
    for ep in entry_points(group='swarm_stack.policies'):
        if ep.name == controller:
            return ep.load()
    raise LookupError(f'no policy {controller!r}: is its package installed?')
