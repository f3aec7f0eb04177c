"""``--ray``: the experiments and DAgger's flights on a Ray cluster give what the local pool gives.

The cluster is a one-node Ray instance that this module starts (``ray start --head --block`` in
its own process group, 2 CPUs, no dashboard, no usage statistics, its own temporary folder and
token) and stops when its tests are done.
"""

import csv
import os
from pathlib import Path
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import pytest
import torch

from swarm_sim.runs.cluster import ClusterError, RayPool
from swarm_sim.tools import experiment


SWEEP = ['noise-sweep', '--controllers', 'boids', 'gnn_noise', '--sigmas', '0', '0.5',
         '--trials', '2', '--duration', '2', '--quiet']


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def cluster():
    """Yield (address, environment) of a local Ray head; stop it and remove its files after."""
    # Ray's socket paths must stay under 108 characters: a short folder in /tmp, not tmp_path.
    temp = Path(tempfile.mkdtemp(prefix='ray', dir='/tmp'))
    token = temp / 'token'
    token.write_text(secrets.token_hex(32))   # Ray >= 2.61 asks for a token by default
    token.chmod(0o600)
    env = {**os.environ, 'RAY_USAGE_STATS_ENABLED': '0', 'RAY_AUTH_TOKEN_PATH': str(token)}
    port = _free_port()
    log = (temp / 'ray_start.log').open('w')
    head = subprocess.Popen(
        [shutil.which('ray'), 'start', '--head', '--block', '--port', str(port),
         '--node-ip-address', '127.0.0.1', '--num-cpus', '2', '--include-dashboard=false',
         '--disable-usage-stats', '--temp-dir', str(temp)],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while 'Ray runtime started' not in (temp / 'ray_start.log').read_text():
            assert head.poll() is None, (temp / 'ray_start.log').read_text()
            assert time.monotonic() < deadline, (temp / 'ray_start.log').read_text()
            time.sleep(0.5)
        yield f'127.0.0.1:{port}', env
    finally:
        head.terminate()   # --block: ray start stops the processes it started
        try:
            head.wait(timeout=20)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        try:
            os.killpg(head.pid, signal.SIGKILL)   # anything of its process group still there
        except ProcessLookupError:
            pass
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def _experiment(args, env):
    result = subprocess.run([sys.executable, '-m', 'swarm_sim.tools.experiment', *args],
                            env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-4000:]
    return result


def _rows(folder):
    with (folder / 'trials.csv').open(newline='') as stream:
        return list(csv.DictReader(stream))


def _key(row):
    return experiment.runner._key(row)


def test_a_sweep_on_ray_writes_the_rows_of_the_process_pool_and_resumes_without_it(
        cluster, tmp_path):
    address, env = cluster
    pool, ray = tmp_path / 'pool', tmp_path / 'ray'
    _experiment([*SWEEP, '--output', str(pool), '--workers', '2'], env)
    _experiment([*SWEEP, '--output', str(ray), '--ray', address], env)
    a, b = _rows(pool), _rows(ray)
    assert len(a) == len(b) == 8
    # The pool writes rows as they finish, Ray in the order of the tasks; the same seeds give
    # the same numbers (all but the wall-clock time).
    assert [_key(r) for r in b] == [(c, m, s, 5, t) for c, m in (('boids', 'default'),
                                                               ('gnn', 'gnn_noise'))
                                    for s in ('0', '0.5') for t in (0, 1)]
    strip = [{k: v for k, v in r.items() if k != 'wall_time_s'} for r in a]
    assert sorted(strip, key=_key) == [{k: v for k, v in r.items() if k != 'wall_time_s'}
                                       for r in sorted(b, key=_key)]
    assert len({r['episode_reward'] for r in b}) > 1   # not one number for every trial
    # --ray is not part of the experiment's identity: the local pool resumes Ray's folder.
    rerun = _experiment([*SWEEP, '--output', str(ray), '--workers', '1'], env)
    assert '8 trials' in rerun.stdout
    assert _rows(ray) == b


@pytest.mark.parametrize('argv', [
    [*SWEEP, '--transport', 'ros'],
    ['generalization', '--episodes', '1', '--transport', 'ros', '--quiet'],
], ids=['noise-sweep', 'generalization'])
def test_ray_with_the_ros_transport_is_refused_with_one_line(argv, tmp_path, capsys):
    status = experiment.main([*argv, '--ray', 'auto', '--output', str(tmp_path / 'out')])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert err == ['error: --ray runs the inproc episodes on a Ray cluster; it does not go '
                   'with --transport ros (drop one of them)']
    assert not (tmp_path / 'out').exists()


def test_an_address_where_no_cluster_listens_is_one_error_line(tmp_path, capsys):
    port = _free_port()   # closed again: nothing listens there
    status = experiment.main([*SWEEP, '--controllers', 'boids', '--ray', f'127.0.0.1:{port}',
                              '--output', str(tmp_path / 'out')])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 1
    assert len(err) == 1 and err[0].startswith(f'error: --ray 127.0.0.1:{port}: no Ray head')
    with pytest.raises(ClusterError, match='no Ray head answers there'):
        RayPool(f'127.0.0.1:{port}')


def test_daggers_flights_on_ray_give_the_pools_labels_and_model(cluster, tmp_path,
                                                                monkeypatch):
    from swarm_gnn_controller.checkpoint import load_checkpoint
    from swarm_gnn_controller.training import dagger

    address, env = cluster
    monkeypatch.setenv('RAY_AUTH_TOKEN_PATH', env['RAY_AUTH_TOKEN_PATH'])
    monkeypatch.setenv('RAY_USAGE_STATS_ENABLED', '0')
    reports = {}
    for way, options in {'pool': {'workers': 2}, 'ray': {'ray': address}}.items():
        reports[way] = dagger.dagger(dagger.DaggerConfig(
            model='gnn_clean', out=str(tmp_path / f'{way}.pt'), rounds=1, episodes_per_round=2,
            duration_s=2.0, epochs_per_round=1, threads=1, progress=False, **options))
    keep = ('seeds', 'closed_loop_error', 'labels_this_round', 'contact_free', 'all_at_goal',
            'train_loss', 'labels_total')
    rounds = {way: [{k: r.get(k) for k in keep} for r in report['rounds']]
              for way, report in reports.items()}
    assert rounds['pool'] == rounds['ray']
    assert rounds['ray'][0]['labels_this_round'] > 0
    pool, ray = (load_checkpoint(tmp_path / f'{way}.pt').dynamics.state_dict()
                 for way in ('pool', 'ray'))
    assert all(torch.equal(pool[name], ray[name]) for name in pool)
