"""``gravity`` is a direction, ``gravity_mps2`` an acceleration: a unit vector passed where an
acceleration is expected is refused (``WeakGravityError``), never simulated as 1 m/s^2."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from forcegrasp.model.gravity import (
    WeakGravityError,
    check_gravity_mps2,
    gravity_from_direction,
)
from forcegrasp.model.keypoints import select_keypoints
from forcegrasp.model.optimize.force_closure import force_closure_qp
from forcegrasp.model.stability import (
    stability_energy,
    stability_energy_batch,
    stability_energy_many,
    stability_loss,
)

UNIT_DOWN = (0.0, 0.0, -1.0)
EMPTY = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))


def test_check_refuses_a_unit_direction_and_accepts_an_acceleration() -> None:
    with pytest.raises(WeakGravityError, match="unit direction"):
        check_gravity_mps2(UNIT_DOWN)
    with pytest.raises(WeakGravityError):
        check_gravity_mps2(torch.tensor([[0.0, 0.0, -9.81], [0.0, 0.5, 0.0]]))  # one weak row
    with pytest.raises(ValueError, match="finite"):
        check_gravity_mps2((0.0, np.nan, -9.81))
    check_gravity_mps2((0.0, 0.0, -9.81))
    check_gravity_mps2(UNIT_DOWN, allow_weak=True)
    np.testing.assert_allclose(gravity_from_direction((0, 0, -2)), [0, 0, -9.81])


def test_stability_energy_refuses_a_unit_gravity_unless_allowed() -> None:
    for fn in (stability_energy, stability_energy_batch):
        args = EMPTY if fn is stability_energy else tuple(a[None] for a in EMPTY)
        with pytest.raises(WeakGravityError):
            fn(*args, gravity_mps2=UNIT_DOWN)
    with pytest.raises(WeakGravityError):
        stability_energy_many([EMPTY], gravity_mps2=UNIT_DOWN)
    # With no contact E = |g|^2: the explicit weak field is simulated as given, the default is 9.81.
    weak = stability_energy(*EMPTY, gravity_mps2=UNIT_DOWN, allow_weak_gravity=True)
    assert weak.energy == pytest.approx(1.0)
    assert stability_energy(*EMPTY).energy == pytest.approx(9.81**2)
    with pytest.raises(TypeError):  # the old keyword is gone, so no caller keeps the old meaning
        stability_energy(*EMPTY, gravity=(0.0, 0.0, -9.81))  # type: ignore[call-arg]


def test_the_loss_keypoints_and_force_closure_refuse_a_unit_gravity() -> None:
    p = torch.zeros(1, 1, 3, dtype=torch.float64)
    n = torch.tensor([[[0.0, 0.0, -1.0]]], dtype=torch.float64)
    f = torch.ones(1, 1, dtype=torch.float64)
    with pytest.raises(WeakGravityError):
        stability_loss(p, n, f, gravity_mps2=UNIT_DOWN)
    assert torch.isfinite(stability_loss(p, n, f, gravity_mps2=(0.0, 0.0, -9.81))).all()
    pts = np.array([[0.0, 0.0, -0.05]])
    with pytest.raises(WeakGravityError):
        select_keypoints(pts, [[0, 0, -1.0]], [1.0], [0], [1.0], gravity_mps2=UNIT_DOWN)
    with pytest.raises(WeakGravityError):
        force_closure_qp(pts, np.array([[0.0, 0.0, -1.0]]), gravity_mps2=UNIT_DOWN)


def test_label_grasp_refuses_a_unit_gravity() -> None:
    pytest.importorskip("mujoco")  # a third-party simulator, not our own module
    from forcegrasp.model.labelling import crafted, label_grasp

    sc = crafted.palm_under_box()
    with pytest.raises(WeakGravityError, match="m/s\\^2"):
        label_grasp(sc.hand, sc.obj, gravity_mps2=UNIT_DOWN)
