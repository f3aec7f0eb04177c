"""The Boids expert's configuration: YAML presets of the rules and of the scenario sampling.

A preset file has a ``boids`` section (:class:`boids_expert.boids.BoidsParams`) and a ``sampling``
section (:class:`SamplingParams`, the generator's random initial conditions); ``extends: PRESET``
starts from another file. The policy and the controller node read the ``boids`` part; the
demonstration generator (:mod:`boids_expert.generate`) both.
"""

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
import math
from pathlib import Path
from typing import Any

import numpy as np

from boids_expert.boids import BoidsParams, check_config_keys, read_yaml


PRESETS = {'default': 'boids_default.yaml', 'thesis': 'boids_thesis.yaml',
           'scaled': 'boids_scaled.yaml', 'general': 'boids_general.yaml',
           'general_fast': 'boids_general_fast.yaml'}
_RANGES = ('goal_low', 'goal_high', 'altitude', 'start_distance', 'approach_angle_deg',
           'initial_speed', 'obstacle_fraction', 'obstacle_offset', 'obstacle_radius')
_NON_NEGATIVE_RANGES = ('altitude', 'start_distance', 'initial_speed', 'obstacle_fraction',
                        'obstacle_radius')


@dataclass(frozen=True)
class SamplingParams:
    """
    Distribution of random initial conditions (lengths [m], speeds [m/s], angles [deg]).

    A scenario: goal uniform in the box ``goal_low``..``goal_high`` (x, y); swarm centre at
    ``start_distance`` from the goal, the swarm-to-goal direction at ``approach_angle_deg``
    from +x; boids in random cells of a square grid of pitch ``formation_spacing`` (jittered,
    never closer than ``formation_min_gap``, the grid randomly rotated), each with a random
    horizontal velocity of magnitude in ``initial_speed``; obstacles at ``obstacle_fraction`` of
    the way from swarm centre to goal, shifted sideways by ``obstacle_offset``, radius in
    ``obstacle_radius``; ``n_obstacles`` is a count or a range ``[low, high]`` drawn per
    scenario (absent obstacles are masked out). In 3D the swarm centre and the goal get
    altitudes in ``altitude`` and the obstacles sit on the line between them. Every range is
    ``[low, high]``, drawn uniformly.
    """

    dim: int
    min_agents: int
    max_agents: int
    n_obstacles: int
    goal_low: tuple
    goal_high: tuple
    altitude: tuple
    start_distance: tuple
    approach_angle_deg: tuple
    formation_spacing: float
    formation_min_gap: float
    initial_speed: tuple
    obstacle_fraction: tuple
    obstacle_offset: tuple
    obstacle_radius: tuple

    def __post_init__(self):
        def fail(name, message):
            raise ValueError(f'sampling parameter {name!r} {message}')

        counts = self.n_obstacles
        if isinstance(counts, (list, tuple)):
            if (len(counts) != 2 or any(isinstance(c, bool) or not isinstance(c, (int, np.integer))
                                        or c < 0 for c in counts) or counts[0] > counts[1]):
                fail('n_obstacles', f'must be an integer >= 0 or a range [low, high] of them, '
                     f'got {list(counts)!r}')
            object.__setattr__(self, 'n_obstacles', (int(counts[0]), int(counts[1])))
        integers = ['dim', 'min_agents', 'max_agents']
        if not isinstance(self.n_obstacles, tuple):
            integers.append('n_obstacles')
        for name in integers:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                fail(name, f'must be an integer, got {value!r}')
            if value < 0:
                fail(name, f'must be >= 0, got {value}')
            object.__setattr__(self, name, int(value))
        if self.dim not in (2, 3):
            fail('dim', f'must be 2 or 3, got {self.dim}')
        if self.min_agents < 1:
            fail('min_agents', f'must be >= 1, got {self.min_agents}')
        if self.max_agents < self.min_agents:
            fail('max_agents', f'({self.max_agents}) must be >= min_agents '
                 f'({self.min_agents})')
        for name in ('formation_spacing', 'formation_min_gap'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                fail(name, f'must be a number, got {value!r}')
            if not math.isfinite(value) or value < 0:
                fail(name, f'must be a finite number >= 0, got {value}')
            object.__setattr__(self, name, float(value))
        if not self.formation_min_gap < self.formation_spacing:
            fail('formation_min_gap', f'({self.formation_min_gap}) must be smaller than '
                 f'formation_spacing ({self.formation_spacing})')
        for name in _RANGES:
            value = getattr(self, name)
            if (not isinstance(value, (list, tuple)) or len(value) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               and math.isfinite(v) for v in value)):
                fail(name, f'must be a list [low, high] of two finite numbers, got {value!r}')
            low, high = float(value[0]), float(value[1])
            if name in _NON_NEGATIVE_RANGES and low < 0:
                fail(name, f'must not be negative, got {[low, high]}')
            if name not in ('goal_low', 'goal_high') and low > high:
                fail(name, f'must have low <= high, got {[low, high]}')
            object.__setattr__(self, name, (low, high))
        if self.obstacle_fraction[1] > 1.0:
            fail('obstacle_fraction', f'must lie in [0, 1], got {list(self.obstacle_fraction)}')
        if any(lo > hi for lo, hi in zip(self.goal_low, self.goal_high, strict=True)):
            fail('goal_low', f'{list(self.goal_low)} must be <= goal_high '
                 f'{list(self.goal_high)} component-wise')

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'SamplingParams':
        """Build from a mapping; every field is required and unknown keys are refused."""
        return cls(**check_config_keys(data, [f.name for f in fields(cls)], 'sampling'))

    @property
    def obstacle_counts(self) -> tuple:
        """Return (fewest, most) obstacles per scenario."""
        if isinstance(self.n_obstacles, tuple):
            return self.n_obstacles
        return (self.n_obstacles, self.n_obstacles)

    def to_dict(self) -> dict:
        """Plain dict (JSON friendly, ranges as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class GeneratorConfig:
    """A whole generator config file: Boids parameters and initial-condition sampling."""

    boids: BoidsParams
    sampling: SamplingParams


def config_dir() -> Path:
    """Return the installed share/boids_expert/config, else the source tree's config folder."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('boids_expert')) / 'config'
        if share.is_dir():
            return share
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(__file__).resolve().parent.parent / 'config'


def preset_path(preset: str = 'default') -> Path:
    """Path of a shipped preset config (a key of ``PRESETS``)."""
    if preset not in PRESETS:
        raise ValueError(f'unknown preset {preset!r}; choose one of {", ".join(PRESETS)}')
    return config_dir() / PRESETS[preset]


def load_config(path=None) -> GeneratorConfig:
    """Read a generator YAML (``boids`` and ``sampling`` sections); default: the default preset.

    A top-level ``extends: PRESET`` (or a path relative to the file) starts from that config
    and overrides only the keys the file gives, section by section.
    """
    path = preset_path('default') if path is None else Path(path)
    doc = _read_sections(path, ())
    missing = [k for k in ('boids', 'sampling') if k not in doc]
    if missing:
        raise ValueError(f'config {path}: missing section(s) {", ".join(map(repr, missing))}')
    try:
        return GeneratorConfig(BoidsParams.from_dict(doc['boids']),
                               SamplingParams.from_dict(doc['sampling']))
    except (TypeError, ValueError) as exc:
        raise ValueError(f'config {path}: {exc}') from exc


def _read_sections(path: Path, chain: tuple) -> dict:
    """Return the ``boids`` / ``sampling`` sections of ``path``, with its ``extends`` merged."""
    doc = read_yaml(path)
    unknown = sorted(set(doc) - {'boids', 'sampling', 'extends'})
    if unknown:
        raise ValueError(f'config {path}: unknown section(s) {", ".join(map(repr, unknown))}; '
                         'allowed: boids, sampling, extends')
    sections = {k: doc[k] for k in ('boids', 'sampling') if k in doc}
    for name, section in sections.items():
        if not isinstance(section, Mapping):
            raise ValueError(f'config {path}: section {name!r} must be a mapping')
    if 'extends' not in doc:
        return sections
    base = str(doc['extends'])
    base_path = preset_path(base) if base in PRESETS else (path.parent / base)
    if base_path.resolve() in chain:
        raise ValueError(f'config {path}: extends {base!r} loops back to itself')
    merged = _read_sections(base_path, chain + (path.resolve(),))
    for name, section in sections.items():
        merged[name] = {**merged.get(name, {}), **section}
    return merged
