"""Pictures of grasps: arrays in (``scene``), PNGs out (``draw``, matplotlib Agg, headless).

- ``scene.GraspScene``: hand, object, contacts (coloured by normal force), keypoints and their forces,
  gravity, as numpy arrays in one frame (metres);
- ``camera``: orthographic views, up against gravity;
- ``draw.render_grasp`` (one grasp, two or three views) and ``draw.contact_sheet`` (a grid of grasps);
- ``load.load_scenes``: scenes from a ``grasps.json`` and its mesh (poses the hands with torch).
"""

from forcegrasp.model.render.camera import View, default_views
from forcegrasp.model.render.scene import GraspScene

__all__ = ["GraspScene", "View", "default_views"]
