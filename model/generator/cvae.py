"""The three successive cVAEs of the generator: contact -> part -> force.

Each stage is a conditional VAE whose condition is the per-point object features (PointNet++) plus the
maps of the stages before it (ground truth while training, the stage's own samples at inference). Its
encoder sees the target map too and pools over points to a 16-d latent; its decoder broadcasts a
latent to every point. Shapes: N object points, D feature channels, latent L = 16.
"""

from __future__ import annotations

import torch
from torch import nn


def point_mlp(cin: int, hidden: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(cin, hidden),
        nn.ReLU(),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        nn.Linear(hidden, cout),
    )


class StageCVAE(nn.Module):
    """One cVAE over per-point maps.

    Args:
        feat_dim: D, channels of the per-point object features.
        cond_dim: channels of the previous stages' maps used as condition (0 for the first stage).
        target_dim: channels of this stage's map (1 for contact, 16 for part and force one-hots).
        out_dim: channels the decoder emits per point (logits).
        latent_dim: L.
        pool: how the encoder pools its point features: ``"max"``, or ``"max+weighted"``: the
            max-pool plus the mean weighted by the target's first channel (for the contact
            stage, the features of where the hand touches; one channel in 65 of the encoder's
            input otherwise, which the latent then barely reads).
        learned_prior: the latent's prior is a diagonal Gaussian computed from the condition
            alone (object features and earlier maps, max-pooled: ``prior``), as in the cVAE of
            Sohn et al. (2015), instead of N(0, I). The KL is then taken to it, and inference
            draws from it. Its head starts at zero, so the prior starts as N(0, I).
    """

    def __init__(
        self, feat_dim: int, cond_dim: int, target_dim: int, out_dim: int, latent_dim: int = 16,
        hidden: int = 128, pool: str = "max", learned_prior: bool = False,
    ):  # fmt: skip
        super().__init__()
        if pool not in ("max", "max+weighted"):
            raise ValueError(f"unknown pool {pool!r}: 'max' or 'max+weighted'")
        self.pool = pool
        self.latent_dim = latent_dim
        self.enc_point = point_mlp(feat_dim + cond_dim + target_dim, hidden, hidden)
        self.enc_head = nn.Linear(hidden, 2 * latent_dim)
        self.dec = point_mlp(feat_dim + cond_dim + latent_dim, hidden, out_dim)
        self.prior_point: nn.Sequential | None = None
        self.prior_head: nn.Linear | None = None
        if learned_prior:
            self.prior_point = point_mlp(feat_dim + cond_dim, hidden, hidden)
            self.prior_head = nn.Linear(hidden, 2 * latent_dim)
            nn.init.zeros_(self.prior_head.weight)
            nn.init.zeros_(self.prior_head.bias)

    def prior(
        self, feats: torch.Tensor, cond: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The latent's prior given the condition: ``mu, logvar (B, L)`` (zeros: N(0, I))."""
        if self.prior_point is None or self.prior_head is None:
            z = feats.new_zeros(feats.shape[0], self.latent_dim)
            return z, z
        x = torch.cat([t for t in (feats, cond) if t is not None], -1)
        mu, logvar = self.prior_head(self.prior_point(x).max(dim=1).values).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 10.0)

    def draw(
        self, feats: torch.Tensor, cond: torch.Tensor | None, generator: torch.Generator | None
    ) -> torch.Tensor:
        """One latent per row from the prior, ``(B, L)``."""
        eps = standard_normal(feats, self.latent_dim, generator)
        if self.prior_head is None:
            return eps
        mu, logvar = self.prior(feats, cond)
        return mu + eps * torch.exp(0.5 * logvar)

    def kl_dims(
        self,
        mu: torch.Tensor,
        logvar: torch.Tensor,
        feats: torch.Tensor,
        cond: torch.Tensor | None,
    ) -> torch.Tensor:
        """KL of the posterior ``N(mu, exp(logvar))`` to this stage's prior, ``(B, L)`` nats (the
        closed form against N(0, I) when the prior is not learned)."""
        if self.prior_head is None:
            return kl_per_dim(mu, logvar)
        return kl_per_dim(mu, logvar, *self.prior(feats, cond))

    def encode(
        self, feats: torch.Tensor, cond: torch.Tensor | None, target: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``feats (B, N, D)``, ``cond (B, N, Cc)``, ``target (B, N, Ct)`` -> ``mu, logvar (B, L)``."""
        x = torch.cat([t for t in (feats, cond, target) if t is not None], -1)
        h = self.enc_point(x)
        pooled = h.max(dim=1).values
        if self.pool == "max+weighted":
            w = target[..., :1].clamp(min=0.0)
            pooled = pooled + (w * h).sum(1) / w.sum(1).clamp(min=1e-6)
        mu, logvar = self.enc_head(pooled).chunk(2, dim=-1)
        return mu, logvar.clamp(-10.0, 10.0)

    def decode(
        self, feats: torch.Tensor, cond: torch.Tensor | None, z: torch.Tensor
    ) -> torch.Tensor:
        """``z (B, L)`` -> per-point logits ``(B, N, out_dim)``."""
        zz = z.unsqueeze(1).expand(-1, feats.shape[1], -1)
        x = torch.cat([t for t in (feats, cond, zz) if t is not None], -1)
        return self.dec(x)


def standard_normal(
    feats: torch.Tensor, latent_dim: int, generator: torch.Generator | None
) -> torch.Tensor:
    """One N(0, I) latent per row of ``feats (B, ...)``, ``(B, latent_dim)``, drawn on the CPU
    from ``generator`` (so the draws do not depend on the device) and moved to ``feats``'s."""
    eps = torch.randn((feats.shape[0], latent_dim), generator=generator, dtype=feats.dtype)
    return eps.to(feats.device)


def reparameterise(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    return mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)


def kl_per_dim(
    mu: torch.Tensor,
    logvar: torch.Tensor,
    prior_mu: torch.Tensor | None = None,
    prior_logvar: torch.Tensor | None = None,
) -> torch.Tensor:
    """KL(q || p) per sample and latent dimension, ``(B, L)`` nats, for diagonal Gaussians
    ``q = N(mu, exp(logvar))`` and ``p = N(prior_mu, exp(prior_logvar))`` (None: N(0, I))."""
    if prior_mu is None or prior_logvar is None:
        return -0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp())
    return 0.5 * (
        prior_logvar - logvar + (logvar.exp() + (mu - prior_mu).pow(2)) / prior_logvar.exp() - 1.0
    )


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(q || N(0, I)) per sample, ``(B,)``."""
    return kl_per_dim(mu, logvar).sum(-1)
