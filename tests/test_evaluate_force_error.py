"""force_error against a MuJoCo re-labelling, on the labelling's crafted palm-under-box scene."""

from __future__ import annotations

import numpy as np
import pytest

from forcegrasp.model import labelling
from forcegrasp.model.evaluate import force_error
from forcegrasp.model.labelling import crafted


@pytest.fixture(scope="module")
def scene():
    return crafted.palm_under_box()


@pytest.fixture(scope="module")
def fixed():
    return labelling.SearchConfig(mode="fixed")


def test_force_error_known_answers(scene, fixed):
    n = len(scene.obj.points)
    zero = force_error(np.zeros(n), scene.hand, scene.obj, search=fixed)
    # A 1 kg cube resting on a flat palm: the label carries m g of normal force.
    assert zero.label_stable
    assert zero.total_label_n == pytest.approx(9.81, rel=0.05)
    assert zero.relative_l1 == pytest.approx(1.0)
    assert zero.mae_n == pytest.approx(zero.total_label_n / n)
    assert zero.n_support > 0
    exact = force_error(zero.label_map, scene.hand, scene.obj, search=fixed)
    assert exact.mae_n == 0.0 and exact.relative_l1 == 0.0
    double = force_error(2 * zero.label_map, scene.hand, scene.obj, search=fixed)
    assert double.relative_l1 == pytest.approx(1.0)
    assert double.total_pred_n == pytest.approx(2 * zero.total_label_n)


def test_force_error_rejects_wrong_length(scene, fixed):
    with pytest.raises(ValueError, match="newtons"):
        force_error(np.zeros(7), scene.hand, scene.obj, search=fixed)
