"""Training losses of the generator (paper eq. for L_cVAE; weights from PROTOCOL.md).

L = w (w_rec L_rec + w_KL L_KL + w_stab L_stability), with
L_rec = L_c (L1, weighted 1 + 5c) + 0.5 L_part (NLL) + L_force, L_stability the interval-bound loss on
F_hat * C_hat (log form, weight 2; or on F_hat at the labelled contacts, ``stability_forces``), and
the sample weight w = min(1, 5 cm / displacement).

L_force: the paper calls it an L1 loss on the force representation, which is the one-hot bin vector
v_F. We take it as L1 between the predicted bin distribution softmax(logits) and the one-hot target,
weighted 1 + 5c. An L1 on the soft-argmax *decoded* force instead saturates: with t = 0.02 the
decoder is nearly a hard argmax, its gradient vanishes, and in a first training run here the force
branch collapsed to "zero force everywhere" within three epochs and never left it (its L1 stayed at
0.1218 N for 24 epochs). The decoded force F_hat still feeds the stability loss.
``force_loss="ce"`` (cross-entropy over the bins, weighted the same way) is offered beside it: the
L1 on bin vectors has a small gradient near a uniform prediction and learned slowly here (see
``tests/test_generator.py``).

Without the force branch (``out.force_logits is None``, the paper's ablation 1) L_force and
L_stability are left out (the stability loss is a function of the predicted forces): the terms dict
then has no ``force`` and no ``stability`` key.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from forcegrasp.model.contact import SPREAD_THRESHOLD
from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.stability import stability_loss

from .anchors import anchor_targets
from .network import GeneratorOutput


@dataclass(frozen=True)
class LossWeights:
    rec: float = 1.0
    part: float = 0.5
    stability: float = 2.0
    kl_start: float = 1e-7
    kl_end: float = 0.05
    contact_boost: float = 5.0  # the "5" of the (1 + 5 c) weighting
    force_loss: str = "l1"  # "l1" (paper: L1 on the bin vectors) or "ce" (cross-entropy on bins)
    # Free bits: nats of KL per latent dimension that cost nothing (0: the plain KL). The loss then
    # reads sum_d max(free_bits, KL_d) for each sample, so the encoder may carry up to this much
    # information per dimension at no cost. Against posterior collapse: see ``kl_term``.
    free_bits: float = 0.0
    # Epochs over which the KL weight ramps from kl_start to kl_end (1: the first epoch). A ramp
    # over the whole run lets the decoder learn to read its latent before the KL pulls the
    # posterior to the prior: on the overfit check of 16 samples (4 object-rotations x 4 grasps),
    # a ramp to 0.005 over all 800 steps gave prior draws nearer to a real grasp of their object
    # than the per-object mean map (contact L1 0.1885 against 0.2002, median maximum 0.72); KL
    # 0.001 from the first epoch gave 0.1990, no KL 0.2095. On the full data, 10 epochs with the
    # ramp gave no sharper prior draws (benchmarks/results/generator_ramp_s5).
    kl_ramp_epochs: float = 1.0
    # Weight of the anchor term (``anchor_loss``), read only with the anchor decoder
    # (``GeneratorConfig.contact_decoder="anchors"``): its anchors pulled towards the labels'
    # per-part contact centroids, and its presences to the labels' parts in contact.
    anchor: float = 0.1
    anchor_scale_m: float = 0.01  # an anchor this far from its centroid costs 1 (squared error)
    # Which forces the stability term judges (``stability_forces``): "predicted-contact" is the
    # paper's F_hat * C_hat; "label-contact" is F_hat on the points whose LABELLED contact exceeds
    # the spreading threshold (0.11), the points where keypoint selection reads the forces, with no
    # contact likelihood factor, so the term reaches the force stage only and not the contact maps.
    stability_on: str = "predicted-contact"


def contact_weights(contact: torch.Tensor, boost: float = 5.0) -> torch.Tensor:
    """The per-point weights ``1 + boost c`` of the contact and force terms, shape of ``contact``."""
    return 1.0 + boost * contact


def contact_l1(
    contact_hat: torch.Tensor, contact: torch.Tensor, boost: float = 5.0
) -> torch.Tensor:
    """The contact term of L_rec, ``(1 + boost c) |c_hat - c|`` averaged over points:
    ``(..., N)`` -> ``(...)``. Broadcasts, so ``(D, 1, N)`` draws against ``(1, L, N)`` labels
    give the ``(D, L)`` table of every draw against every label."""
    return (contact_weights(contact, boost) * (contact_hat - contact).abs()).mean(-1)


def anchor_loss(
    out: GeneratorOutput,
    points: torch.Tensor,
    contact: torch.Tensor,
    part: torch.Tensor,
    scale_m: float = 0.01,
) -> torch.Tensor:
    """The anchor decoder's own term, ``(B,)``: the binary cross-entropy of its part presences
    against the label's parts in contact (mean over parts), plus the squared distance of each
    present part's anchor to the label's contact centroid in units of ``scale_m`` (mean over the
    present parts); ``anchors.anchor_targets`` gives the targets. Needs ``out.anchors``."""
    if out.anchors is None or out.anchor_presence is None:
        raise ValueError("anchor_loss needs the anchor decoder's outputs")
    present, centroids = anchor_targets(points, contact, part, out.anchors.shape[1])
    bce = F.binary_cross_entropy_with_logits(out.anchor_presence, present, reduction="none")
    d2 = ((out.anchors - centroids) ** 2).sum(-1) / scale_m**2
    place = (present * d2).sum(-1) / present.sum(-1).clamp(min=1.0)
    return bce.mean(-1) + place


def kl_term(out: GeneratorOutput, w: LossWeights) -> torch.Tensor:
    """The KL the loss pays, ``(B,)`` nats: ``out.kl``, or with ``w.free_bits > 0`` the sum over
    latent dimensions of ``max(free_bits, KL_d)``.

    Why: the reconstruction terms are means over points (about 0.25 for the contact map), while
    the KL is a sum over 32-48 latent dimensions, so at the KL weight of 0.05 the first recipe's
    runs gave the latents up within two epochs (summed KL 0.10 on training batches at epoch 2, and
    0.002 on validation without the force branch): the decoder then draws the same mean map for
    every latent, which is blurred by construction. The floor keeps the first nats free; the
    reported ``kl`` term stays the true KL.
    """
    if w.free_bits <= 0.0 or out.kl_dims is None:
        return out.kl
    return out.kl_dims.clamp(min=w.free_bits).sum(-1)


def kl_weight(step: int, steps_per_epoch: int, w: LossWeights) -> float:
    """KL weight ramped linearly from ``kl_start`` to ``kl_end`` over the first
    ``w.kl_ramp_epochs`` epochs."""
    frac = min(1.0, step / max(1.0, steps_per_epoch * w.kl_ramp_epochs))
    return w.kl_start + frac * (w.kl_end - w.kl_start)


def generator_loss(
    out: GeneratorOutput,
    bins: ForceBins,
    points: torch.Tensor,
    normals: torch.Tensor,
    contact: torch.Tensor,
    part: torch.Tensor,
    force: torch.Tensor,
    sample_weight: torch.Tensor,
    kl_w: float,
    w: LossWeights | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted batch loss and its terms.

    Args: points, normals (B, N, 3); contact (B, N); part (B, N) long; force (B, N) newtons;
    sample_weight (B,). Returns the scalar loss and a dict of per-term batch means.
    """
    w = w or LossWeights()
    l_c = contact_l1(out.contact, contact, w.contact_boost)
    l_part = F.cross_entropy(out.part_logits.transpose(1, 2), part, reduction="none").mean(-1)
    rec = l_c + w.part * l_part
    terms = {"contact": float(l_c.detach().mean()), "part": float(l_part.detach().mean())}
    if out.anchors is not None and w.anchor > 0:
        l_anchor = anchor_loss(out, points, contact, part, w.anchor_scale_m)
        rec = rec + w.anchor * l_anchor
        terms["anchor"] = float(l_anchor.detach().mean())
    if out.force_logits is None:  # no force branch: no force term, no stability term
        total = sample_weight * (w.rec * rec + kl_w * kl_term(out, w))
    else:
        cw = contact_weights(contact, w.contact_boost)
        l_f, l_stab = _force_terms(
            out.force_logits, out.contact, contact, bins, points, normals, force, cw, w
        )
        rec = rec + l_f
        total = sample_weight * (w.rec * rec + kl_w * kl_term(out, w) + w.stability * l_stab)
        terms["force"] = float(l_f.detach().mean())
        terms["stability"] = float(l_stab.detach().mean())
    terms["kl"] = float(out.kl.detach().mean())
    return total.mean(), terms


def _force_terms(
    force_logits: torch.Tensor,
    contact_hat: torch.Tensor,
    contact: torch.Tensor,
    bins: ForceBins,
    points: torch.Tensor,
    normals: torch.Tensor,
    force: torch.Tensor,
    cw: torch.Tensor,
    w: LossWeights,
) -> tuple[torch.Tensor, torch.Tensor]:
    """L_force and L_stability per sample, each (B,): ``force_logits (B, N, S)``,
    ``contact_hat (B, N)`` the predicted contact, ``contact (B, N)`` the labelled one, ``force (B, N)``
    newtons, ``cw (B, N)`` the (1 + 5 c) weights."""
    probs = torch.softmax(force_logits, -1)
    f_hat = bins.decode(probs)
    onehot = bins.encode(force)
    assert isinstance(f_hat, torch.Tensor) and isinstance(onehot, torch.Tensor)
    if w.force_loss == "l1":
        l_f = (cw * (probs - onehot.to(probs.dtype)).abs().sum(-1)).mean(-1)
    elif w.force_loss == "ce":
        ce = F.cross_entropy(force_logits.transpose(1, 2), onehot.argmax(-1), reduction="none")
        l_f = (cw * ce).mean(-1)
    else:
        raise ValueError(f"force_loss must be 'l1' or 'ce', got {w.force_loss!r}")
    l_stab = stability_loss(
        points, normals, stability_forces(f_hat, contact_hat, contact, w), form="log"
    )
    return l_f, l_stab


def stability_forces(
    f_hat: torch.Tensor, contact_hat: torch.Tensor, contact: torch.Tensor, w: LossWeights
) -> torch.Tensor:
    """The per-point forces ``(B, N)`` newtons that the stability term judges (``w.stability_on``):
    ``f_hat * contact_hat`` (the paper), or ``f_hat`` where the labelled ``contact > 0.11``.

    Why the second: on 64 samples of data/v2 (1,024 points each) the labels' own forces, taken on
    their contact points, hold the object in 38 % of the samples (interval-bound loss 0); times the
    contact likelihood, in 3 %. The paper's form therefore asks the forces to grow beyond the labels
    (a stability weight of 0.1 or 0.5 pushed the per-point force error above the average
    predictor's), and its gradient also moves the contact maps."""
    if w.stability_on == "predicted-contact":
        return f_hat * contact_hat
    if w.stability_on == "label-contact":
        return f_hat * (contact > SPREAD_THRESHOLD).to(f_hat.dtype)
    raise ValueError(
        f"stability_on must be 'predicted-contact' or 'label-contact', got {w.stability_on!r}"
    )
