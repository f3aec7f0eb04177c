"""Write (or check) the commented parameters file of every node: ``config/params/*.yaml``.

One file per node executable, ``<executable>.yaml``: every parameter of the node class's
``PARAMS`` at its default, under a ``/**/<node name>`` section (the node's name as the bring-up
gives it, in any namespace), each with its meaning, unit, type and range as a comment. They are
generated so that they cannot drift from the code::

    python -m swarm_sim.tools.params_files            # rewrite src/swarm_sim/config/params/
    python -m swarm_sim.tools.params_files --check    # exit 1 if a file is out of date

The node classes come from the ``swarm_stack.nodes`` entry points, their names from
:func:`swarm_sim.tools.bringup.plan_graph`; a node outside the bring-up's graph is an error.
"""

import argparse
from importlib.metadata import entry_points
from pathlib import Path
import sys
import textwrap

from swarm_sim.ros.params import yaml_scalar


#: Where the files live in the source tree (installed to share/swarm_sim/config/params).
SOURCE_DIR = Path(__file__).resolve().parents[2] / 'config' / 'params'

WIDTH = 99


def graph_nodes():
    """Return ``{(package, executable): NodeSpec}`` of every node kind the bring-up starts."""
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.tools.bringup import CONTROLLERS, plan_graph

    scenario = load_scenario(scenario_path('deployment'), {'n_drones': 1})
    found = {}
    for controller in sorted(CONTROLLERS):
        for spec in plan_graph('', scenario, EpisodeSpec(controller=controller),
                               markers=True):
            found.setdefault((spec.package, spec.executable), spec)
    return found


def _comment(text, indent):
    return [f'{indent}# {line}' for line in textwrap.wrap(
        text, WIDTH - len(indent) - 2, break_on_hyphens=False)]


def _facts(param):
    kind = {bool: 'bool', int: 'int', float: 'float', str: 'string'}[type(param.default)]
    facts = [kind]
    if param.min is not None or param.max is not None:
        low = '' if param.min is None else yaml_scalar(type(param.default)(param.min))
        high = '' if param.max is None else yaml_scalar(type(param.default)(param.max))
        facts.append(f'range [{low}, {high}]')
    if param.choices:
        facts.append('one of ' + ', '.join(yaml_scalar(c) for c in param.choices))
    if not param.read_only:
        facts.append('settable at run time')
    return '; '.join(facts)


def _usage(command, tail):
    line = f'#   {command} {tail}'
    return [line] if len(line) <= WIDTH else [f'#   {command} \\', f'#       {tail}']


def render(spec, node_class):
    """Return the text of the parameters file of ``spec``'s node (class ``node_class``)."""
    pattern = f'/**/{spec.name}'
    ns = ''
    if spec.drone_id is not None:
        ns = ' -r __ns:=/drone0'
    elif spec.namespace != '/':
        ns = f' -r __ns:={spec.namespace}'
    file = f'{spec.executable}.yaml'
    label = spec.label if spec.drone_id is None else f'/droneN/{spec.name}'
    lines = [
        f'# Parameters of {spec.package} {spec.executable}, each at its default.',
        f'# Generated from {node_class.__module__}.{node_class.__name__}.PARAMS by',
        '# `python -m swarm_sim.tools.params_files`: edit the Param list and rerun it, not this',
        '# file (src/swarm_sim/test/ros/test_params_file.py checks that they agree).',
        '#',
        *_usage(f'ros2 run {spec.package} {spec.executable} --ros-args{ns}',
                f'--params-file {file}'),
        f'#   ros2 run swarm_sim swarm_up --params-file {file}',
        '#',
        *_comment(f"'{pattern}' is the node called {spec.name} in any namespace (swarm_up's "
                  f'{label}). Keep the lines you change; an unknown name is an error. Under '
                  'swarm_up, what the bring-up sets itself (scenario, drone count, clock, seed, '
                  "rates, noise, model, filter, shield) wins over the file's values. See "
                  'config/README.md.', ''),
        f'{pattern}:',
        '  ros__parameters:',
    ]
    for param in node_class.PARAMS:
        lines += _comment(param.description, '    ')
        lines += _comment(_facts(param), '    ')
        lines.append(f'    {param.name}: {yaml_scalar(param.default)}')
    return '\n'.join(lines) + '\n'


def expected_files():
    """Return ``{file name: text}`` of every node of the installed stack."""
    nodes = graph_nodes()
    files = {}
    for ep in sorted(entry_points(group='swarm_stack.nodes'), key=lambda ep: ep.name):
        package, _, executable = ep.name.partition('.')
        spec = nodes.get((package, executable))
        if spec is None:
            raise LookupError(f"node {ep.name} ({ep.value}) is not in the bring-up's graph "
                              '(swarm_sim.tools.bringup.plan_graph): no name for its section')
        files[f'{executable}.yaml'] = render(spec, ep.load())
    return files


def main(argv=None):
    """Entry point: write the files, or with ``--check`` report the stale ones (exit 1)."""
    parser = argparse.ArgumentParser(prog='python -m swarm_sim.tools.params_files',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 if a file is missing or out of date')
    parser.add_argument('--output', type=Path, default=SOURCE_DIR,
                        help='folder of the files')
    args = parser.parse_args(argv)
    try:
        files = expected_files()
    except (LookupError, ValueError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    stale = [name for name, text in files.items() if not (args.output / name).is_file()
             or (args.output / name).read_text() != text]
    extra = sorted(p.name for p in args.output.glob('*.yaml') if p.name not in files) \
        if args.output.is_dir() else []
    if args.check:
        if stale or extra:
            print(f'error: parameters files out of date in {args.output}: '
                  f'{", ".join(stale + extra)}; run python -m swarm_sim.tools.params_files',
                  file=sys.stderr)
            return 1
        return 0
    args.output.mkdir(parents=True, exist_ok=True)
    for name in stale:
        (args.output / name).write_text(files[name])
    print(f'{len(stale)} of {len(files)} files written to {args.output}'
          + (f'; not a node\'s: {", ".join(extra)}' if extra else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
