"""DAgger's labels: the expert labelling what the learner saw, and the closed-loop error.

The learner flies (:func:`fly_and_label`: one procedural episode of the DaggerConfig's
EpisodeSpec); at every tick the expert (:func:`expert_at`, widened and slowed with the noise)
labels the state the learner was in, from the true state (privileged) or from the learner's
view. The rounds, the training and the command line are :mod:`.dagger`.
"""


import numpy as np
import torch

from swarm_gnn_controller.graph import World


# ----------------------------------------------------------------------------- labelling

class LabellingPolicy:
    """Flies ``learner`` and records, per call, the inputs and the ``expert``'s command.

    It stands where the controller node's policy stands, so the learner sees exactly what it
    would see in flight (filtered, and later shielded and clipped by the same code). With
    ``label_safety`` (:class:`swarm_sim.core.safety.SafetyParams`) the label is the expert's
    command after the safety shield, so the learner learns to keep the shield's margins itself.

    The episode runner hands it the truth before each command (:meth:`see_truth`); the label
    is then the expert's command from the truth, the learner's input the view it flies on.
    """

    #: It keeps each sample's ``others_std`` as training data, whatever the learner uses.
    uses_uncertainty = True

    def __init__(self, learner, expert, label_safety=None):
        self.learner = learner
        self.expert = expert
        self.label_safety = label_safety
        self.samples = []
        self._truth_label = None

    def _shielded(self, label, own, others, others_mask, obstacles, obstacle_radii):
        from swarm_sim.core.safety import shield
        from swarm_sim.core.view import DroneView

        out = np.array(label, dtype=float)
        for b in range(len(own)):
            seen = np.asarray(others[b])[np.asarray(others_mask[b], bool)]
            position = np.zeros((len(seen) + 1, 3))
            velocity = np.zeros_like(position)
            position[0, :2], position[1:, :2] = own[b][:2], seen[:, :2]
            velocity[0, :2], velocity[1:, :2] = own[b][2:4], seen[:, 2:4]
            centres = np.zeros((len(obstacles[b]), 3))
            centres[:, :2] = obstacles[b]
            view = DroneView.exact(own[b], np.arange(len(position)), position, centres,
                                   obstacle_radii[b], velocity=velocity)
            out[b] = shield(out[b], 0, view, self.label_safety)
        return out

    def _label(self, own, others, others_mask, goal, obstacles, obstacle_radii):
        label = self.expert.command(own, others, others_mask, goal, obstacles, obstacle_radii)
        if self.label_safety is not None:
            label = self._shielded(label, own, others, others_mask, obstacles, obstacle_radii)
        return label

    def see_truth(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                  others_std=None):
        """Label the next :meth:`command` from these inputs, built from the true state."""
        self._truth_label = self._label(own, others, others_mask, goal, obstacles,
                                        obstacle_radii)

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                others_std=None):
        """Return the learner's command; keep the view and the expert's label.

        The label is the one :meth:`see_truth` made for this call, else the expert's command
        from the same view. ``others_std`` (B, K, 2), the view's uncertainty, goes to the
        learner and is kept after each sample's others (columns 4 and 5).
        """
        label, self._truth_label = self._truth_label, None
        if label is None:
            label = self._label(own, others, others_mask, goal, obstacles, obstacle_radii)
        cmd = self.learner.command(own, others, others_mask, goal, obstacles, obstacle_radii,
                                   others_std=others_std)
        rows = np.asarray(others, np.float32)
        if others_std is not None:
            rows = np.concatenate([rows, np.asarray(others_std, np.float32)], axis=-1)
        for b in range(len(own)):
            keep = np.asarray(others_mask[b], bool)
            self.samples.append((np.asarray(own[b], np.float32), rows[b][keep],
                                 np.asarray(goal[b], np.float32),
                                 np.asarray(obstacles[b], np.float32),
                                 np.asarray(obstacle_radii[b], np.float32),
                                 np.asarray(label[b], np.float32),
                                 np.asarray(cmd[b], np.float32)))
        return cmd


class HandoverExpert:
    """Labels with ``wide`` far from the goal and with ``near`` close to it.

    Within ``radius`` [m] of the goal a drone's label is ``near``'s command, beyond twice that
    ``wide``'s, and in between the two blended linearly with the distance (the shape of the
    shield's hand-over, ``swarm_sim.core.safety``). Both are Boids policies on the same inputs.
    """

    uses_uncertainty = False

    def __init__(self, wide, near, radius):
        if not radius > 0:
            raise ValueError(f'hand-over radius must be > 0 [m], got {radius}')
        self.wide, self.near, self.radius = wide, near, float(radius)

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                obstacle_mask=None, others_std=None):
        """Return the blended velocity setpoints (B, dim), as ``BoidsPolicy.command``."""
        inputs = (own, others, others_mask, goal, obstacles, obstacle_radii, obstacle_mask)
        wide, near = self.wide.command(*inputs), self.near.command(*inputs)
        own = np.asarray(own, dtype=float)
        dim = own.shape[-1] // 2
        distance = np.linalg.norm(np.asarray(goal, dtype=float)[..., :dim] - own[..., :dim],
                                  axis=-1)
        w = np.clip(distance / self.radius - 1.0, 0.0, 1.0)[..., None]
        return w * wide + (1.0 - w) * near


def expert_at(expert, sigma, cfg):
    """Return the Boids ``expert`` that labels an episode at noise ``sigma``.

    ``cfg`` is the run's DaggerConfig.

    The noisier the view, the wider apart and the slower the labels keep the swarm
    (``cfg.size_per_sigma``, ``cfg.slow_per_sigma``): an expert whose commands a learner can
    follow from what it perceives. With ``cfg.size_handover_radius`` > 0 the widening hands
    over near the goal to ``cfg.goal_size_per_sigma`` (:class:`HandoverExpert`): a swarm kept
    apart on the way still packs into the goal's tolerance. At sigma 0, or with no widening
    and no slowing, ``expert`` itself.
    """
    if sigma <= 0 or (cfg.size_per_sigma <= 0 and cfg.slow_per_sigma <= 0):
        return expert
    from dataclasses import replace

    from boids_expert.policy import BoidsPolicy
    p = expert.params
    speed = max(0.2 * p.max_speed, p.max_speed - cfg.slow_per_sigma * sigma)
    wide = BoidsPolicy(replace(p, size=p.size + cfg.size_per_sigma * sigma, max_speed=speed))
    if cfg.size_handover_radius <= 0:
        return wide
    near = BoidsPolicy(replace(p, size=p.size + cfg.goal_size_per_sigma * sigma,
                               max_speed=speed))
    return HandoverExpert(wide, near, cfg.size_handover_radius)


def fly_and_label(task):
    """Fly one episode; return (samples, episode stats).

    ``task`` is ``(path, cfg, seed, sigma)``: the learner's checkpoint, the
    :class:`DaggerConfig` (expert, episode length, filter, shield), the scenario's seed and the
    episode's noise sigma. One torch thread (the workers fly in parallel).
    """
    path, cfg, seed, sigma = task
    torch.set_num_threads(1)
    from boids_expert.policy import make_policy
    from swarm_gnn_controller.policy import GnnPolicy
    from swarm_sim.core.episode import fly, LoopParams
    from swarm_sim.core.procedural import generate_scenario
    from swarm_sim.core.safety import SafetyParams

    cache = fly_and_label.__dict__.setdefault('cache', {})
    if cache.get('path') != path:
        cache.update(path=path, learner=GnnPolicy.from_checkpoint(path))
    if cache.get('expert_name') != cfg.expert:
        cache.update(expert_name=cfg.expert, expert=make_policy(cfg.expert))
    scenario = generate_scenario(seed)
    if cfg.duration_s:
        scenario = scenario.replace(duration_s=cfg.duration_s)
    policy = LabellingPolicy(cache['learner'], expert_at(cache['expert'], sigma, cfg),
                             SafetyParams() if cfg.label_shield else None)
    result = fly(scenario, policy, cfg.episode_spec(sigma), loop=LoopParams(batched=cfg.batched))
    m = result.metrics
    stats = {'seed': seed, 'sigma': sigma, 'n_drones': scenario.n_drones,
             'n_obstacles': len(scenario.obstacles), 'collisions': m['collisions'],
             'drones_at_goal': m['drones_at_goal'],
             'all_at_goal': m['drones_at_goal'] == scenario.n_drones}
    return policy.samples, stats


# ----------------------------------------------------------------------------- data

class LabelledViews:
    """Aggregated single-drone views and the expert's labels, as padded tensors.

    own (S, 4), others (S, K, 4, or 6 with the view's stds) + mask (S, K), goal (S, 2),
    obstacles (S, M, 2), radii and mask (S, M), label (S, 2) the expert's velocity command
    [m/s], cmd (S, 2) the learner's.
    """

    def __init__(self):
        self.parts = []

    def add(self, samples: list) -> None:
        """Append samples of :class:`LabellingPolicy`."""
        self.parts.extend(samples)

    def __len__(self) -> int:
        return len(self.parts)

    def tensors(self, device) -> dict:
        """Return the padded tensors of every sample so far."""
        k = max((len(s[1]) for s in self.parts), default=0)
        m = max((len(s[3]) for s in self.parts), default=0)
        n = len(self.parts)
        width = max((s[1].shape[-1] for s in self.parts), default=4)
        others = np.zeros((n, k, width), np.float32)
        others_mask = np.zeros((n, k), bool)
        obstacles = np.zeros((n, m, 2), np.float32)
        radii = np.zeros((n, m), np.float32)
        obstacle_mask = np.zeros((n, m), bool)
        for i, (_, o, _, obs, r, _, _) in enumerate(self.parts):
            others[i, :len(o), :o.shape[-1]], others_mask[i, :len(o)] = o, True
            obstacles[i, :len(obs)], radii[i, :len(obs)], obstacle_mask[i, :len(obs)] = \
                obs, r, True
        stack = {name: np.stack([s[j] for s in self.parts]) for j, name in
                 ((0, 'own'), (2, 'goal'), (5, 'label'), (6, 'cmd'))}
        out = {**stack, 'others': others, 'others_mask': others_mask, 'obstacles': obstacles,
               'radii': radii, 'obstacle_mask': obstacle_mask}
        return {name: torch.from_numpy(a).to(device) for name, a in out.items()}


def view_loss(dyn, batch: dict) -> torch.Tensor:
    """Return the mean squared error of the predicted velocity change, in normalised units."""
    world = World(batch['goal'], batch['obstacles'], batch['radii'], batch['obstacle_mask'])
    delta = dyn.local_delta(batch['own'], batch['others'], batch['others_mask'], world)
    d = dyn.features.dim
    target = batch['label'] - batch['own'][:, d:]
    std = dyn.delta_norm.std[-d:]
    return (((delta[:, d:] - target) / std) ** 2).mean()


def closed_loop_error(samples: list) -> float:
    """Return the mean squared command error [(m/s)^2] of the learner against the labels."""
    if not samples:
        return float('nan')
    label = np.stack([s[5] for s in samples])
    cmd = np.stack([s[6] for s in samples])
    return float(((cmd - label) ** 2).sum(-1).mean())
