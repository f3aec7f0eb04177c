"""``ros2 run swarm_sim swarm_up``: bring up the whole swarm for a scenario, fly one episode.

Starts the simulator, the metrics node and, per drone, a noise relay, a controller and a PID,
either one process per node (as on real drones) or composed in this process (``--compose``);
shows live progress; ends at the episode's end, on Ctrl-C, or when the simulator dies; always
stops every process it started; and writes the run folder (summary.json, states.npz,
trajectory.png, and with ``--record`` a rosbag2 bag of every topic, recording/). ``--transport
inproc`` flies the same episode with the same cores and no ROS.

This module is the entry point and the in-process flight; the command line (flags, checks, the
EpisodeSpec they build, the report) is :mod:`swarm_sim.tools.swarm_up_cli`, the flight on the
ROS graph :mod:`swarm_sim.tools.swarm_up_ros`.
"""

import sys

from swarm_sim.core.resources import reward_config_path
from swarm_sim.core.reward import RewardParams
from swarm_sim.tools.swarm_up_cli import (
    _check_args,
    _summary_base,
    build_parser,
    dry_run,
    report,
    UsageError,
)
from swarm_sim.tools.swarm_up_ros import run_ros


def run_inproc(args, scenario, model, policy, reward):
    """Fly the episode with the in-process runner; return (summary, t, position, velocity)."""
    from swarm_sim.core.episode import fly, LoopParams

    result = fly(scenario, policy, args.episode, reward=reward,
                 loop=LoopParams(batched=args.batched), mission=args.legs)
    sim_time = float(result.t[-1])
    summary = {**_summary_base(args, scenario, model, 'inproc'), **result.metrics,
               'sim_time_s': sim_time, 'wall_time_s': result.wall_time_s,
               'real_time_factor': sim_time / max(result.wall_time_s, 1e-9),
               'start_wait_s': 0.0, 'startup': None,
               'failsafe_s_per_drone': [0.0] * scenario.n_drones,
               'late_setpoint_s_per_drone': [0.0] * scenario.n_drones,
               'rotors_stopped_s_per_drone': [0.0] * scenario.n_drones,
               'first_uncontrolled_s_per_drone': [None] * scenario.n_drones,
               'late_inputs': 0,
               'late_inputs_per_drone': [0] * scenario.n_drones,
               'node_deaths': [], 'node_restarts': [], 'rejected_messages': 0,
               'diagnostics': {}, 'contacts': result.contact_log,
               'missing_states': 0, 'legs': result.legs, 'completed': True,
               'failure': None}
    return summary, result.t, result.position, result.velocity


def main(argv=None):
    """Entry point of ``ros2 run swarm_sim swarm_up``; returns the exit status."""
    try:
        return _main(argv)
    except KeyboardInterrupt:   # Ctrl-C before the flight's handlers (loading the model)
        print('error: interrupted (Ctrl-C) before the flight started; nothing was started',
              file=sys.stderr)
        return 130


def _main(argv):
    args = build_parser().parse_args(argv)
    try:
        scenario_file, scenario, model, policy = _check_args(args)
        reward = RewardParams.from_yaml(reward_config_path())
    except (UsageError, ValueError, OSError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    if args.dry_run:
        try:
            dry_run(args, scenario_file, scenario, model)
        except UsageError as error:
            print(f'error: {error}', file=sys.stderr)
            return 2
        return 0
    if args.episode.transport == 'inproc':
        return report(args, scenario, model,
                      *run_inproc(args, scenario, model, policy, reward))
    del policy  # each controller node loads its own
    try:
        return run_ros(args, scenario_file, scenario, model, reward)
    except UsageError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
