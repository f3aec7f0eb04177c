import math

from conftest import make_dynamics, random_swarm
import numpy as np
import pytest
import torch

from swarm_gnn_controller.graph import (
    build_swarm_graph,
    EDGE_KINDS,
    FeatureConfig,
    World,
)


CFG = FeatureConfig(dim=2, sensing_radius=1.5, far_clip=4.0)


def test_shapes_and_typed_edge_sets():
    boids, mask, world = random_swarm(batch=2, n=5, m=3)
    g = build_swarm_graph(CFG, boids, mask, world)
    assert tuple(g.edges) == EDGE_KINDS
    sizes = CFG.edge_sizes()
    assert g.nodes.shape == (2, 5, CFG.node_size())
    assert g.edges['goal'].features.shape == (2, 5, 1, sizes['goal'])
    assert g.edges['obstacle'].features.shape == (2, 5, 3, sizes['obstacle'])
    assert g.edges['boid'].features.shape == (2, 5, 5, sizes['boid'])
    assert not g.edges['boid'].mask.diagonal(dim1=1, dim2=2).any()  # no self edges


def test_sensing_radius_limits_boid_edges_only():
    boids = torch.zeros(1, 3, 4)
    boids[0, 1, 0] = 1.0   # within 1.5 m of boid 0
    boids[0, 2, 0] = 10.0  # far from everyone
    mask = torch.ones(1, 3, dtype=torch.bool)
    world = World(torch.tensor([[100.0, 0.0]]), torch.tensor([[[50.0, 50.0]]]),
                  torch.tensor([[0.5]]), torch.ones(1, 1, dtype=torch.bool))
    g = build_swarm_graph(CFG, boids, mask, world)
    assert g.edges['boid'].mask[0].tolist() == [[False, True, False], [True, False, False],
                                                [False, False, False]]
    # The goal and obstacles are known to every drone, however far.
    assert g.edges['goal'].mask.all() and g.edges['obstacle'].mask.all()


def test_far_goal_features_are_clipped_but_keep_direction():
    boids = torch.zeros(1, 1, 4)
    mask = torch.ones(1, 1, dtype=torch.bool)

    def goal_features(x):
        world = World(torch.tensor([[x, 0.0]]), torch.zeros(1, 0, 2), torch.zeros(1, 0),
                      torch.zeros(1, 0, dtype=torch.bool))
        return build_swarm_graph(CFG, boids, mask, world).edges['goal'].features[0, 0, 0]

    torch.testing.assert_close(goal_features(100.0), goal_features(CFG.far_clip))
    assert goal_features(-100.0)[0] < 0 < goal_features(100.0)[0]
    assert not torch.equal(goal_features(1.0), goal_features(2.0))


def test_perception_noise_spares_own_state():
    boids, mask, world = random_swarm(batch=2, n=4, m=1)
    gen = torch.Generator().manual_seed(0)
    clean = build_swarm_graph(CFG, boids, mask, world)
    noisy = build_swarm_graph(CFG, boids, mask, world, noise_sigma=0.1, generator=gen)
    assert torch.equal(noisy.nodes, clean.nodes)
    for kind in EDGE_KINDS:
        assert not torch.equal(noisy.edges[kind].features, clean.edges[kind].features)


@pytest.mark.parametrize('sensing_radius', [100.0, 1.0])
def test_local_view_matches_full_graph(sensing_radius):
    # One round of message passing: a drone's prediction depends only on what it perceives, so
    # its local graph gives the full-graph prediction (with everyone in range or not).
    dyn = make_dynamics(sensing_radius=sensing_radius)
    boids, mask, world = random_swarm(batch=3, n=5, m=2)
    with torch.no_grad():
        full = dyn.delta(boids, mask, world)
        for i in range(5):
            others = torch.cat([boids[:, :i], boids[:, i + 1:]], 1)
            local = dyn.local_delta(boids[:, i], others, torch.ones(3, 4, dtype=torch.bool),
                                    world)
            torch.testing.assert_close(local, full[:, i], rtol=1e-5, atol=1e-6)


def test_local_view_ignores_masked_rows(dynamics):
    boids, mask, world = random_swarm(batch=2, n=3, m=1)
    own, others = boids[:, 0], boids[:, 1:]
    junk = torch.cat([others, torch.full((2, 2, 4), 0.01)], 1)  # junk right next to the drone
    junk_mask = torch.tensor([[True, True, False, False]] * 2)
    with torch.no_grad():
        a = dynamics.local_delta(own, others, torch.ones(2, 2, dtype=torch.bool), world)
        b = dynamics.local_delta(own, junk, junk_mask, world)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_heading_frame_features_are_rotation_invariant():
    cfg = FeatureConfig(dim=2, sensing_radius=1.5, far_clip=4.0, heading_frame=True)
    boids, mask, world = random_swarm(batch=2, n=3, m=2)
    a = 0.7
    rot = torch.tensor([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]], dtype=torch.float32)
    turned = torch.cat([boids[..., :2] @ rot.T, boids[..., 2:] @ rot.T], -1)
    world_t = World(world.goal @ rot.T, world.obstacles @ rot.T, world.obstacle_radii,
                    world.obstacle_mask)
    g = build_swarm_graph(cfg, boids, mask, world)
    gt = build_swarm_graph(cfg, turned, mask, world_t)
    for kind in ('goal', 'obstacle'):
        assert g.edges[kind].features.shape[-1] == cfg.edge_sizes()[kind]
        torch.testing.assert_close(gt.edges[kind].features[..., -2:],
                                   g.edges[kind].features[..., -2:], rtol=1e-4, atol=1e-5)
    # A drone at rest has no heading: those features vanish.
    still = boids.clone()
    still[..., 2:] = 0
    assert (build_swarm_graph(cfg, still, mask, world).edges['goal'].features[..., -2:] == 0).all()


def _rotate(v, angle):
    """Rotate planar vectors v (..., 2) by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return torch.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def _rotate_scene(boids, world, angle, about):
    """Rotate the whole scene (states (B, N, 4), World) by ``angle`` about the point ``about``."""
    pos = _rotate(boids[..., :2] - about, angle) + about
    vel = _rotate(boids[..., 2:], angle)
    return torch.cat([pos, vel], -1), World(
        _rotate(world.goal - about, angle) + about,
        _rotate(world.obstacles - about, angle) + about, world.obstacle_radii,
        world.obstacle_mask)


@pytest.mark.parametrize('output', ['delta_velocity', 'delta_state'])
def test_goal_frame_policy_is_rotation_equivariant(output):
    """Rotating the whole scene rotates every predicted change, to float precision."""
    torch.manual_seed(0)
    dyn = make_dynamics(output_kind=output, frame='goal').double()
    boids, mask, world = random_swarm(batch=3, n=6, m=2)
    boids, world = boids.double(), World(*(t.double() if t.is_floating_point() else t
                                           for t in world))
    with torch.no_grad():
        reference = dyn.delta(boids, mask, world)
        for angle in (0.3, math.pi / 2, 2.5, -1.9):
            about = torch.tensor([1.3, -0.7], dtype=torch.float64)
            turned_boids, turned_world = _rotate_scene(boids, world, angle, about)
            turned = dyn.delta(turned_boids, mask, turned_world)
            expected = torch.cat([_rotate(part, angle) for part in reference.split(2, -1)], -1)
            torch.testing.assert_close(turned[mask], expected[mask], rtol=0, atol=1e-9)


def test_world_frame_policy_is_not_rotation_equivariant():
    """The check above can fail: the thesis's world-frame features are not equivariant."""
    torch.manual_seed(0)
    dyn = make_dynamics().double()
    boids, mask, world = random_swarm(batch=3, n=6, m=2)
    boids, world = boids.double(), World(*(t.double() if t.is_floating_point() else t
                                           for t in world))
    with torch.no_grad():
        reference = dyn.delta(boids, mask, world)
        turned_boids, turned_world = _rotate_scene(boids, world, 1.0, torch.zeros(2).double())
        turned = dyn.delta(turned_boids, mask, turned_world)
    assert (turned[mask][:, 2:] - _rotate(reference[mask][:, 2:], 1.0)).abs().max() > 1e-3


def test_goal_frame_on_the_goal_falls_back_to_the_world_x_axis():
    cfg = FeatureConfig(dim=2, frame='goal')
    boids = torch.tensor([[[1.0, 2.0, 0.3, 0.0]]])
    world = World(torch.tensor([[1.0, 2.0]]), torch.zeros(1, 0, 2), torch.zeros(1, 0),
                  torch.zeros(1, 0, dtype=torch.bool))
    g = build_swarm_graph(cfg, boids, torch.ones(1, 1, dtype=torch.bool), world)
    assert g.frame[0, 0].tolist() == [[1.0, 0.0], [0.0, 1.0]]
    assert torch.isfinite(g.edges['goal'].features).all()


def test_goal_frame_needs_the_plane():
    with pytest.raises(ValueError, match='dim 2'):
        FeatureConfig(dim=3, frame='goal')
