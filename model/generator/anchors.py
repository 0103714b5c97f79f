"""A contact-and-part cVAE whose decoder places one anchor per hand part on the object.

The paper's contact decoder (``cvae.StageCVAE``) maps each point's features and a broadcast latent
to that point's contact logit. It has to learn, point by point, where a latent puts the hand; on
this machine it did not fit even 64 training samples below their per-object mean map
(``benchmarks/results/generator_stages_s9``). This decoder reads the latent through explicit
locations instead:

- a head on the object's code (a max-pooled MLP of the point features and coordinates) and the
  latent regresses, for each of the P = 16 hand parts, a position, a presence ``g_h`` in (0, 1)
  and a radius ``r_h`` (metres); the position is snapped onto the points (a soft nearest point),
  which gives part ``h``'s anchor ``a_h``;
- the contact likelihood of point ``p`` is ``max_h g_h k_h(p)`` with the heavy-tailed kernel
  ``k_h(p) = (1 + |p - a_h|^2 / r_h^2)^(-1/2)``: 1 at the anchor, ``r_h / distance`` far away, the
  shape of the labels' ``min(1, 1 / d)`` (``model.contact``); the part logits are
  ``part_sharpness * log(g_h k_h(p))``, so a point's part is the part whose term is largest there.

The contact and part maps come from one latent: this stage stands for the paper's first two
cVAEs (``GeneratorConfig(contact_decoder="anchors")``); the force cVAE after it is unchanged.
The encoder reads the label's anchors: which parts touch and their contact centroids
(``anchor_targets``), beside the object's code. The regressed positions are also pulled towards
those centroids (``losses.anchor_loss``). A first form of this decoder, which scored every point
per part and took the softmax-weighted mean of the points, with an encoder that pooled the
contact-weighted point features, fitted 64 training samples only a little better than the
per-point decoder (``benchmarks/results/generator_anchors_s10``).

Shapes: B objects, N points, D feature channels, P parts, L latent dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .cvae import kl_per_dim, point_mlp, standard_normal

PRESENT_CONTACT = 0.5  # a part is in contact in a label when one of its points has C above this


@dataclass
class AnchorDecoding:
    """What the anchor decoder gives for a batch.

    Attributes:
        contact: (B, N) contact likelihood in [0, 1].
        part_logits: (B, N, P).
        anchors: (B, P, 3) metres, in the frame of the points.
        presence_logits: (B, P).
        radius_m: (B, P).
        raw_anchors: (B, P, 3) metres: the regressed positions before the snap onto the points.
    """

    contact: torch.Tensor
    part_logits: torch.Tensor
    anchors: torch.Tensor
    presence_logits: torch.Tensor
    radius_m: torch.Tensor
    raw_anchors: torch.Tensor


class AnchorStage(nn.Module):
    """The contact-and-part cVAE with the anchor decoder (module docstring).

    Args:
        feat_dim: D. num_parts: P. latent_dim: L. hidden: MLP width.
        xyz_scale: the coordinates (metres, centred on the centre of mass) enter the MLPs times this.
        snap_m: the width of the soft nearest-point snap of a regressed anchor onto the points.
        radius_min_m: the anchors' smallest radius; ``radius_scale_m``: the radius is
            ``radius_min_m + radius_scale_m * softplus(raw)`` (no upper bound: a sigmoid onto a
            range saturated at its top in a trial, and the anchor then fitted only the far tail).
        part_sharpness: the factor on ``log(g_h k_h)`` in the part logits.
    """

    def __init__(
        self, feat_dim: int, num_parts: int, latent_dim: int = 16, hidden: int = 128,
        xyz_scale: float = 10.0, snap_m: float = 0.005, radius_min_m: float = 0.002,
        radius_scale_m: float = 0.005, part_sharpness: float = 5.0,
    ):  # fmt: skip
        super().__init__()
        self.num_parts, self.latent_dim = num_parts, latent_dim
        self.xyz_scale, self.snap_m = xyz_scale, snap_m
        self.radius_min_m, self.radius_scale_m = radius_min_m, radius_scale_m
        self.part_sharpness = part_sharpness
        self.enc_point = point_mlp(feat_dim + 3, hidden, hidden)
        self.enc_head = point_mlp(hidden + 4 * num_parts, hidden, 2 * latent_dim)
        self.dec_point = point_mlp(feat_dim + 3, hidden, hidden)
        self.dec_head = point_mlp(hidden + latent_dim, 2 * hidden, 5 * num_parts)

    def _code(self, mlp: nn.Module, feats: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """The object's code, ``(B, hidden)``: the max-pool of ``mlp`` over the points."""
        x = torch.cat([feats, self.xyz_scale * points.to(feats.dtype)], -1)
        return mlp(x).max(dim=1).values

    def encode(
        self, feats: torch.Tensor, points: torch.Tensor, contact: torch.Tensor, part: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``feats (B, N, D)``, ``points (B, N, 3)``, ``contact (B, N)``, ``part (B, N)`` long
        -> ``mu, logvar (B, L)``. The encoder reads the label's anchors (``anchor_targets``)."""
        present, centroids = anchor_targets(points.to(feats.dtype), contact, part, self.num_parts)
        x = torch.cat(
            [self._code(self.enc_point, feats, points), present,
             self.xyz_scale * centroids.flatten(1)], -1,
        )  # fmt: skip
        mu, logvar = self.enc_head(x).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 10.0)

    def decode(self, feats: torch.Tensor, points: torch.Tensor, z: torch.Tensor) -> AnchorDecoding:
        """``feats (B, N, D)``, ``points (B, N, 3)``, ``z (B, L)`` -> the maps and the anchors.

        Each part's position is regressed from the object's code and the latent, then snapped onto
        the points: the anchor is the mean of the points weighted by ``softmax(-d^2 / 2 snap^2)``
        of their distance ``d`` to the regressed position (``raw_anchors``)."""
        pts = points.to(feats.dtype)
        b, p = pts.shape[0], self.num_parts
        out = self.dec_head(torch.cat([self._code(self.dec_point, feats, pts), z], -1))
        out = out.reshape(b, p, 5)
        raw = out[..., :3] / self.xyz_scale  # (B, P, 3) metres
        presence, r_raw = out[..., 3], out[..., 4]
        d2_raw = ((pts.unsqueeze(1) - raw.unsqueeze(2)) ** 2).sum(-1)  # (B, P, N)
        snap = torch.softmax(-d2_raw / (2 * self.snap_m**2), dim=-1)
        anchors = torch.einsum("bpn,bnd->bpd", snap, pts)
        radius = self.radius_min_m + self.radius_scale_m * torch.nn.functional.softplus(r_raw)
        d2 = ((pts.unsqueeze(2) - anchors.unsqueeze(1)) ** 2).sum(-1)  # (B, N, P)
        log_k = -0.5 * torch.log1p(d2 / radius.unsqueeze(1) ** 2)
        log_term = torch.nn.functional.logsigmoid(presence).unsqueeze(1) + log_k
        contact = log_term.max(dim=-1).values.exp()
        return AnchorDecoding(
            contact, self.part_sharpness * log_term, anchors, presence, radius, raw
        )

    def draw(self, feats: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """One latent per row from N(0, I), ``(B, L)``."""
        return standard_normal(feats, self.latent_dim, generator)

    @staticmethod
    def kl_dims(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
        """KL to N(0, I) per latent dimension, ``(B, L)`` nats."""
        return kl_per_dim(mu, logvar)


def anchor_targets(
    points: torch.Tensor, contact: torch.Tensor, part: torch.Tensor, num_parts: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The labels' anchors: per part, whether it is in contact and its contact centroid.

    A part is present when one of its points has contact above ``PRESENT_CONTACT``; its centroid
    is the mean of its points weighted by ``contact ** 4`` (the contact patch, not the tail).

    Args: points (B, N, 3) metres; contact (B, N); part (B, N) long.
    Returns: present (B, P) float 0/1; centroids (B, P, 3) metres (zeros where absent).
    """
    onehot = torch.nn.functional.one_hot(part, num_parts).to(points.dtype)  # (B, N, P)
    c = contact.to(points.dtype).unsqueeze(-1)
    present = ((c > PRESENT_CONTACT) & (onehot > 0)).any(dim=1).to(points.dtype)
    w = onehot * c**4
    centroids = torch.einsum("bnp,bnd->bpd", w, points) / w.sum(1).clamp(min=1e-9).unsqueeze(-1)
    return present, centroids * present.unsqueeze(-1)
