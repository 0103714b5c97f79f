"""The anchor decoder (``GeneratorConfig(contact_decoder="anchors")``, ``generator.anchors``)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.anchors import anchor_targets
from forcegrasp.model.generator.losses import LossWeights, anchor_loss, contact_l1, generator_loss
from forcegrasp.model.generator.network import ForceAwareGenerator, GeneratorConfig
from forcegrasp.model.generator.pointnet2 import PointNet2Config
from forcegrasp.model.generator.train import load_checkpoint, save_checkpoint

SMALL = PointNet2Config(sa1=(32, 0.2, 8), sa2=(8, 0.4, 8), out_dim=16)
ANCHORS = GeneratorConfig(pointnet=SMALL, hidden=32, contact_decoder="anchors")


def _sphere(seed: int, b: int = 2, n: int = 128) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    nrm = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=g), dim=-1)
    return 0.05 * nrm, nrm  # points on a 5 cm sphere, their normals


def _blob_labels(
    pts: torch.Tensor, centres: list[tuple[int, int]]
) -> tuple[torch.Tensor, torch.Tensor]:
    """One blob per row: contact ``min(1, 5 mm / distance)`` to point ``i`` of row ``b``, and every
    point of the row labelled part ``h``, for ``centres[b] = (i, h)``."""
    b, n, _ = pts.shape
    contact = torch.zeros(b, n)
    part = torch.zeros(b, n, dtype=torch.long)
    for row, (i, h) in enumerate(centres):
        d = (pts[row] - pts[row, i]).norm(dim=-1)
        contact[row] = (0.005 / d.clamp(min=1e-9)).clamp(max=1.0)
        part[row] = h
    return contact, part


def test_targets_are_the_contact_centroids_of_the_parts_in_contact() -> None:
    pts = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.0, 0.02, 0], [0.05, 0, 0]]])
    contact = torch.tensor([[1.0, 1.0, 0.3, 1.0]])
    part = torch.tensor([[2, 2, 5, 7]])
    present, centroids = anchor_targets(pts, contact, part, 16)
    assert present[0].nonzero().flatten().tolist() == [2, 7]  # part 5 only reaches 0.3
    assert torch.allclose(centroids[0, 2], torch.tensor([0.005, 0.0, 0.0]))
    assert torch.allclose(centroids[0, 7], torch.tensor([0.05, 0.0, 0.0]))
    assert torch.count_nonzero(centroids[0, 5]) == 0


def test_shapes_ranges_and_anchors_among_the_points() -> None:
    torch.manual_seed(0)
    m = ForceAwareGenerator(ANCHORS)
    assert m.anchor_vae is not None and not hasattr(m, "contact_vae")
    pts, nrm = _sphere(1)
    contact, part = _blob_labels(pts, [(0, 3), (5, 9)])
    out = m(pts, nrm, contact, part, torch.zeros(2, 128, 16))
    assert out.contact.shape == (2, 128) and out.part_logits.shape == (2, 128, 16)
    # one latent for the anchor stage, one for the forces
    assert out.kl_dims is not None and out.kl_dims.shape == (2, 32)
    assert out.anchors is not None and out.anchors.shape == (2, 16, 3)
    c = out.contact.detach()
    assert float(c.min()) >= 0.0 and float(c.max()) <= 1.0
    # the snapped anchors are convex combinations of the points: inside the sphere's bounding box
    with torch.no_grad():
        dec = m.anchor_vae.decode(m.point_features(pts, nrm), pts, torch.randn(2, 16))
    assert float(dec.anchors.abs().max()) <= 0.05 + 1e-6
    assert dec.raw_anchors.shape == (2, 16, 3) and float(dec.radius_m.min()) >= 0.002
    draws = m.sample_one_object(pts[0], nrm[0], 3, torch.Generator().manual_seed(0))
    assert draws.contact.shape == (3, 128) and draws.anchors is not None
    again = m.sample_one_object(pts[0], nrm[0], 3, torch.Generator().manual_seed(0))
    assert torch.equal(draws.contact, again.contact)


def test_the_loss_has_the_anchor_term_and_it_vanishes_at_the_targets() -> None:
    torch.manual_seed(0)
    m = ForceAwareGenerator(ANCHORS)
    pts, nrm = _sphere(2)
    contact, part = _blob_labels(pts, [(0, 3), (5, 9)])
    force = contact * 2.0
    bins = ForceBins()
    onehot = bins.encode(force)
    assert isinstance(onehot, torch.Tensor)
    out = m(pts, nrm, contact, part, onehot.float())
    loss, terms = generator_loss(
        out, bins, pts, nrm, contact, part, force, torch.ones(2), 0.0, LossWeights(anchor=1.0)
    )
    assert "anchor" in terms and terms["anchor"] > 0 and torch.isfinite(loss)
    present, centroids = anchor_targets(pts, contact, part, 16)
    out.anchors = centroids.clone()
    out.anchor_presence = (present * 2 - 1) * 30.0
    assert float(anchor_loss(out, pts, contact, part).max()) < 1e-6
    with pytest.raises(ValueError, match="anchor decoder"):
        out.anchors = None
        anchor_loss(out, pts, contact, part)


def test_a_few_hundred_steps_fit_two_grasps_sharply() -> None:
    """Two grasps of one object, told apart only by the latent: the posterior reconstructs each
    one's blob (its maximum near 1, the L1 well under the mean map's), and its part."""
    torch.manual_seed(0)
    m = ForceAwareGenerator(ANCHORS)
    p1, n1 = _sphere(3, b=1)
    pts, nrm = p1.expand(2, -1, -1).contiguous(), n1.expand(2, -1, -1).contiguous()
    contact, part = _blob_labels(pts, [(0, 3), (int((pts[0] @ pts[0, 0]).argmin()), 9)])
    force = torch.zeros(2, 128)
    bins = ForceBins()
    onehot = bins.encode(force)
    assert isinstance(onehot, torch.Tensor)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    w = LossWeights(stability=0.0, force_loss="ce", kl_end=1e-4)
    for _ in range(300):
        out = m(pts, nrm, contact, part, onehot.float())
        loss, _ = generator_loss(out, bins, pts, nrm, contact, part, force, torch.ones(2), 1e-4, w)
        opt.zero_grad()
        loss.backward()
        opt.step()
    m.eval()
    with torch.no_grad():
        torch.manual_seed(1)
        out = m(pts, nrm, contact, part, onehot.float())
    mean_map = contact.mean(0, keepdim=True).expand(2, -1)
    assert float(contact_l1(out.contact, contact).mean()) < 0.5 * float(
        contact_l1(mean_map, contact).mean()
    )
    for row, i in enumerate([0, int((pts[0] @ pts[0, 0]).argmin())]):
        assert float(out.contact[row, i]) > 0.6  # the mean map has about 0.5 there
        assert int(out.part_logits[row, i].argmax()) == (3, 9)[row]


def test_checkpoint_keeps_the_decoder(tmp_path: Path) -> None:
    torch.manual_seed(0)
    m = ForceAwareGenerator(ANCHORS)
    path = tmp_path / "g.pt"
    save_checkpoint(path, m, ForceBins())
    back, _ = load_checkpoint(path)
    assert back.config.contact_decoder == "anchors" and back.anchor_vae is not None
    pts, nrm = _sphere(4)
    a = m.sample(pts, nrm, torch.Generator().manual_seed(0))
    b = back.sample(pts, nrm, torch.Generator().manual_seed(0))
    assert torch.equal(a.contact, b.contact)


def test_unknown_decoder_and_learned_prior_are_refused() -> None:
    with pytest.raises(ValueError, match="contact_decoder"):
        GeneratorConfig(contact_decoder="grid")
    with pytest.raises(ValueError, match="learned prior"):
        ForceAwareGenerator(
            GeneratorConfig(pointnet=SMALL, contact_decoder="anchors", learned_prior=True)
        )
