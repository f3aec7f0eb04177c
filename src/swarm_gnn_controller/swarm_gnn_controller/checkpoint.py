"""Checkpoints: the contract between training and deployment.

A checkpoint is a ``torch.save``'d dict of plain containers and tensors only (it loads with
``weights_only=True``) holding everything needed to rebuild the model without training code::

    format, format_version        'swarm_gnn_controller.gnn_dynamics', 1
    feature_schema_version        graph.FEATURE_SCHEMA_VERSION the features were built with
    feature_config, model_config  dicts of graph.FeatureConfig / model.ModelConfig
    state_dict                    weights and normalisation buffers
    normalization                 the same statistics as lists, for humans
    dt                            time step of one prediction [s]
    train_config, metrics         how it was trained and how well it did (dicts)
    data                          the training file: path, seed, size, generator parameters

Shipped models are looked up by name (``gnn_clean``) in the installed share directory of the
package, then in ``src/swarm_gnn_controller/models/`` of the source tree.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Optional

import torch

from swarm_gnn_controller.dynamics import GnnDynamics
from swarm_gnn_controller.graph import FEATURE_SCHEMA_VERSION, FeatureConfig
from swarm_gnn_controller.model import ModelConfig


FORMAT = 'swarm_gnn_controller.gnn_dynamics'
FORMAT_VERSION = 1
PACKAGE = 'swarm_gnn_controller'


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or incompatible (one-line message)."""

    def __init__(self, message: str):
        text = ' '.join(str(message).split())
        super().__init__(text if len(text) <= 300 else text[:297] + '...')


@dataclass
class Checkpoint:
    """A loaded checkpoint: the rebuilt model plus its metadata."""

    dynamics: GnnDynamics
    source: str
    dt: float
    train_config: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)


def model_dirs() -> list:
    """Return the directories searched for shipped models, in order."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(PACKAGE)) / 'models')
    except Exception:  # noqa: BLE001 - not installed / no ament environment: use the source tree
        pass
    dirs.append(Path(__file__).resolve().parent.parent / 'models')
    return dirs


def resolve(name_or_path) -> Path:
    """Return the file of a checkpoint given as a path or as a shipped model name."""
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return path
    name = str(name_or_path)
    if os.sep not in name and '/' not in name:
        stem = name[:-3] if name.endswith('.pt') else name
        for d in model_dirs():
            candidate = d / f'{stem}.pt'
            if candidate.is_file():
                return candidate
        looked = ', '.join(str(d) for d in model_dirs())
        raise CheckpointError(f"checkpoint '{name}' not found (not a file; looked for "
                              f'{stem}.pt in: {looked})')
    raise CheckpointError(f"checkpoint '{name}' not found")


def save_checkpoint(path, dynamics: GnnDynamics, dt: float, train_config: Optional[dict] = None,
                    metrics: Optional[dict] = None, data: Optional[dict] = None) -> None:
    """Write ``dynamics`` and its metadata to ``path`` (float32 weights, CPU tensors)."""
    state = {k: v.detach().to('cpu').clone() for k, v in dynamics.state_dict().items()}
    torch.save({
        'format': FORMAT,
        'format_version': FORMAT_VERSION,
        'feature_schema_version': FEATURE_SCHEMA_VERSION,
        'feature_config': dynamics.features.to_dict(),
        'model_config': dynamics.model_config.to_dict(),
        'state_dict': state,
        'normalization': dynamics.normalization_stats(),
        'dt': float(dt),
        'train_config': dict(train_config or {}),
        'metrics': dict(metrics or {}),
        'data': dict(data or {}),
        'torch_version': str(torch.__version__),
    }, str(path))


def load_checkpoint(name_or_path, device='cpu') -> Checkpoint:
    """Rebuild the model of a checkpoint; raise CheckpointError on any problem."""
    path = resolve(name_or_path)
    try:
        raw = torch.load(str(path), map_location=device, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same user error
        reason = f'{type(exc).__name__}: {exc}'
        raise CheckpointError(f'cannot read checkpoint {path}: {reason}') from exc
    if not isinstance(raw, dict) or raw.get('format') != FORMAT:
        raise CheckpointError(f'{path} is not a {PACKAGE} checkpoint')
    if raw.get('format_version') != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {raw.get('format_version')}, "
                              f'this package reads {FORMAT_VERSION}')
    if raw.get('feature_schema_version') != FEATURE_SCHEMA_VERSION:
        raise CheckpointError(f"{path}: feature schema version "
                              f"{raw.get('feature_schema_version')}, this package builds "
                              f'{FEATURE_SCHEMA_VERSION}')
    try:
        features = FeatureConfig(**raw['feature_config'])
        model = ModelConfig(**raw['model_config'])
        dynamics = GnnDynamics(features, model)
        dynamics.load_state_dict(raw['state_dict'], strict=True)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        reason = f'{type(exc).__name__}: {exc}'
        raise CheckpointError(f'{path}: incompatible checkpoint ({reason})') from exc
    dynamics.to(device).eval()
    return Checkpoint(dynamics=dynamics, source=str(path), dt=float(raw.get('dt', 0.0)),
                      train_config=raw.get('train_config', {}), metrics=raw.get('metrics', {}),
                      data=raw.get('data', {}))
