"""One episode in one vocabulary: :class:`EpisodeSpec`, its YAML form and its node parameters.

An episode is a scenario (with the seed, drone count, length and clock that may override the
scenario file's), a controller and its model, what each drone's relay does to its view
(:class:`~swarm_sim.core.noise.NoiseParams`), how each controller filters that view
(:class:`PerceptionParams`), the shield it checks its commands with
(:class:`~swarm_sim.core.safety.SafetyParams`, or none) and the transport that flies it. The
defaults are those of the dataclasses, nowhere else.

The YAML form (``swarm_up --spec FILE``; every run folder has its resolved ``spec.yaml``)
nests the parts under their names; a key left out keeps its default, an unknown one is an
error that names the keys allowed::

    scenario: deployment
    seed: 601
    controller: gnn
    model: gnn_robust
    noise: {position_sigma: 0.8, velocity_sigma: 0.8, goal_sigma: 0.8, obstacle_sigma: 0.8}
    perception: {filter_sigma: 0.8, filter_motion: cv}
    safety: {}            # the shield with its defaults; null or left out: no shield
    mission: six_legs     # legs to fly (swarm_sim.core.mission); left out: one flight to the goal

The ROS nodes take the same settings as parameters: :func:`relay_parameters` and
:func:`controller_parameters` give them, :func:`safety_from_parameters` reads a controller's
back (the controller and markers nodes build their shield with it).
"""

from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import yaml

from swarm_sim.core.noise import NoiseParams
from swarm_sim.core.perception import MOTIONS
from swarm_sim.core.safety import SafetyParams


CLOCKS = ('lockstep', 'realtime')
TRANSPORTS = ('ros', 'inproc')
#: The SafetyParams fields a controller node takes as ``safety_<field>`` parameters; the
#: others follow from the node (``horizon_s``: its controller period) or from the drone.
SAFETY_PARAMETERS = ('distance', 'sigmas', 'gain', 'obstacle_distance', 'epsilon',
                     'handover_radius', 'handover_sigmas', 'credit_scale')


@dataclass(frozen=True)
class PerceptionParams:
    """How a controller filters its relay's view (:mod:`swarm_sim.core.perception`)."""

    filter_sigma: float = 0.0   # [m, m/s] noise the filter assumes; 0: no filter
    filter_motion: str = 'cv'   # the filter's model of the other drones' motion

    def __post_init__(self):
        if not _is_number(self.filter_sigma) or not 0 <= self.filter_sigma < float('inf'):
            raise ValueError(f'filter_sigma must be a finite number >= 0 (0: no filter), got '
                             f'{self.filter_sigma!r}')
        if self.filter_motion not in MOTIONS:
            raise ValueError(f"filter_motion must be one of {', '.join(MOTIONS)}, got "
                             f'{self.filter_motion!r}')


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything that decides one episode (see the module doc); frozen and validated."""

    scenario: str = 'deployment'     # scenario YAML: a path, or an installed one's name
    n_drones: int = 0                # 0: the scenario's
    seed: int | None = None          # None: the scenario's
    duration_s: float | None = None  # [s sim time]; None: the scenario's
    clock: str | None = None         # 'lockstep' or 'realtime'; None: the scenario's
    controller: str = 'gnn'          # a controller plug-in (swarm_sim.tools.plugins)
    model: str | None = None         # None: the controller's default (its noise model if noisy)
    noise: NoiseParams = field(default_factory=NoiseParams)
    perception: PerceptionParams = field(default_factory=PerceptionParams)
    safety: SafetyParams | None = None   # None: no shield
    transport: str = 'ros'           # 'ros': the ROS 2 graph; 'inproc': the same cores, no ROS
    mission: str | None = None       # mission YAML (a path or an installed name); None: none

    def __post_init__(self):
        if not isinstance(self.scenario, str) or not self.scenario:
            raise ValueError(f'scenario must be a name or a path, got {self.scenario!r}')
        if not _is_int(self.n_drones) or self.n_drones < 0:
            raise ValueError(f"n_drones must be an integer >= 0 (0: the scenario's), got "
                             f'{self.n_drones!r}')
        if self.seed is not None and (not _is_int(self.seed) or self.seed < 0):
            raise ValueError(f'seed must be an integer >= 0, got {self.seed!r}')
        if self.duration_s is not None and (not _is_number(self.duration_s)
                                            or not 0 < self.duration_s < float('inf')):
            raise ValueError(f'duration_s must be a positive number of seconds, got '
                             f'{self.duration_s!r}')
        if self.clock is not None and self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if not isinstance(self.controller, str) or not self.controller:
            raise ValueError(f'controller must be a name, got {self.controller!r}')
        if self.model is not None and (not isinstance(self.model, str) or not self.model):
            raise ValueError(f'model must be a name or a path, got {self.model!r}')
        if self.mission is not None and (not isinstance(self.mission, str) or not self.mission):
            raise ValueError(f'mission must be a name or a path, got {self.mission!r}')
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got "
                             f'{self.transport!r}')
        for name, kind in (('noise', NoiseParams), ('perception', PerceptionParams)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f'{name} must be a {kind.__name__}')
        if self.safety is not None and not isinstance(self.safety, SafetyParams):
            raise ValueError('safety must be a SafetyParams or None')

    @property
    def shielded(self):
        """Whether the controllers check their commands with the shield."""
        return self.safety is not None and self.safety.enabled

    def scenario_overrides(self):
        """Return the keys of the scenario file this spec overrides (``load_scenario``)."""
        overrides = {}
        for key, value in (('n_drones', self.n_drones or None), ('seed', self.seed),
                           ('duration_s', self.duration_s), ('clock', self.clock)):
            if value is not None:
                overrides[key] = value
        return overrides


def noisy_spec(sigma, filter_motion=None, safety=None, **fields):
    """Return an EpisodeSpec of relays at noise ``sigma`` and controllers that assume it.

    The relays add ``sigma`` to positions, velocities, goal and obstacles; the controllers
    filter assuming it with ``filter_motion`` (None: no filter) and shield with ``safety``
    (None: no shield). ``fields``: the spec's other fields.
    """
    return EpisodeSpec(
        noise=NoiseParams.uniform_sigma(sigma),
        perception=PerceptionParams(sigma if filter_motion else 0.0, filter_motion or 'cv'),
        safety=safety, **fields)


def spec_to_dict(spec):
    """Return the YAML form of ``spec`` as plain data (every key, defaults included)."""
    data = {f.name: getattr(spec, f.name) for f in fields(EpisodeSpec)}
    data['noise'] = asdict(spec.noise)
    data['perception'] = asdict(spec.perception)
    data['safety'] = None if spec.safety is None else asdict(spec.safety)
    return data


def spec_from_dict(data, base=None):
    """Return the EpisodeSpec of YAML-form ``data`` over ``base`` (default: the defaults).

    Raises ValueError naming the key: unknown keys (with the allowed ones), wrong types, values
    out of range. A part given as a mapping replaces only the keys it has (over ``base``'s).
    """
    base = EpisodeSpec() if base is None else base
    if not isinstance(data, dict):
        raise ValueError('top level: must be a mapping of keys')
    parts = {'noise': NoiseParams, 'perception': PerceptionParams, 'safety': SafetyParams}
    _check_keys('', data, [f.name for f in fields(EpisodeSpec)])
    changes = {}
    for key, value in data.items():
        if key not in parts:
            changes[key] = value
            continue
        if value is None and key == 'safety':
            changes[key] = None
            continue
        if not isinstance(value, dict):
            raise ValueError(f'{key}: must be a mapping of keys'
                             + (' (or null: no shield)' if key == 'safety' else ''))
        kind = parts[key]
        _check_keys(f'{key}.', value, [f.name for f in fields(kind)])
        start = getattr(base, key) or kind()
        try:
            changes[key] = replace(start, **value)
        except (ValueError, TypeError) as error:
            raise ValueError(f'{key}: {error}') from None
    try:
        return replace(base, **changes)
    except (ValueError, TypeError) as error:
        raise ValueError(str(error)) from None


def load_spec(path, base=None):
    """Load an EpisodeSpec from a YAML file; errors are one-line ``ValueError('<path>: ...')``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as error:
        raise ValueError(f'{path}: cannot read the spec: {error.strerror or error}') from None
    except yaml.YAMLError as error:
        problem = getattr(error, 'problem', None) or ' '.join(str(error).split())
        raise ValueError(f'{path}: not valid YAML: {problem}') from None
    try:
        return spec_from_dict({} if data is None else data, base)
    except ValueError as error:
        raise ValueError(f'{path}: {error}') from None


def dump_spec(spec):
    """Return the YAML text of ``spec`` (load_spec reads it back to an equal spec)."""
    return yaml.safe_dump(spec_to_dict(spec), sort_keys=False)


def relay_parameters(spec):
    """Return a noise relay's parameters ``((name, value), ...)`` for ``spec``'s channel."""
    return tuple(asdict(spec.noise).items())


def controller_parameters(spec):
    """Return a controller's perception and shield parameters ``((name, value), ...)``.

    ``filter_sigma``, ``filter_motion`` and ``safety_distance`` always (0: no shield); the
    other ``safety_*`` only where the spec's shield differs from the defaults, so that a
    ``--params-file`` may still set them.
    """
    params = [('filter_sigma', float(spec.perception.filter_sigma)),
              ('filter_motion', spec.perception.filter_motion),
              ('safety_distance', float(spec.safety.distance) if spec.shielded else 0.0)]
    if spec.shielded:
        default = SafetyParams()
        params += [(f'safety_{name}', float(getattr(spec.safety, name)))
                   for name in SAFETY_PARAMETERS[1:]
                   if getattr(spec.safety, name) != getattr(default, name)]
    return tuple(params)


def safety_from_parameters(cfg, horizon_s):
    """Return the SafetyParams of a node's ``safety_*`` parameters (``cfg``: name -> value).

    ``horizon_s``: the node's controller period [s]; a parameter the node does not have keeps
    the SafetyParams default. The inverse of :func:`controller_parameters` over the node's
    defaults.
    """
    return SafetyParams(horizon_s=horizon_s,
                        **{name: cfg[f'safety_{name}'] for name in SAFETY_PARAMETERS
                           if f'safety_{name}' in cfg})


def _check_keys(prefix, data, allowed):
    for key in data:
        if key not in allowed:
            raise ValueError(f"{prefix}{key}: unknown key (allowed: {', '.join(allowed)})")


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)
