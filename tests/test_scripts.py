"""The workspace's own scripts: the test runner fails loudly, setup.bash gives the scripts'
environment, and a node started in the wrong clock mode says so.
"""

import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'scripts' / 'lib'))
import test_summary  # noqa: E402  (scripts/lib/test_summary.py)


def junit(folder, name, tests=3, failures=0, errors=0, skipped=0):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f'{name}.xml').write_text(
        f'<?xml version="1.0"?><testsuites><testsuite name="pytest" tests="{tests}" '
        f'failures="{failures}" errors="{errors}" skipped="{skipped}"/></testsuites>')


def summary(folder, *args, capsys):
    status = test_summary.main([str(folder), *args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_summary_passes_a_complete_run(tmp_path, capsys):
    for name in ('swarm_sim', 'system_tests'):
        junit(tmp_path, name)
    status, out, err = summary(tmp_path, '--expect', 'swarm_sim', 'system_tests',
                               '--each-suite-runs', capsys=capsys)
    assert status == 0 and err == '' and 'total: 6 passed, 0 failed, 0 skipped' in out


def test_summary_fails_and_names_a_suite_that_wrote_no_results(tmp_path, capsys):
    junit(tmp_path, 'swarm_sim')
    status, out, err = summary(tmp_path, '--expect', 'swarm_sim', 'system_tests',
                               capsys=capsys)
    assert status == 1 and 'suite system_tests wrote no results' in err
    assert 'system_tests             NO RESULTS' in out and '1 failed' in out


def test_summary_fails_when_every_test_was_skipped_or_none_ran(tmp_path, capsys):
    junit(tmp_path / 'skipped', 'swarm_sim', tests=4, skipped=4)
    status, _, err = summary(tmp_path / 'skipped', capsys=capsys)
    assert status == 1 and 'every test was skipped' in err
    junit(tmp_path / 'none', 'swarm_sim', tests=0)
    status, _, err = summary(tmp_path / 'none', capsys=capsys)
    assert status == 1 and 'no test ran' in err


def test_summary_on_a_full_run_fails_a_suite_that_ran_nothing(tmp_path, capsys):
    junit(tmp_path, 'swarm_sim')
    junit(tmp_path, 'boids_expert', tests=2, skipped=2)
    args = ['--expect', 'swarm_sim', 'boids_expert']
    assert summary(tmp_path, *args, capsys=capsys)[0] == 0   # filtered (-k): fine
    status, _, err = summary(tmp_path, *args, '--each-suite-runs', capsys=capsys)
    assert status == 1 and 'suite boids_expert ran no test' in err


def test_summary_fails_on_a_failure_and_on_an_unreadable_file(tmp_path, capsys):
    junit(tmp_path / 'failed', 'swarm_sim', failures=1)
    status, _, err = summary(tmp_path / 'failed', capsys=capsys)
    assert status == 1 and 'suite swarm_sim: 1 failed' in err
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'swarm_sim.xml').write_text('<testsuites><testsuite tests="3"')
    status, out, err = summary(tmp_path / 'cut', capsys=capsys)
    assert status == 1 and 'does not parse' in err and 'unreadable' in out


def scripts_test(tmp_path, *pytest_args):
    """Start ./scripts/test with its results in ``tmp_path``; return the process."""
    env = dict(os.environ, SWARM_TEST_RESULTS=str(tmp_path / 'results'))
    return subprocess.Popen([str(ROOT / 'scripts' / 'test'), *pytest_args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def test_scripts_test_fails_when_no_test_matches(tmp_path):
    process = scripts_test(tmp_path, '-k', 'no_such_test')
    output = process.communicate(timeout=600)[0]
    assert process.returncode != 0, output[-3000:]
    assert 'error: no test ran' in output, output[-3000:]


def test_scripts_test_fails_and_names_the_suite_whose_pytest_crashed(tmp_path):
    """The system tests' pytest is killed mid-run: no results file, and a non-zero exit."""
    process = scripts_test(tmp_path, '-k', 'test_bad_input_is_one_line')
    marker = str(tmp_path / 'results' / 'system_tests.xml')
    killed = False
    deadline = time.monotonic() + 600
    while process.poll() is None and time.monotonic() < deadline and not killed:
        found = subprocess.run(['pgrep', '-f', '--', marker], capture_output=True, text=True)
        for pid in found.stdout.split():
            os.kill(int(pid), signal.SIGKILL)
            killed = True
        time.sleep(0.2)
    output = process.communicate(timeout=600)[0]
    assert killed, f'the system tests never started\n{output[-3000:]}'
    assert process.returncode != 0, output[-3000:]
    assert 'suite system_tests wrote no results' in output, output[-3000:]


def test_stress_check_counts_each_tests_passes_over_the_runs(tmp_path):
    # No busy process beside the two runs (--hog 0): one would take a core from every other
    # test of this suite's parallel phase for the minute this test runs.
    env = dict(os.environ, SWARM_STRESS_RESULTS=str(tmp_path))
    result = subprocess.run([str(ROOT / 'scripts' / 'test-stress'), '--runs', '2', '--hog', '0',
                             '--', '-k', 'test_summary_passes_a_complete_run'], cwd=ROOT,
                            env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '| test_scripts::test_summary_passes_a_complete_run | 2 | 0 | 0 |' in result.stdout
    assert '2 runs of the system tests, 0 busy processes beside them' in result.stdout
    assert (tmp_path / 'stress.md').is_file() and len(list(tmp_path.glob('run*.xml'))) == 2
    bad = subprocess.run([str(ROOT / 'scripts' / 'test-stress'), '--runs', '0'], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith('error: --runs'), bad.stderr


def environment(script):
    """Run ``script`` in bash from a fresh login environment; return its environment."""
    venv = str(ROOT / '.venv')
    path = [p for p in os.environ['PATH'].split(':') if p and not p.startswith(venv)]
    env = {k: os.environ[k] for k in ('HOME', 'LANG', 'USER') if k in os.environ}
    env['PATH'] = ':'.join(path)
    result = subprocess.run(['bash', '-c', f'{script} >&2 && env -0'], cwd='/', env=env,
                            capture_output=True, timeout=600)
    assert result.returncode == 0, result.stderr.decode()[-3000:]
    entries = (e.decode().split('=', 1) for e in result.stdout.split(b'\0') if b'=' in e)
    return dict(entries)


#: What differs between two shells by design: the claimed domain and its lock's descriptor,
#: the shell's own bookkeeping.
PER_SHELL = {'ROS_DOMAIN_ID', 'SWARM_DOMAIN_FD', 'SHLVL', '_', 'OLDPWD', 'PWD'}


def test_setup_bash_gives_the_environment_of_the_scripts():
    setup = environment(f'source {ROOT}/scripts/setup.bash')
    scripts = environment(f'set -euo pipefail; . {ROOT}/scripts/lib/env.sh; swarm_prepare; '
                          'swarm_claim_domain_id')   # the lines ./scripts/test runs
    names = (set(setup) | set(scripts)) - PER_SHELL
    differ = {k: (setup.get(k), scripts.get(k)) for k in names if setup.get(k) != scripts.get(k)}
    assert not differ, differ
    assert str(ROOT / '.venv') in setup['AMENT_PREFIX_PATH'].split(':')   # the ROS wheels
    assert 1 <= int(setup['ROS_DOMAIN_ID']) <= 100


def test_every_shell_of_a_checkout_gets_one_domain_and_keeps_a_set_one():
    first = environment(f'source {ROOT}/scripts/setup.bash')['ROS_DOMAIN_ID']
    second = environment(f'source {ROOT}/scripts/setup.bash')['ROS_DOMAIN_ID']
    assert first == second
    kept = environment(f'export ROS_DOMAIN_ID=42; source {ROOT}/scripts/setup.bash')
    assert kept['ROS_DOMAIN_ID'] == '42'


def test_a_failing_setup_returns_non_zero_and_keeps_the_shell(tmp_path):
    """A step that fails returns from `source` with the reason; the shell lives on."""
    fake = tmp_path / 'ws'
    shutil.copytree(ROOT / 'scripts', fake / 'scripts')
    (fake / '.venv' / 'bin').mkdir(parents=True)
    (fake / '.venv' / 'bin' / 'python').write_text('not a program')   # a broken venv
    script = f'source {fake}/scripts/setup.bash; echo "status $? and the shell lives"'
    result = subprocess.run(['bash', '-c', script], env={'PATH': '/usr/bin:/bin'},
                            capture_output=True, text=True, timeout=120)
    assert 'status 1 and the shell lives' in result.stdout, result.stderr
    assert 'is broken' in result.stderr and 'rm -rf' in result.stderr, result.stderr


@pytest.mark.parametrize('node, args', [
    ('pid_node', ['-r', '__ns:=/drone0']),
    ('noise_relay', ['-r', '__ns:=/drone0']),
])
def test_a_node_in_another_clock_mode_than_the_simulator_names_the_parameter(node, args):
    """The simulator runs in real time, the node keeps its default (lockstep)."""
    ros2 = shutil.which('ros2')
    sim = subprocess.Popen([ros2, 'run', 'swarm_sim', 'sim_node', '--ros-args', '-p',
                            'n_drones:=1', '-p', 'clock:=realtime'], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    other = subprocess.Popen([ros2, 'run', 'swarm_sim', node, '--ros-args', *args],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    lines = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = other.stdout.readline()
            if not line:
                break
            lines.append(line)
            if '[ERROR]' in line:
                break
    finally:
        for process in (other, sim):
            os.killpg(process.pid, signal.SIGINT)
        for process in (other, sim):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    errors = [line for line in lines if '[ERROR]' in line]
    assert len(errors) == 1, ''.join(lines)
    assert 'runs clock:=lockstep' in errors[0] and "'-p clock:=realtime'" in errors[0], errors


def test_bench_check_fails_when_the_tables_were_measured_with_another_default_model(tmp_path):
    """``./scripts/bench --check`` (benchmarks/report.py --check): results.json names the
    default checkpoint it flew; another shipped default, or none recorded, is exit 1 with one
    line naming both."""
    sys.path.insert(0, str(ROOT / 'benchmarks'))
    try:
        import report
    finally:
        sys.path.pop(0)
    current = report.default_model()
    assert current['name'] == 'gnn_general_fast' and len(current['sha256']) == 64
    assert report.stale({'default_model': current}, current) is None
    assert 'record no default model' in report.stale({}, current)
    old = {'name': 'gnn_general', 'sha256': '0' * 64}
    assert 'measured with gnn_general (000000000000)' in report.stale({'default_model': old},
                                                                      current)
    for results, status in (({'default_model': current}, 0), ({'default_model': old}, 1)):
        path = tmp_path / 'results.json'
        path.write_text(json.dumps(results))
        run = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'report.py'), '--check',
                              '--json', str(path)], capture_output=True, text=True, timeout=60)
        assert run.returncode == status, run.stderr
        assert (run.stderr == '') if status == 0 else (
            len(run.stderr.strip().splitlines()) == 1 and 'rerun ./scripts/bench' in run.stderr)
