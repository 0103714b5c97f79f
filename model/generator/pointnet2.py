"""PointNet++ (single-scale grouping) feature extractor, pure torch.

The authors' configuration (PROTOCOL.md): 2048 surface points with normals, CoM-centred;
SA(512 points, r 0.2, k 32, [64, 128]); SA(128 points, r 0.4, k 64, [128, 256]); SA(group all,
[256, 512]); feature propagation back to 64-d per point. Radii are in metres (objects are in metres).

Sampling (farthest points), grouping (ball query) and the interpolation neighbours depend only on
the points, not on the weights: ``PointNet2.grouping(points)`` computes them once as a
:class:`Grouping`, which a trainer keeps per object-rotation and passes back to ``forward``
(``Grouping.take`` gathers a batch of them). The result is the same as without it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn


def farthest_point_sample(xyz: torch.Tensor, m: int) -> torch.Tensor:
    """Indices ``(B, m)`` of ``m`` farthest points of ``xyz (B, N, 3)``; starts at point 0 (deterministic)."""
    b, n, _ = xyz.shape
    idx = torch.zeros(b, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device)
    far = torch.zeros(b, dtype=torch.long, device=xyz.device)
    rows = torch.arange(b, device=xyz.device)
    for i in range(m):
        idx[:, i] = far
        centre = xyz[rows, far].unsqueeze(1)
        dist = torch.minimum(dist, ((xyz - centre) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices ``(B, M, k)`` of up to ``k`` points of ``xyz (B, N, 3)`` within ``radius`` of each of
    ``centres (B, M, 3)``; missing slots repeat the nearest point (always within the ball's centre)."""
    d2 = torch.cdist(centres, xyz) ** 2  # (B, M, N)
    k = min(k, xyz.shape[1])
    near_d, near_i = d2.topk(k, dim=-1, largest=False)
    first = near_i[..., :1].expand_as(near_i)
    return torch.where(near_d <= radius * radius, near_i, first)


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``x (B, N, C)`` gathered by ``idx (B, ...)`` -> ``(B, ..., C)``."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


def _mlp(channels: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for cin, cout in zip(channels[:-1], channels[1:], strict=True):
        layers += [nn.Linear(cin, cout), nn.LayerNorm(cout), nn.ReLU()]
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """Sample ``n_centres`` by FPS, group ``k`` neighbours within ``radius``, shared MLP, max-pool.
    ``n_centres=None`` groups all points into one centre at the origin."""

    def __init__(
        self, n_centres: int | None, radius: float, k: int, in_ch: int, mlp: Sequence[int]
    ):
        super().__init__()
        self.n_centres, self.radius, self.k = n_centres, radius, k
        self.mlp = _mlp([in_ch + 3, *mlp])

    def indices(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Centre indices ``(B, M)`` and group indices ``(B, M, k)`` into ``xyz (B, N, 3)``."""
        assert self.n_centres is not None
        centre_idx = farthest_point_sample(xyz, self.n_centres)
        return centre_idx, ball_query(xyz, gather(xyz, centre_idx), self.radius, self.k)

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor,
        idx: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``xyz (B, N, 3)``, ``feats (B, N, C)`` -> centres ``(B, M, 3)``, features ``(B, M, C')``.

        ``idx``: ``indices(xyz)`` computed beforehand (cached), or None to compute them here."""
        if self.n_centres is None:
            centres = xyz.new_zeros(xyz.shape[0], 1, 3)
            grouped = torch.cat([xyz, feats], -1).unsqueeze(1)  # (B, 1, N, 3 + C)
        else:
            centre_idx, group_idx = idx if idx is not None else self.indices(xyz)
            centres = gather(xyz, centre_idx)
            rel = gather(xyz, group_idx) - centres.unsqueeze(2)
            grouped = torch.cat([rel, gather(feats, group_idx)], -1)  # (B, M, k, 3 + C)
        return centres, self.mlp(grouped).max(dim=2).values


class FeaturePropagation(nn.Module):
    """Inverse-distance interpolation of coarse features onto fine points (3 neighbours) + MLP."""

    def __init__(self, in_ch: int, mlp: Sequence[int]):
        super().__init__()
        self.mlp = _mlp([in_ch, *mlp])

    def forward(
        self,
        fine_xyz: torch.Tensor,
        coarse_xyz: torch.Tensor,
        fine_feats: torch.Tensor | None,
        coarse_feats: torch.Tensor,
        nn: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """``nn``: ``interpolation_neighbours(fine_xyz, coarse_xyz)`` computed beforehand, or None."""
        if coarse_xyz.shape[1] == 1:
            interp = coarse_feats.expand(-1, fine_xyz.shape[1], -1)
        else:
            ik, w = nn if nn is not None else interpolation_neighbours(fine_xyz, coarse_xyz)
            interp = (gather(coarse_feats, ik) * w.unsqueeze(-1)).sum(2)
        x = interp if fine_feats is None else torch.cat([interp, fine_feats], -1)
        return self.mlp(x)


@dataclass
class Grouping:
    """The point-only index work of one forward pass, for B point sets of N points.

    Attributes (long indices unless said): ``sa1_centres (B, M1)`` into the points,
    ``sa1_groups (B, M1, k1)`` into the points, ``sa2_centres (B, M2)`` and ``sa2_groups (B, M2, k2)``
    into the SA1 centres, ``fp2_idx``/``fp2_w (B, M1, 3)`` (SA2 centres nearest each SA1 centre and
    their float inverse-distance weights), ``fp1_idx``/``fp1_w (B, N, 3)`` (SA1 centres nearest each
    point).
    """

    sa1_centres: torch.Tensor
    sa1_groups: torch.Tensor
    sa2_centres: torch.Tensor
    sa2_groups: torch.Tensor
    fp2_idx: torch.Tensor
    fp2_w: torch.Tensor
    fp1_idx: torch.Tensor
    fp1_w: torch.Tensor

    def take(self, rows: torch.Tensor) -> Grouping:
        """The groupings of batch rows ``rows (B',)``."""
        return Grouping(**{k: v[rows] for k, v in self.__dict__.items()})

    @staticmethod
    def cat(parts: Sequence[Grouping]) -> Grouping:
        return Grouping(**{k: torch.cat([getattr(p, k) for p in parts]) for k in parts[0].__dict__})


def interpolation_neighbours(
    fine_xyz: torch.Tensor, coarse_xyz: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The 3 nearest coarse points of each fine point and their normalised inverse-distance weights:
    ``(B, F, 3)`` long, ``(B, F, 3)``."""
    d = torch.cdist(fine_xyz, coarse_xyz)
    dk, ik = d.topk(3, dim=-1, largest=False)
    w = 1.0 / (dk + 1e-8)
    return ik, w / w.sum(-1, keepdim=True)


@dataclass(frozen=True)
class PointNet2Config:
    sa1: tuple[int, float, int] = (512, 0.2, 32)
    sa2: tuple[int, float, int] = (128, 0.4, 64)
    out_dim: int = 64


class PointNet2(nn.Module):
    """Per-point features ``(B, N, out_dim)`` and a global feature ``(B, 512)`` from points and normals."""

    def __init__(self, config: PointNet2Config | None = None):
        super().__init__()
        c = config or PointNet2Config()
        self.sa1 = SetAbstraction(c.sa1[0], c.sa1[1], c.sa1[2], 3, [64, 128])
        self.sa2 = SetAbstraction(c.sa2[0], c.sa2[1], c.sa2[2], 128, [128, 256])
        self.sa3 = SetAbstraction(None, 0.0, 0, 256, [256, 512])
        self.fp3 = FeaturePropagation(512 + 256, [256, 256])
        self.fp2 = FeaturePropagation(256 + 128, [256, 128])
        self.fp1 = FeaturePropagation(128 + 3, [128, c.out_dim])

    @torch.no_grad()
    def grouping(self, points: torch.Tensor) -> Grouping:
        """The sampling, grouping and interpolation indices of ``points (B, N, 3)`` (no weights)."""
        c1, g1 = self.sa1.indices(points)
        x1 = gather(points, c1)
        c2, g2 = self.sa2.indices(x1)
        x2 = gather(x1, c2)
        i2, w2 = interpolation_neighbours(x1, x2)
        i1, w1 = interpolation_neighbours(points, x1)
        return Grouping(c1, g1, c2, g2, i2, w2, i1, w1)

    def forward(
        self, points: torch.Tensor, normals: torch.Tensor, grouping: Grouping | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``points (B, N, 3)`` metres (CoM-centred), ``normals (B, N, 3)`` -> ``(B, N, D)``, ``(B, 512)``.

        ``grouping``: ``self.grouping(points)`` computed beforehand (e.g. cached per object), or None.
        """
        gr = grouping if grouping is not None else self.grouping(points)
        x1, f1 = self.sa1(points, normals, (gr.sa1_centres, gr.sa1_groups))
        x2, f2 = self.sa2(x1, f1, (gr.sa2_centres, gr.sa2_groups))
        x3, f3 = self.sa3(x2, f2)
        g2 = self.fp3(x2, x3, f2, f3)
        g1 = self.fp2(x1, x2, f1, g2, (gr.fp2_idx, gr.fp2_w))
        g0 = self.fp1(points, x1, normals, g1, (gr.fp1_idx, gr.fp1_w))
        return g0, f3[:, 0]
