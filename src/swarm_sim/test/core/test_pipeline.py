"""The one per-drone pipeline: filter, policy, shield, clip, in that order, for every caller."""

import numpy as np
import pytest

from swarm_sim.core.guards import clip_speed
from swarm_sim.core.noise import Observation
from swarm_sim.core.perception import ObservationFilter
from swarm_sim.core.pipeline import DronePipeline, policy_inputs, SwarmPipeline
from swarm_sim.core.policy import Policy, uses_uncertainty
from swarm_sim.core.safety import SafetyParams, shield
from swarm_sim.core.view import DroneView


class TowardGoal:
    """Flies at 3 m/s towards the perceived goal; records what it was handed."""

    uses_uncertainty = True

    def __init__(self):
        self.calls, self.truths = [], []

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                others_std=None):
        self.calls.append({'others': others, 'goal': goal, 'others_std': others_std})
        direction = goal - own[:, :2]
        return 3.0 * direction / np.linalg.norm(direction, axis=1, keepdims=True)

    def see_truth(self, **inputs):
        self.truths.append(inputs)


class NoUncertainty:
    """A policy that declares nothing: it is handed no ``others_std``."""

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii):
        return np.ones((len(own), 2))


IDS = np.arange(3)
OWN = np.array([0.0, 0.0, 0.5, 0.0])
GOAL = np.array([4.0, 0.0, 1.0])
OBSTACLES, RADII = np.array([[2.0, 2.0, 1.0]]), np.array([0.3])


def observed(position, velocity):
    """The relay's observation of the swarm and of the test's world."""
    return Observation(position, velocity, GOAL, OBSTACLES)


def swarm(rng):
    position = np.array([[0.0, 0.0, 1.0], [0.45, 0.05, 1.0], [-1.0, 1.0, 1.0]])
    velocity = np.zeros((3, 3))
    return position + rng.normal(0, 0.2, (3, 3)), velocity + rng.normal(0, 0.2, (3, 3))


def test_a_step_is_the_filter_then_the_policy_then_the_shield_then_the_clip():
    rng = np.random.default_rng(4)
    policy = TowardGoal()
    safety = SafetyParams(distance=0.25)
    pipe = DronePipeline(0, policy, filter_sigma=0.2, safety=safety, max_speed=1.5)
    by_hand = ObservationFilter(0.2)
    for tick in range(4):
        position, velocity = swarm(rng)
        t = tick * 0.2
        got = pipe.step(t, OWN, IDS, observed(position, velocity), RADII)
        seen = by_hand(t, IDS, position, velocity, GOAL, OBSTACLES)
        pstd, vstd = by_hand.position_std(), by_hand.velocity_std()
        view = DroneView(OWN, IDS, seen[0], seen[3], RADII, velocity=seen[1], goal=seen[2],
                         position_std=pstd[0], velocity_std=vstd, obstacle_std=pstd[1])
        v = policy.command(**policy_inputs(0, view, uncertain=True))[0]
        np.testing.assert_array_equal(pipe.view.position, view.position)   # the public view
        v = shield(v, 0, view, safety)
        np.testing.assert_array_equal(got, clip_speed(v, 1.5))
        # The neighbour about 0.45 m ahead: the shield changes the command (not only clips it).
        unshielded = clip_speed(policy.command(**policy_inputs(0, view))[0], 1.5)
        assert not np.allclose(got, unshielded)


def test_perceive_then_guard_is_a_step():
    rng = np.random.default_rng(5)
    position, velocity = swarm(rng)
    a = DronePipeline(0, TowardGoal(), 0.2, SafetyParams(distance=0.25))
    b = DronePipeline(0, TowardGoal(), 0.2, SafetyParams(distance=0.25))
    inputs = a.perceive(0.0, OWN, IDS, observed(position, velocity), RADII)
    batched = a.guard(a.policy.command(**inputs)[0])
    np.testing.assert_array_equal(
        batched, b.step(0.0, OWN, IDS, observed(position, velocity), RADII))


def test_the_uncertainty_goes_only_to_a_policy_that_takes_it():
    rng = np.random.default_rng(6)
    position, velocity = swarm(rng)
    assert uses_uncertainty(TowardGoal()) and not uses_uncertainty(NoUncertainty())
    assert isinstance(TowardGoal(), Policy)     # it declares what it consumes
    policy = TowardGoal()
    DronePipeline(0, policy, 0.5).step(0.0, OWN, IDS, observed(position, velocity), RADII)
    assert policy.calls[0]['others_std'].shape == (1, 2, 2)
    assert np.all(policy.calls[0]['others_std'][..., 0] > 0)
    old = DronePipeline(0, NoUncertainty(), 0.5, max_speed=0.0)
    np.testing.assert_array_equal(
        old.step(0.0, OWN, IDS, observed(position, velocity), RADII), [1.0, 1.0])


def test_a_labelling_policy_sees_the_truth_and_the_command_does_not_depend_on_it():
    rng = np.random.default_rng(7)
    noisy_p, noisy_v = swarm(rng)
    true_p, true_v = swarm(np.random.default_rng(8))
    policy = TowardGoal()
    pipe = DronePipeline(0, policy, 0.3)
    with_truth = pipe.step(0.0, OWN, IDS, observed(noisy_p, noisy_v), RADII,
                           truth=observed(true_p, true_v))
    without = DronePipeline(0, TowardGoal(), 0.3).step(
        0.0, OWN, IDS, observed(noisy_p, noisy_v), RADII)
    np.testing.assert_array_equal(with_truth, without)
    (truth,) = policy.truths
    np.testing.assert_array_equal(truth['others'][0, :, :2], true_p[1:, :2])
    assert np.all(truth['others_std'] == 0)


def test_guard_before_any_observation_is_an_error_and_reset_forgets_the_tracks():
    pipe = DronePipeline(0, TowardGoal(), 0.3)
    with pytest.raises(RuntimeError, match='before perceive'):
        pipe.guard([1.0, 0.0])
    rng = np.random.default_rng(9)
    position, velocity = swarm(rng)
    first = pipe.step(0.0, OWN, IDS, observed(position, velocity), RADII)
    pipe.step(0.2, OWN, IDS, observed(*swarm(rng)), RADII)
    pipe.reset()
    np.testing.assert_array_equal(
        pipe.step(0.0, OWN, IDS, observed(position, velocity), RADII), first)


def test_a_batch_of_pipelines_commands_what_each_pipeline_commands():
    """SwarmPipeline: each drone filtered (in one pass), shielded and clipped as by its own
    pipeline, the policy called once for all; a policy that computes row by row gives the same
    bits, and every drone's view (estimates and stds) is its own pipeline's."""
    rng = np.random.default_rng(10)
    shared = TowardGoal()
    batch = SwarmPipeline([DronePipeline(i, shared, 0.2, SafetyParams(distance=0.25))
                           for i in IDS])
    single = [DronePipeline(i, TowardGoal(), 0.2, SafetyParams(distance=0.25)) for i in IDS]
    for tick in range(4):
        if tick == 2:
            batch.new_world()
            for p in single:
                p.new_world()
        owns = np.c_[rng.normal(0, 1, (3, 2)), rng.normal(0, 0.3, (3, 2))]
        seen = [observed(*swarm(rng)) for _ in IDS]
        got = batch.step(0.2 * tick, owns, IDS, seen, RADII)
        want = [p.step(0.2 * tick, owns[i], IDS, seen[i], RADII) for i, p in enumerate(single)]
        np.testing.assert_array_equal(got, want)
        for mine, theirs in zip(batch.pipelines, single, strict=True):
            for field in ('position', 'velocity', 'goal', 'obstacle_centres'):
                np.testing.assert_array_equal(getattr(mine.view, field),
                                              getattr(theirs.view, field))
            for a, b in zip(mine.view.stds(), theirs.view.stds(), strict=True):
                np.testing.assert_array_equal(a, b)
    assert len(shared.calls) == 4 and shared.calls[0]['goal'].shape == (3, 2)   # one a tick


def test_a_swarm_pipeline_needs_one_policy_and_one_filter():
    with pytest.raises(ValueError, match='same policy and filter'):
        SwarmPipeline([DronePipeline(0, TowardGoal(), 0.2), DronePipeline(1, TowardGoal(), 0.2)])
