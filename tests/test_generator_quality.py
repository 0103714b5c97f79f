"""``benchmarks/generator_quality.py``: its measures on crafted maps, and one small run on the
committed seed data with tiny in-code checkpoints (full and no-force)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from generator_configs import TINY_GENERATOR

from forcegrasp.model.force_bins import ForceBins
from forcegrasp.model.generator import ForceAwareGenerator
from forcegrasp.model.generator.train import save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import generator_quality as gq  # noqa: E402

HELD_OUT = "014_lemon"  # one of the seed data's objects
DATA = {"train_samples": 1, "val_samples": 1, "train_objects": 1, "val_objects": [HELD_OUT]}


def test_sharpness_counts_parts_above_the_keypoint_threshold() -> None:
    contact = np.array([[0.9, 0.2, 0.12, 0.05, 0.3], [0.4, 0.4, 0.4, 0.1, 0.0]])
    part = np.array([[1, 2, 3, 4, 1], [5, 6, 7, 8, 9]])
    res = gq.sharpness(contact, part)
    assert [r["parts"] for r in res["rows"]] == [3, 3]  # 0.05 and 0.1 are not contact
    assert [r["max_contact"] for r in res["rows"]] == [0.9, 0.4]
    assert res["share_sharp"] == 0.5 and res["share_max_ge_0.5"] == 0.5
    assert res["share_parts_ge_3"] == 1.0


def test_force_errors_pool_per_point_and_sum_per_grasp() -> None:
    label = np.array([1.0, 0.0, 2.0, 5.0])
    mask = np.array([True, True, True, False])
    a = gq.force_errors(np.array([1.5, 0.5, 2.0, 0.0]), 1.0, label, mask)
    assert a["points"] == 3
    assert a["abs_err_sum_ours"] == pytest.approx(1.0) and a["abs_err_sum_avg"] == pytest.approx(
        2.0
    )
    assert a["total_err_ours_n"] == pytest.approx(1.0) and a["total_err_avg_n"] == pytest.approx(
        0.0
    )
    b = gq.force_errors(np.zeros(2), 1.0, np.array([3.0, 0.0]), np.array([True, False]))
    pooled = gq.pool_force_errors([a, b])
    assert pooled["points"] == 4
    assert pooled["per_point_mae_ours_n"] == pytest.approx((1.0 + 3.0) / 4)
    assert pooled["per_point_mae_avg_n"] == pytest.approx((2.0 + 2.0) / 4)
    assert pooled["summed_force_err_ours_n"] == pytest.approx((1.0 + 3.0) / 2)


def _args(ckpt: Path, out: Path) -> list[str]:
    return [
        str(ckpt), "--data", str(ROOT / "data" / "seed"), "--out", str(out),
        "--max-geometries", "2", "--per-geometry", "1", "--prior-samples", "2", "--relabel", "0",
        "--objects", "1", "--rotations", "2", "--timing-batch", "0",
    ]  # fmt: skip


@pytest.mark.slow
def test_a_small_run_on_the_seed_data(tmp_path) -> None:
    torch.manual_seed(0)
    ckpt = tmp_path / "g.pt"
    save_checkpoint(ckpt, ForceAwareGenerator(TINY_GENERATOR), ForceBins(), None, 0.3, data=DATA)
    assert gq.main([*_args(ckpt, tmp_path / "out"), "--posterior"]) == 0
    res = json.loads((tmp_path / "out" / "generator_quality.json").read_text())
    assert res["held_out_objects"] == [HELD_OUT] and res["held_out_from"] == "checkpoint"
    # the posterior pass: held-out records are the held-out object's, training ones the others'
    post = res["posterior"]
    assert post["held_out"]["records"] == 2 and post["held_out"]["objects"] == 1
    assert post["training"]["records"] == 2 and post["training"]["objects"] >= 1
    for p in post.values():
        assert p["label_max_contact_median"] > 0.5 and 0.0 <= p["max_contact_median"] <= 1.0
        assert p["contact_l1"] > 0.0
    assert res["geometries"] == 2 and res["records"] == 2
    assert res["sharpness"]["method_points"]["draws"] == 4  # 2 geometries x 2 draws
    given = res["force_error"]["given_label_contact"]
    assert given["grasps"] == 2 and given["points"] > 0
    # the average predictor's error is the mean |0.3 N - label| over the label's contact points
    rows = res["rows"]["given_label_contact"]
    assert {r["object"] for r in rows} == {HELD_OUT}
    assert given["per_point_mae_avg_n"] == pytest.approx(
        sum(r["abs_err_sum_avg"] for r in rows) / sum(r["points"] for r in rows)
    )
    assert res["ho3d_keypoints"]["samples"] == 2 and res["ho3d_keypoints"]["objects"] == 1
    assert 0.0 <= res["ho3d_keypoints"]["success_rate"] <= 1.0
    md = (tmp_path / "out" / "generator_quality.md").read_text()
    assert "Sharpness" in md and "label contact given" in md and "through the posterior" in md


@pytest.mark.slow
def test_a_no_force_checkpoint_gets_no_force_error(tmp_path) -> None:
    torch.manual_seed(0)
    ckpt = tmp_path / "nf.pt"
    cfg = dataclasses.replace(TINY_GENERATOR, force_branch=False)
    save_checkpoint(ckpt, ForceAwareGenerator(cfg), ForceBins(), None, 0.3, data=DATA)
    assert gq.main([*_args(ckpt, tmp_path / "out"), "--relabel", "1"]) == 0
    res = json.loads((tmp_path / "out" / "generator_quality.json").read_text())
    assert res["force_branch"] is False
    assert res["force_error"]["given_label_contact"] is None
    assert res["force_error"]["relabelled"] is None
    assert res["ho3d_keypoints"]["samples"] == 2
    assert "No force branch" in (tmp_path / "out" / "generator_quality.md").read_text()
