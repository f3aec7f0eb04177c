"""Generic typed-edge message passing network (SwarmNet, thesis Eq. 2.9-2.11).

One round of message passing on a dense graph whose receivers are ``N`` nodes and whose senders
come in kinds ``k`` (here goal, obstacle, boid), each with its own message function:

    e_ij   = phi^e_k(x_i, f_ij)                      (2.9)  message from sender j of kind k
    ebar_i = psi( sum_k sum_{j in N_i^k} e_ij )       (2.10) sum aggregation, aggregate transform
    y_i    = phi^v(x_i, ebar_i)                      (2.11) node update and decoder

With ``aggregation='sum_mean'`` psi receives ``[sum_k sum_j e_ij, sum_k mean_j e_ij]`` instead
(the mean over an empty neighbourhood is 0), which keeps neighbour averages such as cohesion and
alignment on the same scale whatever the number of neighbours.

``x_i`` are receiver features (B, N, F_node) and ``f_ij`` edge features (B, N, K, F_k) that
already encode the sender relative to the receiver (see ``graph.py``). Nothing is kept between
calls; the network knows nothing about swarms, units or normalisation.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import torch
from torch import nn


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the network.

    Attributes:
        node_in: receiver feature size F_node.
        edge_in: feature size F_k of each edge kind, in a fixed order of kinds.
        out_dim: size of the per-node output.
        edge_hidden: widths of each message MLP phi^e_k (the last one is the message size).
        aggregate_hidden: widths of the aggregate transform psi (empty: identity).
        node_hidden: hidden widths of the node update / decoder phi^v.
        aggregation: ``'sum'`` (Eq. 2.10) or ``'sum_mean'`` (sum and mean, concatenated).
        kinds: edge kinds in evaluation order (default: the keys of ``edge_in``).

    """

    node_in: int
    edge_in: Mapping[str, int]
    out_dim: int
    edge_hidden: Sequence[int] = (128, 128)
    aggregate_hidden: Sequence[int] = ()
    node_hidden: Sequence[int] = (64, 64)
    aggregation: str = 'sum'
    kinds: Sequence[str] = field(default=())

    def __post_init__(self):
        """Normalise containers so configs compare and serialise predictably."""
        object.__setattr__(self, 'edge_in', dict(self.edge_in))
        object.__setattr__(self, 'edge_hidden', tuple(int(h) for h in self.edge_hidden))
        object.__setattr__(self, 'aggregate_hidden', tuple(int(h) for h in self.aggregate_hidden))
        object.__setattr__(self, 'node_hidden', tuple(int(h) for h in self.node_hidden))
        object.__setattr__(self, 'kinds', tuple(self.kinds) or tuple(self.edge_in))
        if not self.edge_hidden:
            raise ValueError('edge_hidden needs at least one layer')
        if self.aggregation not in ('sum', 'sum_mean'):
            raise ValueError(f"aggregation must be 'sum' or 'sum_mean', got {self.aggregation!r}")

    def to_dict(self) -> dict:
        """Return plain Python containers (safe for ``torch.load(weights_only=True)``)."""
        return {
            'node_in': self.node_in, 'edge_in': dict(self.edge_in), 'out_dim': self.out_dim,
            'edge_hidden': list(self.edge_hidden),
            'aggregate_hidden': list(self.aggregate_hidden),
            'node_hidden': list(self.node_hidden), 'aggregation': self.aggregation,
            'kinds': list(self.kinds),
        }


def mlp(sizes: Sequence[int], final_activation: bool) -> nn.Sequential:
    """Return Linear layers of the given sizes with ReLU between (and after, if asked)."""
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or final_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class MessageFunction(nn.Module):
    """phi^e_k(x_i, f_ij): an MLP on the concatenation [x_i, f_ij], ReLU after every layer.

    The first layer is split as W [x_i, f_ij] = W_x x_i + W_f f_ij so that the receiver term is
    computed once per receiver (B, N, 1, H) and broadcast over its K senders.
    """

    def __init__(self, node_in: int, edge_in: int, hidden: Sequence[int]):
        super().__init__()
        self.receiver = nn.Linear(node_in, hidden[0])
        self.edge = nn.Linear(edge_in, hidden[0], bias=False)
        self.rest = mlp(hidden, final_activation=True)

    def forward(self, x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
        """Map x (B, N, F_node) and f (B, N, K, F_k) to messages (B, N, K, H)."""
        if torch.is_grad_enabled():
            return self.rest(torch.relu(self.receiver(x)[:, :, None] + self.edge(f)))
        # Inference: the same values in place, sparing the (B, N, K, H) temporaries
        # (a swarm's batch of drones allocates megabytes per layer otherwise).
        h = torch.relu_(self.edge(f).add_(self.receiver(x)[:, :, None]))
        for layer in self.rest:
            h = torch.relu_(h) if isinstance(layer, nn.ReLU) else layer(h)
        return h


class SwarmNet(nn.Module):
    """Typed-edge message passing, one round, sum aggregation (Eq. 2.9-2.11)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.messages = nn.ModuleDict(
            {k: MessageFunction(cfg.node_in, cfg.edge_in[k], cfg.edge_hidden) for k in cfg.kinds})
        width = cfg.edge_hidden[-1] * (2 if cfg.aggregation == 'sum_mean' else 1)
        self.aggregate = mlp((width, *cfg.aggregate_hidden), final_activation=True)
        agg_out = cfg.aggregate_hidden[-1] if cfg.aggregate_hidden else width
        self.node = mlp((cfg.node_in + agg_out, *cfg.node_hidden, cfg.out_dim),
                        final_activation=False)

    def forward(self, x: torch.Tensor, edges: Mapping[str, tuple]) -> torch.Tensor:
        """Apply one round of message passing.

        Args:
            x: (B, N, F_node) receiver features.
            edges: for each kind, ``(features (B, N, K, F_k), mask (B, N, K) bool)``; masked
                edges contribute exactly nothing, whatever their features are.

        Returns:
            (B, N, out_dim) per-receiver outputs (rows of absent receivers are meaningless).

        """
        return self.node(self.embed(x, edges))

    def embed(self, x: torch.Tensor, edges: Mapping[str, tuple]) -> torch.Tensor:
        """Return the node MLP's input ``[x_i, psi(sum_j e_ij)]`` (B, N, F_node + H).

        ``forward`` is ``node(embed(x, edges))``; the PPO value head reads this embedding.
        """
        total, mean = 0.0, 0.0
        for kind in self.cfg.kinds:
            feats, mask = edges[kind]
            e = self.messages[kind](x, feats)  # (B, N, K, H)
            if torch.is_grad_enabled():
                e = torch.where(mask[..., None], e, 0.0)
            else:   # the same values in place (see MessageFunction.forward)
                e = e.masked_fill_(~mask[..., None], 0.0)
            e = e.sum(dim=2)  # (B, N, H)
            total = total + e
            if self.cfg.aggregation == 'sum_mean':
                count = mask.sum(dim=2, keepdim=True).clamp_min(1)  # (B, N, 1)
                mean = mean + e / count
        if self.cfg.aggregation == 'sum_mean':
            total = torch.cat([total, mean], dim=-1)
        return torch.cat([x, self.aggregate(total)], dim=-1)


def count_parameters(module: nn.Module) -> int:
    """Return the number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
