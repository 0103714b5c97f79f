"""Overfit check of the generator recipe: can it fit a handful of training samples?

Run: ``python benchmarks/generator_overfit.py --data data/v2 --n 16 --steps 300 [--per-object]``
(one thread). Picks ``--n`` samples of the data (seeded; weight 1 and a label with contact above
0.8), trains a fresh network of ``--config`` on them alone with that recipe's settings (batch,
lr, loss weights; ``--weights`` overrides loss weights as JSON, e.g. ``'{"stability": 2.0}'``), and
every 50 steps prints, on the whole set, the contact L1 ((1 + 5 c) |c_hat - c|, as the loss), the
median of the per-sample maximum contact and the correlation with the label for the posterior
reconstruction (the encoder sees the target) and for one prior draw, the part accuracy on label
contact (> 0.11), and the KL of each stage. ``--per-object`` takes ``--n / 4`` objects with their
four grasps each, so that only the latent can tell the grasps apart; it also prints the contact L1
of the per-object mean map (the best a model that ignores the latent does, roughly).

Diagnostics (not recipes): ``--detach-force-features`` (the force stage reads the object features
without sending gradient to PointNet++), ``--input-scale`` (points multiplied before PointNet++),
``--logvar-init`` (initial log-variance of every encoder), ``--grad-clip`` (total gradient norm),
``--contact-target-scale`` (the contact map multiplied where the contact encoder reads it),
``--contact-pool max+weighted`` (the contact encoder adds the contact-weighted mean of its point
features to its max-pool), ``--point-xyz-scale`` (the absolute coordinates, times this, beside the
per-point features).
Issue 11's findings: ``benchmarks/results/generator_recipe_s3/report.md``.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import torch


def pick(samples: Sequence[Any], n: int, per_object: bool, seed: int) -> list[Any]:
    """``n`` samples with weight 1 and label contact above 0.8, or ``n / 4`` object-rotations
    whose four grasps all qualify (``per_object``)."""
    rng = np.random.default_rng(seed)
    ok = [s for s in samples if s.weight > 0.5 and s.contact.max() > 0.8]
    if not per_object:
        if len(ok) < n:
            raise SystemExit(f"only {len(ok)} samples qualify (weight 1, contact > 0.8); --n {n}")
        return [ok[i] for i in rng.choice(len(ok), n, replace=False)]
    by: dict[str, list[Any]] = collections.defaultdict(list)
    for s in samples:
        by[s.geometry_key].append(s)
    keys = [
        k for k, v in by.items() if sum(s.weight > 0.5 and s.contact.max() > 0.8 for s in v) == 4
    ]
    if len(keys) < n // 4:
        raise SystemExit(
            f"only {len(keys)} object-rotations have four qualifying grasps; --n {n} needs "
            f"{n // 4}: give more shards to --data"
        )
    chosen = [keys[i] for i in rng.choice(len(keys), n // 4, replace=False)]
    return [s for k in chosen for s in by[k]]


def nearest_stats(draws: torch.Tensor, labels: torch.Tensor) -> str:
    """Prior draws judged as samples of a distribution, per object (groups of 4 consecutive
    samples): ``nearest`` is the mean over draws of the L1 to the nearest of the object's 4 labels
    (is a draw like some real grasp?), ``cover`` the mean over labels of the L1 to the nearest of the
    object's draws (is every grasp drawn?). ``mean-map`` gives both for the per-object mean map,
    the answer of a model that ignores its latent. ``draws (D, n, N)``, ``labels (n, N)``."""
    from forcegrasp.model.generator.losses import contact_l1

    near, cover, m_near = [], [], []
    for j in range(0, labels.shape[0], 4):
        lab = labels[j : j + 4]
        dr = draws[:, j : j + 4].reshape(-1, labels.shape[1])
        d = contact_l1(dr[:, None, :], lab[None, :, :])  # (draws, labels)
        near.append(float(d.min(1).values.mean()))
        cover.append(float(d.min(0).values.mean()))
        m_near.append(float(contact_l1(lab.mean(0)[None], lab).min()))
    return (
        f"prior nearest {np.mean(near):.4f} cover {np.mean(cover):.4f} "
        f"(mean-map nearest {np.mean(m_near):.4f}; {draws.shape[0]} draws per sample)"
    )


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", nargs="+", default=["data/v2"])
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--per-object", action="store_true")
    ap.add_argument("--weights", default="{}", help="LossWeights overrides, JSON")
    ap.add_argument("--lr", type=float, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--detach-force-features", action="store_true")
    ap.add_argument("--input-scale", type=float, default=1.0)
    ap.add_argument("--logvar-init", type=float, default=None)
    ap.add_argument("--grad-clip", type=float, default=0.0)
    ap.add_argument("--contact-target-scale", type=float, default=1.0)
    ap.add_argument("--contact-pool", choices=("max", "max+weighted"), default="max")
    ap.add_argument("--learned-prior", action="store_true", help="GeneratorConfig.learned_prior")
    ap.add_argument(
        "--point-xyz-scale", type=float, default=None, help="GeneratorConfig.point_xyz_scale"
    )
    ap.add_argument(
        "--contact-decoder", choices=("cvae", "anchors"), default=None,
        help="GeneratorConfig.contact_decoder (default: the config's)",
    )  # fmt: skip
    ap.add_argument(
        "--prior-draws", type=int, default=4, help="prior draws per sample (per-object)"
    )
    ap.add_argument(
        "--kl-ramp-steps",
        type=int,
        default=0,
        help="ramp the KL weight over this many steps (0: the recipe's first epoch)",
    )
    a = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from forcegrasp.model.data.reader import load_training_samples
    from forcegrasp.model.force_bins import ForceBins
    from forcegrasp.model.generator.losses import contact_l1, kl_weight
    from forcegrasp.model.generator.network import ForceAwareGenerator
    from forcegrasp.model.generator.train import (
        CONFIGS,
        GroupingCache,
        _batch_loss,
        _keys,
        stack_samples,
    )

    tc, nc = CONFIGS[a.config]
    tc = dataclasses.replace(
        tc, weights=dataclasses.replace(tc.weights, **json.loads(a.weights)), lr=a.lr or tc.lr
    )
    samples = load_training_samples(a.data)
    sel = pick(samples, a.n, a.per_object, a.seed)
    torch.manual_seed(a.seed)
    bins = ForceBins.fit(
        np.concatenate([s.force for s in samples]), np.concatenate([s.contact for s in samples])
    )
    if a.point_xyz_scale is not None:
        nc = dataclasses.replace(nc, point_xyz_scale=a.point_xyz_scale)
    if a.contact_decoder is not None:
        nc = dataclasses.replace(nc, contact_decoder=a.contact_decoder)
    model = ForceAwareGenerator(
        dataclasses.replace(nc, contact_pool=a.contact_pool, learned_prior=a.learned_prior)
    )
    if a.logvar_init is not None:
        for v in (model.contact_vae, model.part_vae, model.force_vae):
            if v is not None:
                with torch.no_grad():
                    v.enc_head.bias[v.latent_dim :] = a.logvar_init
    if a.detach_force_features and model.force_vae is not None:
        fv = model.force_vae
        enc, dec = fv.encode, fv.decode
        fv.encode = lambda f, c, t: enc(f.detach(), c, t)  # type: ignore[method-assign]
        fv.decode = lambda f, c, z: dec(f.detach(), c, z)  # type: ignore[method-assign]
    if a.contact_target_scale != 1.0:
        cv, cenc = model.contact_vae, model.contact_vae.encode
        s_t = a.contact_target_scale
        cv.encode = lambda f, c, t: cenc(f, c, t * s_t)  # type: ignore[method-assign]
    if a.input_scale != 1.0:
        bb, fwd, grp = model.backbone, model.backbone.forward, model.backbone.grouping
        bb.forward = lambda p, nrm, g=None: fwd(p * a.input_scale, nrm, g)  # type: ignore[method-assign]
        bb.grouping = lambda p: grp(p * a.input_scale)  # type: ignore[method-assign]
    data = stack_samples(sel, bins, tc.n_points)
    cache = GroupingCache(model, data["points"], _keys(sel))
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr)
    n = len(sel)
    spe = int(np.ceil(n / tc.batch_size))
    print(f"{n} samples of {len({s.geometry_key for s in sel})} object-rotations, {a.config}, "
          f"weights {dataclasses.asdict(tc.weights)}, lr {tc.lr}")  # fmt: skip
    c_all = data["contact"]
    if a.per_object:
        errs = []
        for j in range(0, n, 4):
            m = c_all[j : j + 4].mean(0)
            errs += contact_l1(m[None], c_all[j : j + 4]).tolist()
        print(f"per-object mean map: contact L1 {np.mean(errs):.4f}")

    def report(step: int) -> None:
        model.eval()
        with torch.no_grad():
            b = data
            out = model(b["points"], b["normals"], b["contact"], b["part"], b["force_onehot"],
                        cache.take(torch.arange(n)))  # fmt: skip
            prior = model.sample(b["points"], b["normals"], torch.Generator().manual_seed(1))
            c = b["contact"]

            def stats(ch: torch.Tensor) -> str:
                l1 = float(contact_l1(ch, c).mean())
                mx = float(ch.max(1).values.median())
                r = float(np.corrcoef(ch.numpy().ravel(), c.numpy().ravel())[0, 1])
                return f"L1 {l1:.4f} max {mx:.3f} corr {r:.3f}"

            acc = float((out.part_logits.argmax(-1) == b["part"]).float()[c > 0.11].mean())
            near = ""
            if a.per_object:
                draws = [prior.contact] + [
                    model.sample(
                        b["points"], b["normals"], torch.Generator().manual_seed(s)
                    ).contact
                    for s in range(2, 1 + a.prior_draws)
                ]
                near = " | " + nearest_stats(torch.stack(draws), c)
            assert out.kl_dims is not None
            kl = out.kl_dims.reshape(n, -1, nc.latent_dim).sum(-1).mean(0).tolist()
            print(f"step {step}: posterior {stats(out.contact)} | prior {stats(prior.contact)} | "
                  f"part acc {acc:.3f} | KL per stage {[round(k, 2) for k in kl]}{near}", flush=True)  # fmt: skip
        model.train()

    order_rng = np.random.default_rng(a.seed)
    t0 = time.perf_counter()
    order = np.arange(n)  # drawn again at step 0
    for step in range(a.steps):
        if step % spe == 0:
            order = order_rng.permutation(n)
        i0 = (step % spe) * tc.batch_size
        idx = torch.as_tensor(order[i0 : i0 + tc.batch_size])
        b = {k: v[idx] for k, v in data.items()}
        kl_w = kl_weight(step, a.kl_ramp_steps or spe, tc.weights)
        loss, _ = _batch_loss(model, bins, b, cache.take(idx), kl_w, tc.weights)
        opt.zero_grad()
        loss.backward()
        if a.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), a.grad_clip)
        opt.step()
        if step % 50 == 0 or step == a.steps - 1:
            report(step)
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
