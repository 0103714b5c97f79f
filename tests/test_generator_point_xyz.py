"""``GeneratorConfig.point_xyz_scale``: absolute coordinates beside PointNet++'s per-point features."""

from __future__ import annotations

from pathlib import Path

import torch

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator.network import ForceAwareGenerator, GeneratorConfig
from forcegrasp.model.generator.pointnet2 import PointNet2Config
from forcegrasp.model.generator.train import load_checkpoint, save_checkpoint

SMALL = PointNet2Config(sa1=(32, 0.2, 8), sa2=(8, 0.4, 8), out_dim=16)


def _cloud(seed: int, n: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    nrm = torch.nn.functional.normalize(torch.randn(2, n, 3, generator=g), dim=-1)
    return 0.05 * nrm, nrm  # points on a 5 cm sphere, their normals


def test_off_by_default_and_the_paper_network_is_unchanged() -> None:
    torch.manual_seed(0)
    plain = ForceAwareGenerator(GeneratorConfig(pointnet=SMALL))
    torch.manual_seed(0)
    off = ForceAwareGenerator(GeneratorConfig(pointnet=SMALL, point_xyz_scale=0.0))
    assert plain.config.feat_dim == 16
    pts, nrm = _cloud(1)
    assert torch.equal(plain.point_features(pts, nrm), off.point_features(pts, nrm))
    shapes = {k: v.shape for k, v in plain.state_dict().items()}
    assert shapes == {k: v.shape for k, v in off.state_dict().items()}


def test_features_end_with_the_scaled_coordinates() -> None:
    torch.manual_seed(0)
    m = ForceAwareGenerator(GeneratorConfig(pointnet=SMALL, point_xyz_scale=10.0))
    assert m.config.feat_dim == 19
    pts, nrm = _cloud(2)
    f = m.point_features(pts, nrm)
    assert f.shape == (2, 64, 19)
    assert torch.allclose(f[..., 16:], 10.0 * pts)
    # the cVAEs read them: moving the points with the same local shape changes the decoded map
    z = torch.zeros(2, 16)
    a = m.contact_vae.decode(m.point_features(pts, nrm), None, z)
    b = m.contact_vae.decode(m.point_features(pts + 0.01, nrm), None, z)
    assert not torch.allclose(a, b)
    out = m.sample(pts, nrm, torch.Generator().manual_seed(0))
    assert out.contact.shape == (2, 64) and out.force_logits is not None


def test_checkpoint_keeps_the_setting(tmp_path: Path) -> None:
    torch.manual_seed(0)
    m = ForceAwareGenerator(GeneratorConfig(pointnet=SMALL, point_xyz_scale=10.0))
    path = tmp_path / "g.pt"
    save_checkpoint(path, m, ForceBins())
    back, _ = load_checkpoint(path)
    assert back.config.point_xyz_scale == 10.0
    pts, nrm = _cloud(3)
    g = torch.Generator
    a = m.eval().sample(pts, nrm, g().manual_seed(4)).contact
    assert torch.allclose(a, back.sample(pts, nrm, g().manual_seed(4)).contact)
