"""The evaluation suite: the paper's grasp metrics, measured with care (see ``shared/PROTOCOL.md``).

- ``simulation_displacement`` (PyBullet, GraspTTA protocol, 35 steps and 1 s),
- ``six_direction_success`` (MuJoCo, gravity along +-x, +-y, +-z) and its ``distinction`` flag,
- ``penetration_depth`` (mm), ``penetration_volume`` (true intersection, cm^3),
  ``penetration_volume_voxel`` (GraspTTA's surface voxels, for comparison), ``in_contact``,
- ``diversity`` (entropy and cluster size of k-means over the 21 joints),
- ``force_error`` (predicted force maps against a MuJoCo re-labelling),
- ``score_grasps`` (all per-grasp metrics) and ``Report`` (mean, std, counts; JSON, Markdown),
- ``benchmark``: the HO3D protocol (it runs methods of ``forcegrasp.model.methods.registry``).

Simulators are imported lazily, on the first metric that needs one.
"""

from forcegrasp.model.evaluate.displacement import (
    BulletProtocol,
    DisplacementResult,
    free_fall_cm,
    simulation_displacement,
)
from forcegrasp.model.evaluate.diversity import DiversityResult, diversity, kmeans
from forcegrasp.model.evaluate.force_error import ForceErrorResult, force_error
from forcegrasp.model.evaluate.inputs import EvalObject, as_eval_object, as_hand_meshes
from forcegrasp.model.evaluate.penetration import (
    VolumeResult,
    in_contact,
    penetration_depth,
    penetration_volume,
    penetration_volume_voxel,
)
from forcegrasp.model.evaluate.report import RateSummary, Report, ValueSummary
from forcegrasp.model.evaluate.scoring import METRICS, GraspScore, joints_of, score_grasps
from forcegrasp.model.evaluate.six_direction import SixDirectionResult, six_direction_success

__all__ = [
    "METRICS",
    "BulletProtocol",
    "DisplacementResult",
    "DiversityResult",
    "EvalObject",
    "ForceErrorResult",
    "GraspScore",
    "RateSummary",
    "Report",
    "SixDirectionResult",
    "ValueSummary",
    "VolumeResult",
    "as_eval_object",
    "as_hand_meshes",
    "diversity",
    "force_error",
    "free_fall_cm",
    "in_contact",
    "joints_of",
    "kmeans",
    "penetration_depth",
    "penetration_volume",
    "penetration_volume_voxel",
    "score_grasps",
    "simulation_displacement",
    "six_direction_success",
]
