"""What swarm_up's flight on the ROS graph leaves: the summary of the states it recorded.

:func:`_ros_results` turns the bring-up's :class:`~swarm_sim.tools.swarm_up_ros.Supervisor`
and the :class:`Outcome` of its flight loop into summary.json's keys and the trajectories.
"""

from typing import NamedTuple

import numpy as np

from swarm_sim.core.lockstep import ReadyRoster
from swarm_sim.tools.swarm_up_cli import _summary_base, flight_rate


def _startup(supervisor, started, limit_s):
    """Return the start-up part of the summary: when the flight stacks were ready, who last."""
    roster = supervisor.roster
    ready_s = (max(roster.ready_at.values()) - started) if roster.all_ready() else None
    if ready_s is not None and supervisor.first_state_wall is not None:
        # The simulator heard the last announcement before this process did.
        ready_s = min(ready_s, supervisor.first_state_wall - started)
    setup = {}
    for (role, _), seconds in roster.setup_s.items():
        setup.setdefault(role, []).append(seconds)
    return {
        'limit_s': limit_s,
        'ready_s': ready_s,   # from the bring-up's start to the last node's announcement
        'step0_s': (supervisor.flight_wall - supervisor.first_state_wall
                    if supervisor.flight_wall else None),   # step 0's answer (the handshake)
        'last_ready': [{'node': ReadyRoster.label(*key), 'ready_s': t - started}
                       for key, t in roster.last(3)],
        'not_ready': [ReadyRoster.label(*key) for key in roster.missing()],
        # each role's slowest process: from its start to ready (imports, model, discovery)
        'setup_s_max': {role: max(values) for role, values in sorted(setup.items())},
    }


def _uncontrolled_failure(scenario, supervisor):
    """Return the failure line for drones flown without their controller or PID, or None.

    In lockstep a late setpoint counts too: lockstep means every step waits for every drone.
    """
    period = 1.0 / scenario.pid_hz
    kinds = [("on its PID's failsafe, without its controller", supervisor.failsafe_steps),
             ('with stopped rotors, without its PID', supervisor.stopped_steps)]
    if scenario.clock == 'lockstep':
        kinds.append(('on a late setpoint (lockstep broken)', supervisor.late_setpoint_steps))
    parts = []
    for what, steps in kinds:
        drones = np.flatnonzero(steps)
        if drones.size:
            each = ', '.join(f'{i}: {steps[i] * period:.2f} s' for i in drones[:6])
            more = f' and {drones.size - 6} more' if drones.size > 6 else ''
            parts.append(f'{drones.size} drone(s) flew {what} ({each}{more})')
    return '; '.join(parts) or None


class Outcome(NamedTuple):
    """What the bring-up saw of the graph's processes, beside the states it recorded."""

    started: float           # [s, time.monotonic()] the bring-up's start
    ended: float             # [s, time.monotonic()] the end of its flight loop
    startup_limit_s: float   # [s] --startup-timeout, as resolved
    deaths: list             # {'node', 'exit_code', 'sim_time_s'} of each node that died
    restarts: list           # {'node', 'sim_time_s'} of each restart
    failure: str | None      # why the run failed, None if it did not (yet)


def _ros_results(args, scenario, model, supervisor, outcome):
    """Return (summary, t, position, velocity) of the flight the bring-up's node recorded.

    A flight that ran to its end still fails (``completed: false``, the ``failure`` line) when
    a drone flew without its controller or its PID, as the states flag it.
    """
    started, ended, startup_limit_s, deaths, restarts, failure = outcome
    k = supervisor.last_step
    wall = ended - (supervisor.first_state_wall or started)
    sim_time = max(k, 0) / scenario.pid_hz
    period = 1.0 / scenario.pid_hz
    if failure is None:
        failure = _uncontrolled_failure(scenario, supervisor)
    first = supervisor.first_uncontrolled
    summary = {**_summary_base(args, scenario, model, 'ros'), **supervisor.metrics.summary(),
               'sim_time_s': sim_time, 'wall_time_s': wall,
               'real_time_factor': flight_rate(supervisor, ended, scenario.pid_hz),
               # from the bring-up's start to step 1: every node ready, step 0 answered
               'start_wait_s': (supervisor.flight_wall - started
                                if supervisor.flight_wall else None),
               'startup': _startup(supervisor, started, startup_limit_s),
               'failsafe_s_per_drone': (supervisor.failsafe_steps * period).tolist(),
               'late_setpoint_s_per_drone': (supervisor.late_setpoint_steps * period).tolist(),
               'rotors_stopped_s_per_drone': (supervisor.stopped_steps * period).tolist(),
               'first_uncontrolled_s_per_drone': [None if s < 0 else s * period
                                                  for s in first.tolist()],
               'late_inputs': supervisor.late_inputs,
               'late_inputs_per_drone': supervisor.late_per_drone, 'node_deaths': deaths,
               'node_restarts': restarts, 'rejected_messages': supervisor.rejected,
               'diagnostics': dict(sorted(supervisor.diagnostics.items())),
               'contacts': supervisor.metrics.contacts,
               'missing_states': int(np.isnan(supervisor.position[:k + 1, :, 0]).any(axis=1)
                                     .sum()),
               'legs': supervisor.legs if args.legs else None,
               'completed': failure is None, 'failure': failure}
    t = np.arange(k + 1) / scenario.pid_hz
    return summary, t, supervisor.position[:k + 1], supervisor.velocity[:k + 1]
