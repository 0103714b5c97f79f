"""The synthesizer's hold check and the evaluation's six-direction test share one set of contact
settings, which differ from labelling's where the module docstrings say so."""

from forcegrasp.model.evaluate.six_direction import eval_physics
from forcegrasp.model.labelling.scene import PhysicsParams
from forcegrasp.model.optimize.hold_check import check_physics


def test_hold_check_uses_the_evaluation_settings():
    assert check_physics() == eval_physics()


def test_hold_settings_differ_from_labelling_only_in_margin_damping_and_solref():
    hold, label = eval_physics(), PhysicsParams()
    assert (hold.margin_m, hold.joint_damping, hold.dampratio) == (0.0, 0.0, 1.0)
    assert (label.margin_m, label.joint_damping) == (0.003, 1.0)
    same = ("friction", "timeconst_s", "solimp", "timestep_s", "mass_kg", "multiccd")
    assert all(getattr(hold, k) == getattr(label, k) for k in same)
