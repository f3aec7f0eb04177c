"""Style gate: ruff (configured in ruff.toml to follow the ament flake8/pep257 conventions)."""

from pathlib import Path
import shutil
import subprocess

import pytest


ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    ruff = shutil.which('ruff')
    if ruff is None:
        pytest.fail('ruff is not installed: it is pinned in requirements/python.txt')
    result = subprocess.run([ruff, 'check', '--no-cache', '.'], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


#: The most parameters a function of src/ takes (self and cls not counted), and the exceptions,
#: each with its reason (issue 30: "list any exception with its reason").
MAX_PARAMETERS = 8
PARAMETER_EXCEPTIONS = {
    'swarm_gnn_controller/graph.py:_edge_sets':
        "the graph's tensors of one batch (receivers, senders, their masks, world, goal, "
        'obstacles, frame); private, one caller, on the training hot path',
    'swarm_gnn_controller/training/ppo.py:collect':
        'PPO rollout: env, actor, critic, seeds, the two GAE factors, the generator, the '
        'optional expert and the evaluation switch, as train_rl schedules them per iteration',
    'swarm_gnn_controller/training/ppo.py:policy_update':
        'PPO update: actor, critic, their two optimizers, batch, config, the scheduled '
        'behaviour-cloning weight, generator and demonstrations',
}
MAX_LINES = 500


def _src_modules():
    return sorted(p for p in (ROOT / 'src').rglob('*.py')
                  if '/test/' not in p.as_posix() and 'build' not in p.parts)


def _parameter_count(node):
    args = node.args
    names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
    if names and names[0] in ('self', 'cls'):
        names = names[1:]
    return len(names) + (args.vararg is not None) + (args.kwarg is not None)


def test_no_function_of_src_takes_more_than_8_parameters_but_the_listed_exceptions():
    import ast

    over = {}
    for path in _src_modules():
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and \
                    _parameter_count(node) > MAX_PARAMETERS:
                package_path = path.relative_to(ROOT / 'src').as_posix().split('/', 1)[1]
                over[f'{package_path}:{node.name}'] = _parameter_count(node)
    unlisted = {name: n for name, n in over.items() if name not in PARAMETER_EXCEPTIONS}
    assert not unlisted, f'more than {MAX_PARAMETERS} parameters: {unlisted}'
    fixed = set(PARAMETER_EXCEPTIONS) - set(over)
    assert not fixed, f'no longer over the limit: drop them from PARAMETER_EXCEPTIONS: {fixed}'


def test_no_file_of_src_is_over_500_lines():
    long = {p.relative_to(ROOT).as_posix(): n for p in _src_modules()
            if (n := len(p.read_text(encoding='utf-8').splitlines())) > MAX_LINES}
    assert not long, f'over {MAX_LINES} lines: {long}'
