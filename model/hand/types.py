"""Typed outputs of the hand layer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class HandMesh:
    """One posed hand as plain numpy arrays, what the simulators and metrics consume.

    Attributes:
        vertices: (V, 3) float64, metres.
        faces: (F, 3) int64, the open MANO-style surface.
        faces_sealed: (F', 3) int64, the wrist opening closed: a watertight surface.
        parts: (V,) int64 in [0, 16): the paper's part id of each vertex.
        joints: (21, 3) float64, metres: 16 MANO joints then 5 tips (thumb, index, middle, ring, pinky).
    """

    vertices: np.ndarray
    faces: np.ndarray
    faces_sealed: np.ndarray
    parts: np.ndarray
    joints: np.ndarray


@dataclass
class HandOutput:
    """What ``HandLayer.forward`` returns (batched, differentiable).

    Attributes:
        vertices: (B, V, 3) metres.
        joints: (B, 21, 3) metres: 16 MANO joints then 5 fingertips (thumb, index, middle, ring, pinky).
        global_orient: (B, 3) axis-angle, radians.
        hand_pose: (B, 45) axis-angle per finger joint (MANO order), radians, full pose (not PCA).
        betas: (B, 10) shape coefficients.
        transl: (B, 3) metres.
        faces: (F, 3) long, shared by the batch.
        faces_sealed: (F', 3) long, watertight variant.
        parts: (V,) long, part id per vertex.
        model: name of the hand model file used (e.g. ``"anny-open-right"`` or ``"mano"``).
    """

    vertices: torch.Tensor
    joints: torch.Tensor
    global_orient: torch.Tensor
    hand_pose: torch.Tensor
    betas: torch.Tensor
    transl: torch.Tensor
    faces: torch.Tensor
    faces_sealed: torch.Tensor
    parts: torch.Tensor
    model: str = "anny-open-right"

    @property
    def batch_size(self) -> int:
        return int(self.vertices.shape[0])

    def mesh(self, b: int = 0) -> HandMesh:
        """Grasp ``b`` of the batch as numpy arrays (detached, float64)."""
        return HandMesh(
            vertices=self.vertices[b].detach().cpu().double().numpy(),
            faces=self.faces.cpu().numpy().astype(np.int64),
            faces_sealed=self.faces_sealed.cpu().numpy().astype(np.int64),
            parts=self.parts.cpu().numpy().astype(np.int64),
            joints=self.joints[b].detach().cpu().double().numpy(),
        )

    def meshes(self) -> list[HandMesh]:
        return [self.mesh(b) for b in range(self.batch_size)]

    def take(self, rows: list[int] | np.ndarray | torch.Tensor) -> HandOutput:
        """The grasps ``rows`` of the batch, in that order (detached; faces and parts shared)."""
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
        return HandOutput(
            vertices=self.vertices.detach()[idx],
            joints=self.joints.detach()[idx],
            global_orient=self.global_orient.detach()[idx],
            hand_pose=self.hand_pose.detach()[idx],
            betas=self.betas.detach()[idx],
            transl=self.transl.detach()[idx],
            faces=self.faces,
            faces_sealed=self.faces_sealed,
            parts=self.parts,
            model=self.model,
        )
