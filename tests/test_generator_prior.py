"""The object-conditioned prior of the cVAE stages (``GeneratorConfig.learned_prior``)."""

from __future__ import annotations

import torch

from forcegrasp.model.generator.cvae import StageCVAE, kl_per_dim
from forcegrasp.model.generator.network import ForceAwareGenerator, GeneratorConfig
from forcegrasp.model.generator.pointnet2 import PointNet2Config

_SMALL = dict(
    hidden=16, latent_dim=4, pointnet=PointNet2Config(sa1=(32, 0.2, 8), sa2=(8, 0.4, 8), out_dim=16)
)


def _cloud(b: int = 2, n: int = 64, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    nrm = torch.nn.functional.normalize(torch.randn(b, n, 3, generator=g), dim=-1)
    return 0.04 * nrm, nrm


def test_kl_to_a_gaussian_prior_matches_the_closed_form_and_the_standard_normal_case():
    g = torch.Generator().manual_seed(1)
    mu, lv, pmu, plv = (torch.randn(3, 5, generator=g) for _ in range(4))
    assert torch.allclose(
        kl_per_dim(mu, lv, torch.zeros(3, 5), torch.zeros(3, 5)), kl_per_dim(mu, lv)
    )
    assert torch.allclose(kl_per_dim(pmu, plv, pmu, plv), torch.zeros(3, 5), atol=1e-6)
    q = torch.distributions.Normal(mu, torch.exp(0.5 * lv))
    p = torch.distributions.Normal(pmu, torch.exp(0.5 * plv))
    assert torch.allclose(kl_per_dim(mu, lv, pmu, plv), torch.distributions.kl_divergence(q, p))


def test_learned_prior_starts_as_the_standard_normal_and_depends_on_the_condition_once_trained():
    torch.manual_seed(0)
    stage = StageCVAE(8, 1, 1, 1, latent_dim=4, hidden=16, learned_prior=True)
    feats, cond = torch.randn(2, 30, 8), torch.rand(2, 30, 1)
    mu, lv = stage.prior(feats, cond)
    assert torch.equal(mu, torch.zeros(2, 4)) and torch.equal(lv, torch.zeros(2, 4))
    assert stage.prior_head is not None
    with torch.no_grad():
        stage.prior_head.weight.normal_()
    mu, _ = stage.prior(feats, cond)
    assert not torch.allclose(mu[0], mu[1])  # two conditions, two priors
    plain = StageCVAE(8, 1, 1, 1, latent_dim=4, hidden=16)
    assert plain.prior_head is None and torch.equal(plain.prior(feats, cond)[0], torch.zeros(2, 4))


def test_default_network_draws_exactly_as_before_and_the_option_changes_kl_and_draws():
    pts, nrm = _cloud()
    torch.manual_seed(0)
    net = ForceAwareGenerator(GeneratorConfig(**_SMALL)).eval()
    with torch.no_grad():
        out = net.sample(pts, nrm, torch.Generator().manual_seed(3))
        # N(0, I) draws in the order contact, part, force (what the network did before the option)
        feats, _ = net.backbone(pts, nrm)
        g = torch.Generator().manual_seed(3)
        z1 = torch.randn(2, 4, generator=g)
        c = torch.sigmoid(net.contact_vae.decode(feats, None, z1)[..., 0])
    assert torch.equal(out.contact, c)

    torch.manual_seed(0)
    lp = ForceAwareGenerator(GeneratorConfig(**_SMALL, learned_prior=True)).eval()
    contact = torch.rand(2, 64)
    part = torch.randint(0, 16, (2, 64))
    force = torch.nn.functional.one_hot(torch.randint(0, 16, (2, 64)), 16).float()
    with torch.no_grad():
        for v in (lp.contact_vae, lp.part_vae, lp.force_vae):
            assert v is not None and v.prior_head is not None
            v.prior_head.bias[:4] = 2.0  # prior means moved to +2
        kl_lp = lp(pts, nrm, contact, part, force).kl_dims
        s1 = lp.sample(pts, nrm, torch.Generator().manual_seed(3))
        s2 = lp.sample(pts, nrm, torch.Generator().manual_seed(3))
    assert torch.equal(s1.contact, s2.contact)  # seeded
    assert s1.force_logits is not None
    assert kl_lp is not None and kl_lp.shape == (2, 12)
    # with the prior at +2 the KL is not the standard-normal one
    mu, lvar = lp.contact_vae.encode(lp.backbone(pts, nrm)[0], None, contact.unsqueeze(-1))
    assert not torch.allclose(kl_lp[:, :4], kl_per_dim(mu, lvar).detach())


def test_checkpoint_config_round_trip_keeps_the_option():
    from forcegrasp.model.generator.train import _model_from

    torch.manual_seed(0)
    net = ForceAwareGenerator(GeneratorConfig(**_SMALL, learned_prior=True))
    cfg = {k: v for k, v in net.config.__dict__.items() if k != "pointnet"}
    pn = net.config.pointnet
    ckpt = {
        "config": {**cfg, "pointnet": {"sa1": pn.sa1, "sa2": pn.sa2, "out_dim": pn.out_dim}},
        "state_dict": net.state_dict(),
    }
    back = _model_from(ckpt)
    assert back.config.learned_prior and back.contact_vae.prior_head is not None


def test_kl_weight_ramps_over_the_given_number_of_epochs():
    from forcegrasp.model.generator.losses import LossWeights, kl_weight

    first = LossWeights(kl_start=0.0, kl_end=0.01)
    assert kl_weight(0, 10, first) == 0.0
    assert kl_weight(5, 10, first) == 0.005 and kl_weight(10, 10, first) == 0.01
    long = LossWeights(kl_start=0.0, kl_end=0.01, kl_ramp_epochs=4.0)
    assert abs(kl_weight(20, 10, long) - 0.005) < 1e-12  # half of the 40 ramp steps
    assert kl_weight(40, 10, long) == 0.01 and kl_weight(400, 10, long) == 0.01
