"""Data format v2: records rebuild to the maps they were built with, rotations cover the sphere,
builds refuse benchmark and blind-test objects, resume, pack and run in parallel."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from forcegrasp.model.data.catalog import default_object_names
from forcegrasp.model.data.engine import run_units
from forcegrasp.model.data.folder import DatasetFolder
from forcegrasp.model.data.reader import load_training_samples, split_by_object
from forcegrasp.model.data.rebuild import clear_caches, rebuild_sample, record_object
from forcegrasp.model.data.records import GraspRecord, load_shard, maps_hash, save_shard
from forcegrasp.model.data.rotations import gravity_direction, gravity_directions
from forcegrasp.model.data.samples import LabelledSample, save_samples
from forcegrasp.model.data.units import UnitSpec, build_unit, plan_units
from forcegrasp.model.objects import BENCHMARK_OBJECTS, TRAINING_OBJECTS

REPO = Path(__file__).resolve().parents[1]
# Small settings so that a unit builds in about a second: the code path of a real build.
FAST = {
    "synth": {"steps": 10, "candidates_per_grasp": 1},
    "search": {"mode": "fixed", "n_steps": 50},
}


def fast_units(objects: list[str], rotations: int, grasps: int = 2) -> list[UnitSpec]:
    return plan_units(objects, rotations, grasps, **FAST)  # type: ignore[arg-type]


def synthetic_record(rng: np.random.Generator, j: int, i: int = 0) -> GraspRecord:
    return GraspRecord(
        unit=f"shape:{i}~0/r0.{i}/s0", index=0, object=f"shape:{i}", object_seed=0, rotation=i,
        gravity=gravity_direction(f"shape:{i}", i), points_seed=0, n_points=2048,
        hand_model="anny-open-right", hand=rng.normal(size=61) * 0.3, grasp_type="power_wrap",
        synth_seed=int(rng.integers(1 << 30)), contact_points=rng.uniform(-0.1, 0.1, (j, 3)),
        contact_push=rng.normal(size=(j, 3)), contact_force=rng.exponential(2.0, j),
        contact_friction=rng.normal(size=(j, 2)), contact_part=rng.integers(0, 16, j),
        dampratio=float(rng.uniform(0.05, 20)), label_step=int(rng.integers(0, 1000)),
        displacement_35_m=1e-4, displacement_1s_m=float(rng.uniform(0, 0.01)),
        max_displacement_m=0.01, stable=True, maps_hash="0123456789abcdef",
    )  # fmt: skip


# ----------------------------------------------------------------------------------- rotations


def test_gravity_directions_are_seeded_and_uniform_over_the_sphere() -> None:
    a = gravity_directions("shape:7", 16, seed=3)
    assert np.array_equal(a, gravity_directions("shape:7", 16, seed=3))
    assert not np.allclose(a, gravity_directions("shape:7", 16, seed=4))
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0)
    # Adding rotations later leaves the first ones as they were.
    assert np.array_equal(gravity_directions("shape:7", 4, seed=3, first=12), a[12:])
    # Uniform on the sphere: mean near 0 and z uniform on [-1, 1] (Archimedes); KS distance.
    g = np.concatenate([gravity_directions(f"shape:{k}", 16) for k in range(200)])
    assert np.linalg.norm(g.mean(axis=0)) < 0.05
    z = np.sort(g[:, 2])
    ks = np.abs(np.arange(1, len(z) + 1) / len(z) - (z + 1) / 2).max()
    assert ks < 0.03, ks


def test_every_object_gets_16_distinct_rotations_and_forbidden_objects_are_refused() -> None:
    names = default_object_names(240)
    assert len(names) == 240 + len(TRAINING_OBJECTS) and not set(names) & set(BENCHMARK_OBJECTS)
    units = plan_units(names, 16, 4)
    assert len(units) == 16 * len(names) and len({u.id for u in units}) == len(units)
    by_object: dict[str, list[np.ndarray]] = {}
    for u in units:
        by_object.setdefault(u.object, []).append(u.gravity)
    assert all(len(v) == 16 for v in by_object.values())
    for v in by_object.values():  # 16 different directions (random draws: some are close)
        dots = np.stack(v) @ np.stack(v).T
        assert (dots - 2 * np.eye(16)).max() < 1 - 1e-9
    for name in (*BENCHMARK_OBJECTS, "048_hammer", "077_rubiks_cube"):
        with pytest.raises(ValueError, match="benchmark object|not a training object"):
            plan_units([name], 1)
        with pytest.raises(ValueError):
            UnitSpec(name, 0)
        with pytest.raises(ValueError):
            UnitSpec.from_dict({"object": name, "rotation": 0})
    with pytest.raises(ValueError, match="unknown synth"):
        UnitSpec("shape:1", 0, synth={"no_such_field": 1})


def test_dataset_command_refuses_a_benchmark_object(tmp_path: Path) -> None:
    from forcegrasp.cli import main

    assert main(["dataset", "--out", str(tmp_path), "--objects", "025_mug"]) == 1
    assert not list(tmp_path.glob("*.npz"))


# ------------------------------------------------------------------------------------- records


def test_shard_round_trip_is_exact_and_about_a_kilobyte_per_record(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    # 28 contacts: the median count of the current labels (25-31 on the first measured grasps)
    recs = [synthetic_record(rng, 28, i) for i in range(256)]
    size = save_shard(tmp_path / "s.npz", recs, {"note": "test"})
    back = load_shard(tmp_path / "s.npz")
    assert [r.to_dict() for r in back] == [r.to_dict() for r in recs]
    assert [GraspRecord.from_dict(json.loads(json.dumps(r.to_dict()))).to_dict() for r in recs] == [
        r.to_dict() for r in recs
    ]
    # random (incompressible) floats: an upper bound of what real records take
    assert size / len(recs) < 1100, size / len(recs)


def test_maps_hash_sees_a_changed_map_and_ignores_float_noise() -> None:
    rng = np.random.default_rng(1)
    c, p, f = rng.uniform(0, 1, 100), rng.integers(0, 16, 100), rng.exponential(1.0, 100)
    h = maps_hash(c, p, f)
    assert maps_hash(c + 1e-9, p, f) == h
    assert maps_hash(c, p, f * (1 + 1e-9)) == h
    f2 = f.copy()
    f2[3] += 0.01
    p2 = p.copy()
    p2[5] = (p2[5] + 1) % 16
    assert maps_hash(c, p, f2) != h and maps_hash(c, p2, f) != h


# --------------------------------------------------------------------------- build and rebuild


def test_built_records_rebuild_to_their_maps_in_a_fresh_process_state(tmp_path: Path) -> None:
    recs = [r for u in fast_units(["shape:2", "014_lemon"], 1, grasps=2) for r in build_unit(u)]
    assert len(recs) == 4
    for r in recs:
        assert r.hand.shape == (61,) and r.hand_model and r.grasp_type
        assert np.isfinite(r.displacement_35_m) and np.isfinite(r.displacement_1s_m)
        assert r.displacement_35_m <= r.max_displacement_m + 1e-7
        assert r.displacement_1s_m <= r.max_displacement_m + 1e-7
        assert len(r.contact_force) == len(r.contact_points) and (r.contact_force >= 0).all()
    first = rebuild_sample(recs[0])
    save_shard(tmp_path / "s.npz", recs, {})
    clear_caches()
    back = load_shard(tmp_path / "s.npz")
    samples = [rebuild_sample(r, verify=True) for r in back]
    # same seed, same points; and the rotation is the record's: gravity turned to -z
    assert np.array_equal(samples[0].points, first.points)
    obj = record_object(back[0])
    assert np.allclose(obj.to_input[:3, :3] @ [0, 0, -1], back[0].gravity, atol=1e-9)
    assert samples[0].geometry_key == samples[1].geometry_key != samples[2].geometry_key
    # the maps are physical: force only where the contact map says contact
    for s in samples:
        assert s.points.shape == (2048, 3) and np.all(s.contact[s.force > 0] > 0.11)
    # a tampered record no longer matches its hash
    bad = back[0]
    bad.contact_force = bad.contact_force * 2 + 1
    if len(bad.contact_force):
        with pytest.raises(ValueError, match="hash"):
            rebuild_sample(bad, verify=True)


def test_committed_data_rebuilds_10_records_with_their_build_time_hashes() -> None:
    files = sorted((REPO / "data").rglob("shard-*.npz"))
    if not files:
        pytest.skip("no v2 shards committed under data/ yet")
    records = [r for f in files for r in load_shard(f)]
    step = max(1, len(records) // 10)
    picked = records[::step][:10]
    assert len(picked) == min(10, len(records))
    clear_caches()
    for r in picked:
        rebuild_sample(r, verify=True)


_HASHES_SCRIPT = """
import sys
from forcegrasp.model.data.records import load_shard, maps_hash
from forcegrasp.model.data.rebuild import record_maps
for r in load_shard(sys.argv[1])[:6]:
    print(maps_hash(*record_maps(r)))
"""


def test_map_hashes_do_not_depend_on_the_matrix_kernels_or_the_layer_dtype(
    tmp_path: Path,
) -> None:
    """The rebuild poses the hand in float64, so its hash is the same whichever kernels MKL picks
    (``MKL_CBWR=COMPATIBLE`` forces another code path; in float32 it changed 3 of 20 hashes) and
    whatever dtype of layer the caller passes."""
    import os
    import subprocess
    import sys

    import torch

    from forcegrasp.model.data.rebuild import record_maps
    from forcegrasp.model.hand import HandLayer  # type: ignore[attr-defined]

    shard = sorted((REPO / "data" / "v2").glob("shard-*.npz"))[0]
    records = load_shard(shard)[:6]
    here = [maps_hash(*record_maps(r)) for r in records]
    assert here == [r.maps_hash for r in records]
    f32 = HandLayer.default(dtype=torch.float32)
    assert [maps_hash(*record_maps(r, layer=f32)) for r in records] == here
    env = {**os.environ, "MKL_CBWR": "COMPATIBLE", "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _HASHES_SCRIPT, str(shard)], env=env, capture_output=True,
        text=True, check=True, cwd=REPO,
    )  # fmt: skip
    assert out.stdout.split() == here


def test_rehash_moves_a_float32_hashed_shard_to_the_rule_once(tmp_path: Path) -> None:
    from forcegrasp.model.data.rebuild import rehash_shard
    from forcegrasp.model.data.records import MAPS_HASH_RULE, read_meta

    src = load_shard(sorted((REPO / "data" / "v2").glob("shard-*.npz"))[0])[:3]
    good = [r.maps_hash for r in src]
    for r in src:
        r.maps_hash = "0" * 16  # as if hashed by another rule
    save_shard(tmp_path / "s.npz", src, {"note": "kept"})
    assert rehash_shard(tmp_path / "s.npz", "now") == (3, 3)
    meta = read_meta(tmp_path / "s.npz")
    assert meta["maps_hash_rule"] == MAPS_HASH_RULE and meta["note"] == "kept"
    assert meta["maps_hash_rehashed"]["when"] == "now"
    back = load_shard(tmp_path / "s.npz")
    assert [r.maps_hash for r in back] == good
    assert [r.unit for r in back] == [r.unit for r in src]
    assert rehash_shard(tmp_path / "s.npz") == (3, 0)  # already on the rule: left alone


# ------------------------------------------------------------------------------- build engine


def test_build_resumes_packs_and_loses_nothing(tmp_path: Path) -> None:
    folder = DatasetFolder(tmp_path / "d")
    units = fast_units(["shape:4", "shape:5"], 2)
    rep = run_units(units[:3], folder, pack_every=1, log=None)
    assert (rep.built, rep.failed, rep.records) == (3, 0, 6)
    assert len(folder.shards()) == 3 and not folder.staging_path.exists()
    # a kill in the middle of a staged write leaves a partial line: cut off, unit built again
    with open(folder.staging_path, "w") as fh:
        fh.write('{"id": "shape:5~0/r0.1/s0", "ok": tr')
    rep = run_units(units, folder, pack_every=100, log=None)
    assert (rep.skipped, rep.built) == (3, 1)
    summary = folder.summary()
    assert summary["records"] == 8 and summary["units"] == 4 and summary["object_rotations"] == 4
    assert run_units(units, folder, log=None).built == 0
    # the timing log: one line per unit run, its CPU split into parts that add up
    lines = [json.loads(x) for x in (folder.path / "units.jsonl").read_text().splitlines()]
    assert len(lines) == 4 and all(x["ok"] and x["samples"] == 2 for x in lines)
    for x in lines:
        parts = sum(x["timings"].values())
        assert 0 < parts <= x["cpu_s"] + 0.05, x
    assert {r.unit for r in folder.records()} == {u.id for u in units}


def test_parallel_build_gives_the_same_records_as_a_serial_one(tmp_path: Path) -> None:
    units = fast_units(["shape:6"], 2)
    a, b = DatasetFolder(tmp_path / "a"), DatasetFolder(tmp_path / "b")
    run_units(units, a, workers=1, log=None)
    rep = run_units(units, b, workers=2, log=None)
    assert rep.built == 2 and rep.cpu_s > 0
    key = lambda r: r.key  # noqa: E731
    ra, rb = sorted(a.records(), key=key), sorted(b.records(), key=key)
    assert [r.maps_hash for r in ra] == [r.maps_hash for r in rb]
    assert np.array_equal(np.stack([r.hand for r in ra]), np.stack([r.hand for r in rb]))


def test_a_failing_unit_is_reported_and_retried_next_run(tmp_path: Path) -> None:
    folder = DatasetFolder(tmp_path / "d")
    bad = plan_units(["shape:1"], 1, 1, search={"mode": "fixed", "n_steps": 1})  # n_steps < 3
    rep = run_units(bad, folder, log=None)
    assert rep.failed == 1 and "n_steps" in next(iter(rep.errors.values()))
    assert bad[0].id in folder.failed_units() and folder.done_units() == set()


# ------------------------------------------------------------------------------------- reader


def test_reader_takes_v1_and_v2_shards_and_splits_by_object(tmp_path: Path) -> None:
    folder = DatasetFolder(tmp_path)
    run_units(fast_units(["shape:8", "shape:9", "014_lemon"], 1, grasps=1), folder, log=None)
    n = 64
    v1 = LabelledSample(
        np.zeros((n, 3), np.float32), np.tile([0, 0, 1.0], (n, 1)).astype(np.float32),
        np.zeros(n, np.float32), np.zeros(n, np.int64), np.zeros(n, np.float32), 0.0, "shape:99",
    )  # fmt: skip
    save_samples(tmp_path / "old.npz", [v1, v1])
    samples = load_training_samples([tmp_path], verify=True)
    assert len(samples) == 5 and sorted({s.object for s in samples}) == [
        "014_lemon", "shape:8", "shape:9", "shape:99",
    ]  # fmt: skip
    train, val = split_by_object(samples, 0.3, seed=0)
    assert val and train and not {s.object for s in train} & {s.object for s in val}
    assert len(train) + len(val) == len(samples)
    assert split_by_object(samples, 0.3, seed=0) == (train, val)


def test_summary_reads_a_folder_being_written_without_touching_it(tmp_path: Path) -> None:
    """``--summary`` on a folder whose build is mid-way through appending a line: the line is left
    as it is (the build finishes it), and only complete lines are counted."""
    folder = DatasetFolder(tmp_path / "set")
    folder.path.mkdir()
    done = {"id": "shape:0~0/r0.0/s0", "ok": True, "records": [{}, {}], "meta": {}}
    partial = json.dumps({"id": "shape:1~0/r0.0/s0", "ok": True, "records": [{}]})[:25]
    folder.staging_path.write_text(json.dumps(done) + "\n" + partial, encoding="utf-8")
    before = folder.staging_path.read_bytes()
    summary = folder.summary()
    assert summary["staged_records"] == 2 and summary["records"] == 0
    assert folder.staging_path.read_bytes() == before
    # the build's own read still repairs the file (it owns it)
    assert folder.staged_records() == 2
    assert folder.staging_path.read_bytes() == (json.dumps(done) + "\n").encode()
