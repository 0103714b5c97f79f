"""The contact encoder's pooling option (``cvae.StageCVAE(pool=...)``, ``GeneratorConfig.contact_pool``)."""

from __future__ import annotations

import pytest
import torch

from forcegrasp.model.generator.cvae import StageCVAE


def _pair() -> tuple[StageCVAE, StageCVAE]:
    torch.manual_seed(0)
    a = StageCVAE(8, 0, 1, 1, latent_dim=4, hidden=16)
    b = StageCVAE(8, 0, 1, 1, latent_dim=4, hidden=16, pool="max+weighted")
    b.load_state_dict(a.state_dict())
    return a, b


def test_weighted_pool_adds_the_contact_weighted_mean_of_the_point_features():
    a, b = _pair()
    feats = torch.randn(2, 50, 8)
    none = torch.zeros(2, 50, 1)
    assert torch.allclose(a.encode(feats, None, none)[0], b.encode(feats, None, none)[0])
    target = torch.zeros(2, 50, 1)
    target[:, 7] = 1.0  # all the contact on one point: the weighted mean is that point's feature
    h = b.enc_point(torch.cat([feats, target], -1))
    expect = b.enc_head(h.max(dim=1).values + h[:, 7]).chunk(2, dim=-1)[0]
    assert torch.allclose(b.encode(feats, None, target)[0], expect, atol=1e-6)
    assert not torch.allclose(a.encode(feats, None, target)[0], expect, atol=1e-3)


def test_network_takes_the_option_and_refuses_an_unknown_pool():
    from forcegrasp.model.generator.network import ForceAwareGenerator, GeneratorConfig

    net = ForceAwareGenerator(GeneratorConfig(contact_pool="max+weighted", hidden=16))
    assert net.contact_vae.pool == "max+weighted" and net.part_vae.pool == "max"
    with pytest.raises(ValueError, match="unknown pool"):
        StageCVAE(8, 0, 1, 1, pool="mean")
