"""
Boids demonstration files: writing and validated reading of the ``.npz`` schema.

Schema version 1 (the contract with the GNN trainer):

=================  =========================  ============================================
key                dtype, shape               meaning
=================  =========================  ============================================
``states``         float32 (B, T, E, 2*dim)   per entity [x, y, vx, vy] (2D) [m], [m/s]
``kinds``          int8 (E,)                  0 goal, 1 obstacle, 2 boid; order: the goal,
                                              the M obstacles, then the boids
``mask``           bool (B, E)                entity present (False for padded boids and obstacles)
``radii``          float32 (B, E)             obstacle radius, boid comfort size, 0 for goal
``n_boids``        int32 (B,)                 boids present per trajectory
``dt``             float64 ()                 time between states [s]
``seed``           int64 ()                   generator seed
``dim``            int64 ()                   2 or 3
``params``         unicode ()                 JSON of the generator parameters
``schema_version`` int64 ()                   1
=================  =========================  ============================================

Padded boids come last and their states are 0; the goal and obstacles are static (velocity 0).
Files are written deterministically (fixed zip timestamps), so the same arrays give the same
bytes, and atomically (temporary file in the target directory, then ``os.replace``).
"""

from dataclasses import dataclass
import json
import os
from pathlib import Path
import tempfile
import zipfile

import numpy as np


SCHEMA_VERSION = 1
KIND_GOAL = 0
KIND_OBSTACLE = 1
KIND_BOID = 2

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_CHECK_CHUNK = 1024
_KEYS = ('states', 'kinds', 'mask', 'radii', 'n_boids', 'dt', 'seed', 'dim', 'params',
         'schema_version')


class DatasetError(ValueError):
    """A demonstration file that does not follow the schema."""


@dataclass(frozen=True)
class Demonstrations:
    """
    Contents of a demonstration file (arrays as in the module docstring).

    ``states``, ``mask`` and ``radii`` follow the entity order goal, obstacles, boids.
    """

    states: np.ndarray
    kinds: np.ndarray
    mask: np.ndarray
    radii: np.ndarray
    n_boids: np.ndarray
    dt: float
    seed: int
    dim: int
    params: dict

    @property
    def n_obstacles(self) -> int:
        """Number of obstacle entities M."""
        return int(np.count_nonzero(self.kinds == KIND_OBSTACLE))

    @property
    def boid_slice(self) -> slice:
        """Entity slice of the boids."""
        return slice(1 + self.n_obstacles, len(self.kinds))

    @property
    def obstacle_slice(self) -> slice:
        """Entity slice of the obstacles."""
        return slice(1, 1 + self.n_obstacles)

    def boid_states(self):
        """Return (B, T, N, 2*dim) boid states and (B, N) boid mask."""
        return self.states[:, :, self.boid_slice], self.mask[:, self.boid_slice]

    def to_arrays(self) -> dict:
        """Arrays to write, keyed as in the schema."""
        return {
            'states': self.states,
            'kinds': self.kinds,
            'mask': self.mask,
            'radii': self.radii,
            'n_boids': self.n_boids,
            'dt': np.float64(self.dt),
            'seed': np.int64(self.seed),
            'dim': np.int64(self.dim),
            'params': np.array(json.dumps(self.params, sort_keys=True)),
            'schema_version': np.int64(SCHEMA_VERSION),
        }


def entity_kinds(n_obstacles: int, n_boids: int) -> np.ndarray:
    """Kinds vector (E,) int8 for one goal, ``n_obstacles`` obstacles and ``n_boids`` boids."""
    return np.array([KIND_GOAL] + [KIND_OBSTACLE] * n_obstacles + [KIND_BOID] * n_boids,
                    dtype=np.int8)


def open_atomic(path):
    """
    Create the temporary file that ``commit_atomic`` later moves onto ``path``.

    Opening it first makes an unwritable destination fail before any work is done.
    Returns the temporary path; raises OSError with the destination in the message.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    if path.is_dir():
        raise IsADirectoryError(f'output path {path} is a directory; give a file name')
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    except OSError as exc:
        raise OSError(f'cannot write to directory {directory} ({exc.strerror}); create it or '
                      'choose another output path') from exc
    os.close(fd)
    return Path(tmp)


def commit_atomic(tmp, path):
    """Move a finished temporary file onto its destination (atomic on one file system)."""
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def discard(tmp):
    """Remove a temporary file if it is still there."""
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def write_npz(target, arrays: dict):
    """Write arrays as an uncompressed ``.npz`` with fixed timestamps to a path or file."""
    with zipfile.ZipFile(target, 'w', compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f'{key}.npy', date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            with zf.open(info, 'w', force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def save(path, data: Demonstrations, tmp=None):
    """
    Validate and write ``data`` to ``path`` atomically.

    ``tmp`` may be a temporary file from ``open_atomic`` (created early to fail fast); it is
    removed if anything goes wrong.
    """
    arrays = data.to_arrays()
    validate(arrays, source='dataset to write')
    tmp = open_atomic(path) if tmp is None else Path(tmp)
    try:
        write_npz(tmp, arrays)
        commit_atomic(tmp, path)
    except BaseException:
        discard(tmp)
        raise


def load(path) -> Demonstrations:
    """Read and validate a demonstration file; raises DatasetError saying what is wrong."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except FileNotFoundError as exc:
        raise DatasetError(f'{path}: no such file') from exc
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DatasetError(f'{path}: not a readable .npz file ({exc})') from exc
    validate(arrays, source=str(path))
    try:
        params = json.loads(str(arrays['params']))
    except json.JSONDecodeError as exc:
        raise DatasetError(f'{path}: params is not valid JSON ({exc})') from exc
    return Demonstrations(
        states=arrays['states'], kinds=arrays['kinds'], mask=arrays['mask'],
        radii=arrays['radii'], n_boids=arrays['n_boids'], dt=float(arrays['dt']),
        seed=int(arrays['seed']), dim=int(arrays['dim']), params=params)


def validate(arrays: dict, source: str = 'dataset'):
    """Check arrays against schema version 1; raise DatasetError naming the first problem."""
    def fail(message):
        raise DatasetError(f'{source}: {message}')

    missing = [k for k in _KEYS if k not in arrays]
    if missing:
        fail(f'missing key(s) {", ".join(missing)}; regenerate it with boids_expert generate')
    version = arrays['schema_version']
    if np.ndim(version) != 0 or int(version) != SCHEMA_VERSION:
        fail(f'schema_version {version} is not supported (expected {SCHEMA_VERSION})')
    for key in ('dt', 'seed', 'dim', 'params'):
        if np.ndim(arrays[key]) != 0:
            fail(f'{key} must be a scalar, got shape {np.shape(arrays[key])}')
    dim = int(arrays['dim'])
    if dim not in (2, 3):
        fail(f'dim must be 2 or 3, got {dim}')
    if not float(arrays['dt']) > 0.0:
        fail(f'dt must be > 0, got {arrays["dt"]}')
    if arrays['params'].dtype.kind != 'U':
        fail('params must be a unicode string holding JSON')

    states, kinds, mask, radii, n_boids = (arrays[k] for k in
                                           ('states', 'kinds', 'mask', 'radii', 'n_boids'))
    expect = {'states': np.float32, 'kinds': np.int8, 'mask': np.bool_, 'radii': np.float32,
              'n_boids': np.int32}
    for key, dtype in expect.items():
        if arrays[key].dtype != dtype:
            fail(f'{key} has dtype {arrays[key].dtype}, expected {np.dtype(dtype)}')
    if states.ndim != 4 or states.shape[-1] != 2 * dim:
        fail(f'states must have shape (B, T, E, {2 * dim}), got {states.shape}')
    b, t, e, _ = states.shape
    if b < 1 or t < 2:
        fail(f'states needs at least 1 trajectory and 2 steps, got shape {states.shape}')
    for key, shape in (('kinds', (e,)), ('mask', (b, e)), ('radii', (b, e)), ('n_boids', (b,))):
        if arrays[key].shape != shape:
            fail(f'{key} must have shape {shape}, got {arrays[key].shape}')

    m = int(np.count_nonzero(kinds == KIND_OBSTACLE))
    n = e - 1 - m
    if n < 1 or not np.array_equal(kinds, entity_kinds(m, n)):
        fail('kinds must be one goal (0), then the obstacles (1), then at least one boid (2)')
    if not mask[:, 0].all():
        fail('mask must be True for the goal')
    boid_mask = mask[:, 1 + m:]
    if np.any(boid_mask[:, 1:] & ~boid_mask[:, :-1]):
        fail('padded boids (mask False) must come after the present ones')
    if not np.array_equal(boid_mask.sum(axis=1), n_boids):
        fail('n_boids does not match the number of present boids in mask')
    for lo in range(0, b, _CHECK_CHUNK):  # chunks keep the temporaries small on big files
        chunk = states[lo:lo + _CHECK_CHUNK]
        if not np.isfinite(chunk).all():
            fail('states contains NaN or infinity')
        absent = ~mask[lo:lo + _CHECK_CHUNK, None, :]
        if np.any(np.where(absent[..., None], chunk, 0.0)):
            fail('states of padded boids must be 0')
        if np.any(chunk[:, :, :1 + m, dim:]):
            fail('goal and obstacle velocities must be 0 (they are static)')
    if not np.isfinite(radii).all() or np.any(radii < 0):
        fail('radii must be finite and >= 0')
