"""Files installed with the packages (scenarios, configs, models), found by name or path."""

import os
from pathlib import Path


def share_dir(package):
    """Return the installed share directory of ``package``, or its source folder as fallback.

    The source fallback (``src/<package>``, next to this package's source) lets the cores run
    from a plain checkout without a colcon build.
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # noqa: BLE001 - not installed, or no ament index at all
        source = Path(__file__).resolve().parents[3] / package   # src/<package>
        return source


def resolve_file(name_or_path, package, folder, suffix, kind):
    """Return the path of ``name_or_path``: an existing file, or ``<share>/<folder>/NAME<suffix>``.

    Raises FileNotFoundError with a one-line message listing the installed names.
    """
    candidate = Path(os.path.expanduser(str(name_or_path)))
    if candidate.is_file():
        return candidate
    directory = share_dir(package) / folder
    named = directory / f'{candidate.name}{suffix}'
    if candidate.suffix == '' and named.is_file():
        return named
    available = sorted(p.stem for p in directory.glob(f'*{suffix}')) if directory.is_dir() else []
    raise FileNotFoundError(
        f'{kind} {str(name_or_path)!r} not found: give a file path or one of '
        f'{", ".join(available) or "(none installed)"}')


def scenario_path(name_or_path):
    """Return the path of a scenario YAML given by path or by installed name."""
    return resolve_file(name_or_path, 'swarm_sim', 'config/scenarios', '.yaml', 'scenario')


def reward_config_path():
    """Return the path of the installed reward constants (config/reward.yaml)."""
    return share_dir('swarm_sim') / 'config' / 'reward.yaml'


def mission_path(name_or_path):
    """Return the path of a mission YAML given by path or by installed name."""
    return resolve_file(name_or_path, 'swarm_sim', 'config/missions', '.yaml', 'mission')
