"""The controller grammar (``gnn_robust+kf+shield``) and the EpisodeSpec of a trial."""

import argparse
import re


#: The GNN that ``generalization`` flies by default (shielded, as swarm_up flies it, and bare),
#: beside the anchor.
DEFAULT_GNN = 'gnn_general_fast'
#: The expert every ``generalization`` run flies: the Boids rules the default GNN imitates
#: (boids_expert's ``general_fast`` preset: the ``scaled`` rules at 1.5 m/s with the
#: benchmark's sampling).
ANCHOR = 'boids:general_fast'


FILTERED = '+kf'       # suffix: the observations go through the Kalman filter
FILTERED_IMM = '+imm'  # suffix: ... through the interacting multiple model filter
SHIELDED = '+shield'   # suffix: the commands go through the safety shield
_FILTER_SUFFIXES = {FILTERED: 'cv', FILTERED_IMM: 'imm'}   # suffix -> filter motion


def controller_spec(text):
    """Return (controller, model) of ``boids``, ``boids:PRESET``, ``gnn_NAME``, ``gnn:PATH``.

    A ``+kf`` suffix (``gnn_noise+kf``) filters the controller's observations with
    :class:`swarm_sim.core.perception.ObservationFilter` tuned to each trial's sigma; a ``+shield``
    suffix checks its commands with the safety shield (:mod:`swarm_sim.core.safety`, default
    parameters); ``gnn_noise+kf+shield`` does both. ``+imm`` in place of ``+kf`` filters with
    the interacting multiple model filter (``ObservationFilter(motion='imm')``). The suffixes
    stay on the controller (``gnn+kf+shield``), so the rows and plots keep the variants apart.
    """
    base, filtered, shielded = split_suffixes(text)
    if re.search(r'\+[A-Za-z]+$', base):   # not in a path: gnn:/runs/a+b/model.pt
        raise argparse.ArgumentTypeError(
            f'controller {text!r}: unknown or repeated suffix; use +kf or +imm and/or +shield, '
            'once each')
    if filtered or shielded:
        controller, model = controller_spec(base)
        return controller + suffixes(filtered, shielded), model
    if text == 'boids':
        return 'boids', 'default'
    if text.startswith('boids:'):
        return 'boids', text.split(':', 1)[1]
    if text.startswith('gnn:'):
        return 'gnn', text.split(':', 1)[1]
    if text.startswith('gnn_'):
        return 'gnn', text
    raise argparse.ArgumentTypeError(
        f'controller {text!r}: use boids, boids:PRESET, gnn_NAME (a shipped model) or gnn:PATH, '
        'with +kf (or +imm) to filter the observations and/or +shield for the safety shield')


def split_suffixes(text):
    """Return (text without its suffixes, filter motion, +shield given), in either order.

    The filter motion is ``'cv'`` for ``+kf``, ``'imm'`` for ``+imm`` and None without a
    filter: ``gnn+kf+shield`` -> ``('gnn', 'cv', True)``. Both filters at once stay in the text
    (:func:`controller_spec` refuses it).
    """
    found = {FILTERED: False, FILTERED_IMM: False, SHIELDED: False}
    while True:
        suffix = next((s for s in found if text.endswith(s) and not found[s]
                       and not (s in _FILTER_SUFFIXES and _filter_of(found))), None)
        if suffix is None:
            return text, _filter_of(found), found[SHIELDED]
        text, found[suffix] = text[:-len(suffix)], True


def _filter_of(found):
    return next((motion for s, motion in _FILTER_SUFFIXES.items() if found[s]), None)


def suffixes(filtered, shielded):
    """Return the canonical suffix text: ``+kf``, ``+imm``, ``+shield``, ``+kf+shield``, ...

    ``filtered`` is a filter motion (``'cv'``, ``'imm'``; True: ``'cv'``) or None/False.
    """
    motion = 'cv' if filtered is True else filtered
    text = next((s for s, m in _FILTER_SUFFIXES.items() if m == motion), '') if motion else ''
    return text + (SHIELDED if shielded else '')


def trial_spec(controller, model, sigma, seed=None, n_drones=None, duration=None,
               transport='inproc'):
    """Return the EpisodeSpec of one trial: ``controller`` with its suffixes and ``model``.

    The relays' ``sigma`` is on positions, velocities, goal and obstacles; ``+kf`` or ``+imm``
    filters assuming it, ``+shield`` shields with the shield's defaults.
    """
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import noisy_spec

    kind, filtered, shielded = split_suffixes(controller)
    return noisy_spec(sigma, filtered, SafetyParams() if shielded else None, controller=kind,
                      model=model, seed=seed, n_drones=n_drones or 0, duration_s=duration,
                      transport=transport)
