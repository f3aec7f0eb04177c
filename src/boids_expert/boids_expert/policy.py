"""Factory of the Boids baseline policy, by preset name or generator YAML path (no ROS)."""

from boids_expert.boids import BoidsPolicy
from boids_expert.config import load_config, preset_path, PRESETS


def make_policy(model='default'):
    """Return the :class:`BoidsPolicy` of a preset (``default``, ``scaled``, ``thesis``) or a YAML.

    Raises ValueError (one line) for an unknown preset or a bad file.
    """
    try:
        path = preset_path(model) if model in PRESETS else model
        return BoidsPolicy(load_config(path).boids)
    except OSError as error:
        raise ValueError(f'Boids preset {model!r}: {error.strerror or error}') from None
