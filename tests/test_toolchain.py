"""The workspace's own tooling: the `ros2` stand-in and the set-up script's error messages."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest


ROOT = Path(__file__).resolve().parents[1]
ENV_SH = ROOT / 'scripts' / 'lib' / 'env.sh'


def _ros2(*args, timeout=60):
    ros2 = shutil.which('ros2')
    assert ros2, 'no ros2 on PATH: scripts/lib/env.sh installs the stand-in into .venv'
    return subprocess.run([ros2, *args], capture_output=True, text=True, timeout=timeout)


def test_ros2_run_resolves_an_installed_entry_point():
    result = _ros2('run', 'swarm_sim', 'sim_node', '--help')
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout.lower()


def test_ros2_pkg_lists_the_workspace_executables():
    result = _ros2('pkg', 'executables', 'swarm_sim')
    assert result.returncode == 0, result.stderr
    assert 'swarm_sim sim_node' in result.stdout.splitlines()


@pytest.mark.parametrize('args, expected', [
    (('run', 'no_such_package', 'x'), "package 'no_such_package' not found"),
    (('run', 'swarm_sim', 'no_such_exe'), "no executable 'no_such_exe' in package 'swarm_sim'"),
])
def test_ros2_run_wrong_invocation_is_one_clear_line(args, expected):
    result = _ros2(*args)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], result.stderr


def _env_sh(snippet, env=None):
    return subprocess.run(['bash', '-c', f'set -euo pipefail; . "{ENV_SH}"; {snippet}'],
                          capture_output=True, text=True, timeout=60, env=env)


def test_broken_venv_is_reported_with_the_fix(tmp_path):
    venv = tmp_path / '.venv'
    (venv / 'bin').mkdir(parents=True)
    (venv / 'bin' / 'python').write_text('not a program')
    result = _env_sh(f'SWARM_VENV={venv}; swarm_setup_venv')
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'broken' in lines[0] and 'rm -rf' in lines[0], result.stderr


def test_missing_cmake_is_reported_with_the_fix(tmp_path):
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    for tool in ('bash', 'dirname', 'cat', 'sha256sum', 'cut', 'find', 'sort'):
        path = shutil.which(tool)
        if path:
            os.symlink(path, bin_dir / tool)
    env = {'PATH': str(bin_dir), 'HOME': str(tmp_path)}
    result = subprocess.run(
        [str(bin_dir / 'bash'), '-c', f'. "{ENV_SH}"; swarm_build'],
        capture_output=True, text=True, timeout=60, env=env)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'cmake not found' in lines[0], result.stderr


def test_summary_fails_when_no_test_ran(tmp_path):
    (tmp_path / 'empty.xml').write_text(
        '<testsuites><testsuite name="x" tests="0" failures="0" errors="0" skipped="0"/>'
        '</testsuites>')
    result = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'lib' / 'test_summary.py'),
                             str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'total: 0 passed, 0 failed, 0 skipped' in result.stdout


def test_summary_counts_failures(tmp_path):
    (tmp_path / 'a.xml').write_text(
        '<testsuite name="a" tests="5" failures="1" errors="1" skipped="1"/>')
    result = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'lib' / 'test_summary.py'),
                             str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'total: 2 passed, 2 failed, 1 skipped' in result.stdout
