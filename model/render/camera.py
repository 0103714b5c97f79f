"""Orthographic cameras for grasp pictures (numpy only): views around the object, up against gravity.

A camera is three unit rows ``(right, up, forward)``: a point ``p`` is drawn at screen
``(p . right, p . up)`` with depth ``p . forward`` (larger is farther).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcegrasp.model.render.scene import GraspScene, unit


@dataclass(frozen=True)
class View:
    """Where the camera looks from, relative to the grasp.

    ``azimuth_deg`` turns about the up axis (against gravity), 0 being the side of the object the hand
    is on; ``elevation_deg`` lifts the camera above (positive) or below (negative) the horizontal.
    """

    azimuth_deg: float
    elevation_deg: float
    name: str = ""


def _horizontal(v: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    h = v - up * float(v @ up)
    n = float(np.linalg.norm(h))
    return None if n < 1e-9 else h / n


def reference_axes(scene: GraspScene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(front, side, up)``: ``up`` against gravity, ``front`` the horizontal direction from the
    object's centre towards the hand's (or any horizontal one when the hand is straight above or
    below), ``side = up x front``."""
    up = -unit(scene.gravity)
    towards_hand = np.mean(scene.hand_vertices, axis=0) - np.mean(scene.object_vertices, axis=0)
    front = _horizontal(towards_hand, up)
    if front is None:
        for axis in np.eye(3):
            front = _horizontal(axis, up)
            if front is not None:
                break
    assert front is not None
    return front, np.cross(up, front), up


def camera(scene: GraspScene, view: View) -> np.ndarray:
    """(3, 3) rows right, up, forward of the camera for ``view`` of ``scene``."""
    front, side, up = reference_axes(scene)
    az, el = np.radians(view.azimuth_deg), np.radians(view.elevation_deg)
    to_camera = np.cos(el) * (np.cos(az) * front + np.sin(az) * side) + np.sin(el) * up
    forward = -to_camera / np.linalg.norm(to_camera)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight along gravity
        right = side
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    return np.stack([right, cam_up, forward])


def default_views(scene: GraspScene, count: int = 3) -> list[View]:
    """``count`` (1 to 3) views: from the hand's side, from the opposite side, and from below (when
    the hand is under the object's centre) or above, a quarter turn round."""
    up = -unit(scene.gravity)
    hand_height = float(
        (np.mean(scene.hand_vertices, axis=0) - np.mean(scene.object_vertices, axis=0)) @ up
    )
    views = [
        View(-25.0, 20.0, "hand side"),
        View(155.0, 20.0, "object side"),
        View(90.0, -55.0, "from below") if hand_height < 0 else View(90.0, 55.0, "from above"),
    ]
    if not 1 <= count <= len(views):
        raise ValueError(f"views must be 1 to {len(views)}, got {count}")
    return views[:count]
