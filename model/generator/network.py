"""The force-aware contact generator: PointNet++ object features + three successive cVAEs.

Paper, "Generator Structure and Training Losses": the positions and normals of the sampled object
points go through PointNet++; its features condition every encoder and decoder of three cVAEs
(contact likelihood, hand part, normal-force bin), each stage also conditioned on the maps before it.

``GeneratorConfig(force_branch=False)`` is the paper's ablation 1 ("no force prediction in training
and inference"): the network has no force cVAE at all (no encoder, no decoder, no weights), so its
outputs carry ``force_logits = None``; the losses then have no force and no stability term (the
latter needs forces). Downstream code asks ``GeneratorOutput.has_force`` / the config.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from forcegrasp.model.hand.constants import NUM_PARTS

from .anchors import AnchorStage
from .cvae import StageCVAE, reparameterise
from .pointnet2 import Grouping, PointNet2, PointNet2Config

CONTACT_DECODERS = ("cvae", "anchors")  # ``GeneratorConfig.contact_decoder``


@dataclass(frozen=True)
class GeneratorConfig:
    latent_dim: int = 16
    num_parts: int = NUM_PARTS
    num_force_bins: int = 16
    hidden: int = 128
    pointnet: PointNet2Config = PointNet2Config()
    force_branch: bool = True  # False: ablation without the force cVAE (no force output)
    contact_pool: str = "max"  # the contact encoder's pooling (``cvae.StageCVAE``)
    learned_prior: bool = False  # each stage's prior computed from its condition (``cvae``)
    # Scale of the absolute point coordinates (metres, centred on the centre of mass) appended to
    # the per-point features that every encoder and decoder reads; 0 leaves them out (the paper).
    # PointNet++'s per-point features are built from relative coordinates and normals: two points
    # of one flat face look alike, so a decoder cannot put a latent's contact on one end of it.
    point_xyz_scale: float = 0.0
    # "cvae": the paper's contact and part cVAEs (per-point decoders); "anchors": one cVAE whose
    # decoder places an anchor per hand part and gives both maps from it (``anchors.AnchorStage``).
    contact_decoder: str = "cvae"

    def __post_init__(self) -> None:
        if self.contact_decoder not in CONTACT_DECODERS:
            raise ValueError(
                f"contact_decoder must be one of {CONTACT_DECODERS}, got {self.contact_decoder!r}"
            )

    @property
    def feat_dim(self) -> int:
        """Channels of the per-point features the cVAEs read."""
        return self.pointnet.out_dim + (3 if self.point_xyz_scale > 0 else 0)


@dataclass
class GeneratorOutput:
    """Per-point predictions for a batch. Shapes: B objects, N points, S force bins.

    Attributes:
        contact: (B, N) contact likelihood in [0, 1].
        part_logits: (B, N, 16).
        force_logits: (B, N, S) normal-force bin logits; None from a generator without the force
            branch (``GeneratorConfig.force_branch=False``).
        kl: (B,) summed KL of the stages (zero at inference).
        kl_dims: (B, K * L) the KL of every latent dimension of the K stages, nats (training
            passes only; what the free-bits form of the loss reads).
        anchors, anchor_presence: (B, 16, 3) metres (the regressed positions, before their snap
            onto the points) and (B, 16) logits, from the anchor decoder
            (``GeneratorConfig.contact_decoder="anchors"``) only; None otherwise.
    """

    contact: torch.Tensor
    part_logits: torch.Tensor
    force_logits: torch.Tensor | None
    kl: torch.Tensor
    kl_dims: torch.Tensor | None = None
    anchors: torch.Tensor | None = None
    anchor_presence: torch.Tensor | None = None

    @property
    def has_force(self) -> bool:
        return self.force_logits is not None

    @property
    def part(self) -> torch.Tensor:
        """(B, N) most likely part id, 0..15."""
        return self.part_logits.argmax(-1)


class ForceAwareGenerator(nn.Module):
    def __init__(self, config: GeneratorConfig | None = None):
        super().__init__()
        c = self.config = config or GeneratorConfig()
        d = c.feat_dim
        self.backbone = PointNet2(c.pointnet)
        lp = c.learned_prior
        self.anchor_vae: AnchorStage | None = None
        if c.contact_decoder == "anchors":
            if lp:
                raise ValueError("the anchor decoder has no learned prior")
            self.anchor_vae = AnchorStage(d, c.num_parts, c.latent_dim, c.hidden)
        else:
            self.contact_vae = StageCVAE(d, 0, 1, 1, c.latent_dim, c.hidden, c.contact_pool, lp)
            self.part_vae = StageCVAE(
                d, 1, c.num_parts, c.num_parts, c.latent_dim, c.hidden, learned_prior=lp
            )
        self.force_vae: StageCVAE | None = None
        if c.force_branch:
            self.force_vae = StageCVAE(
                d, 1 + c.num_parts, c.num_force_bins, c.num_force_bins, c.latent_dim, c.hidden,
                learned_prior=lp,
            )  # fmt: skip

    def point_features(
        self, points: torch.Tensor, normals: torch.Tensor, grouping: Grouping | None = None
    ) -> torch.Tensor:
        """What the cVAEs read per point, ``(B, N, config.feat_dim)``: PointNet++'s features of
        ``points, normals (B, N, 3)``, then ``point_xyz_scale * points`` when that is set."""
        feats, _ = self.backbone(points, normals, grouping)
        if self.config.point_xyz_scale > 0:
            feats = torch.cat([feats, self.config.point_xyz_scale * points.to(feats.dtype)], -1)
        return feats

    def forward(
        self,
        points: torch.Tensor,
        normals: torch.Tensor,
        contact: torch.Tensor,
        part: torch.Tensor,
        force_onehot: torch.Tensor,
        grouping: Grouping | None = None,
    ) -> GeneratorOutput:
        """Training pass (teacher forcing): reconstruct the ground-truth maps.

        Args:
            points: (B, N, 3) metres, centred on the centre of mass. normals: (B, N, 3).
            contact: (B, N) in [0, 1]. part: (B, N) long 0..15. force_onehot: (B, N, S) (not
            read without the force branch).
            grouping: ``self.backbone.grouping(points)`` computed beforehand (cached), or None.
        """
        feats = self.point_features(points, normals, grouping)
        c_in = contact.unsqueeze(-1)
        p_in = F.one_hot(part, self.config.num_parts).to(feats.dtype)
        anchors = presence = None
        if self.anchor_vae is not None:
            mu1, lv1 = self.anchor_vae.encode(feats, points, contact, part)
            dec = self.anchor_vae.decode(feats, points, reparameterise(mu1, lv1))
            contact_hat, p_logit = dec.contact, dec.part_logits
            anchors, presence = dec.raw_anchors, dec.presence_logits
            dims = [self.anchor_vae.kl_dims(mu1, lv1)]
        else:
            mu1, lv1 = self.contact_vae.encode(feats, None, c_in)
            c_logit = self.contact_vae.decode(feats, None, reparameterise(mu1, lv1))
            contact_hat = torch.sigmoid(c_logit[..., 0])
            mu2, lv2 = self.part_vae.encode(feats, c_in, p_in)
            p_logit = self.part_vae.decode(feats, c_in, reparameterise(mu2, lv2))
            dims = [
                self.contact_vae.kl_dims(mu1, lv1, feats, None),
                self.part_vae.kl_dims(mu2, lv2, feats, c_in),
            ]
        f_logit = None
        if self.force_vae is not None:
            cond3 = torch.cat([c_in, p_in], -1)
            mu3, lv3 = self.force_vae.encode(feats, cond3, force_onehot)
            f_logit = self.force_vae.decode(feats, cond3, reparameterise(mu3, lv3))
            dims.append(self.force_vae.kl_dims(mu3, lv3, feats, cond3))
        kl_dims = torch.cat(dims, -1)
        return GeneratorOutput(
            contact_hat, p_logit, f_logit, kl_dims.sum(-1), kl_dims, anchors, presence
        )

    @torch.no_grad()
    def sample(
        self, points: torch.Tensor, normals: torch.Tensor, generator: torch.Generator | None = None
    ) -> GeneratorOutput:
        """Inference: draw each stage's latent from its prior (N(0, I), or the learned prior of
        ``GeneratorConfig.learned_prior``) and chain the stages.

        ``points (B, N, 3)``, ``normals (B, N, 3)``; one sample per batch row (repeat rows for more).
        """
        return self._chain(self.point_features(points, normals), points, generator)

    @torch.no_grad()
    def sample_one_object(
        self,
        points: torch.Tensor,
        normals: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
    ) -> GeneratorOutput:
        """``n`` samples for one object: ``sample`` on ``n`` copies of ``points (N, 3)``,
        ``normals (N, 3)`` (the same draws for the same generator state), with PointNet++ run once
        and its features shared by the ``n`` rows. Outputs are ``(n, N, ...)``."""
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        pts = points.reshape(1, -1, 3)
        feats = self.point_features(pts, normals.reshape(1, -1, 3))
        return self._chain(feats.expand(n, -1, -1), pts.expand(n, -1, -1), generator)

    def _chain(
        self, feats: torch.Tensor, points: torch.Tensor, generator: torch.Generator | None
    ) -> GeneratorOutput:
        """The stages on object features ``(B, N, D)`` of ``points (B, N, 3)``, each latent drawn
        from its prior."""
        b = feats.shape[0]
        anchors = presence = None
        if self.anchor_vae is not None:
            dec = self.anchor_vae.decode(feats, points, self.anchor_vae.draw(feats, generator))
            contact, p_logit = dec.contact, dec.part_logits
            anchors, presence = dec.raw_anchors, dec.presence_logits
        else:
            cv = self.contact_vae
            contact = torch.sigmoid(cv.decode(feats, None, cv.draw(feats, None, generator))[..., 0])
            c_in = contact.unsqueeze(-1)
            p_logit = self.part_vae.decode(feats, c_in, self.part_vae.draw(feats, c_in, generator))
        c_in = contact.unsqueeze(-1)
        f_logit = None
        if self.force_vae is not None:
            p_in = F.one_hot(p_logit.argmax(-1), self.config.num_parts).to(feats.dtype)
            cond3 = torch.cat([c_in, p_in], -1)
            f_logit = self.force_vae.decode(
                feats, cond3, self.force_vae.draw(feats, cond3, generator)
            )
        zeros = torch.zeros(b, dtype=feats.dtype)
        return GeneratorOutput(contact, p_logit, f_logit, zeros, None, anchors, presence)

    @torch.no_grad()
    def sample_force_given(
        self,
        points: torch.Tensor,
        normals: torch.Tensor,
        contact: torch.Tensor,
        part: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """The force stage alone, conditioned on given contact and part maps (e.g. a label's) with
        its latent drawn from its prior: how well the forces are predicted where the contact is known.

        ``points, normals (B, N, 3)``, ``contact (B, N)``, ``part (B, N)`` long -> force logits
        ``(B, N, S)``. Raises ``ValueError`` without the force branch.
        """
        if self.force_vae is None:
            raise ValueError("this generator has no force branch")
        feats = self.point_features(points, normals)
        p_in = F.one_hot(part, self.config.num_parts).to(feats.dtype)
        cond = torch.cat([contact.to(feats.dtype).unsqueeze(-1), p_in], -1)
        return self.force_vae.decode(feats, cond, self.force_vae.draw(feats, cond, generator))
