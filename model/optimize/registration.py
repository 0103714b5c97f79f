"""Stage 1 of the paper's two-stage initialisation: corresponding point-set registration.

The mean-pose hand part centres of the chosen keypoint parts are registered rigidly onto the keypoint
targets by the closed-form weighted least-squares solution (Kabsch / Umeyama without scale):
minimise ``sum_k w_k |R x_k + t - y_k|^2`` over rotations ``R`` and translations ``t``.
"""

from __future__ import annotations

import torch


def weighted_kabsch(
    src: torch.Tensor, dst: torch.Tensor, weights: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best rigid motion taking ``src`` onto ``dst`` in the weighted least-squares sense.

    Args:
        src: (B, K, 3) source points (metres).
        dst: (B, K, 3) corresponding targets (metres).
        weights: (B, K) non-negative weights, or None for uniform. Rows may not be all zero.

    Returns:
        R: (B, 3, 3) proper rotations (det +1), t: (B, 3) metres, with ``dst ~ src @ R^T + t``.

    With fewer than 3 non-collinear points the rotation is not unique; the SVD then returns one of
    the minimisers (still exact on the given points).
    """
    if src.shape != dst.shape or src.ndim != 3 or src.shape[-1] != 3:
        raise ValueError(
            f"src and dst must both be (B, K, 3); got {tuple(src.shape)}, {tuple(dst.shape)}"
        )
    dtype = src.dtype
    s = src.double()
    d = dst.double()
    if weights is None:
        w = torch.ones(s.shape[:2], dtype=torch.float64, device=s.device)
    else:
        w = weights.double()
        if w.shape != s.shape[:2]:
            raise ValueError(f"weights must be (B, K) = {tuple(s.shape[:2])}; got {tuple(w.shape)}")
        if (w < 0).any():
            raise ValueError("weights must be non-negative")
    wsum = w.sum(dim=1, keepdim=True)
    if (wsum <= 0).any():
        raise ValueError("every batch row needs a positive total weight")
    wn = (w / wsum).unsqueeze(-1)  # (B, K, 1)
    mu_s = (wn * s).sum(dim=1)  # (B, 3)
    mu_d = (wn * d).sum(dim=1)
    cov = ((d - mu_d[:, None]) * wn).transpose(1, 2) @ (
        s - mu_s[:, None]
    )  # (B, 3, 3) = sum w y x^T
    u, _, vh = torch.linalg.svd(cov)
    sign = torch.sign(torch.linalg.det(u @ vh))
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    diag = torch.ones(s.shape[0], 3, dtype=torch.float64, device=s.device)
    diag[:, 2] = sign
    rot = u @ torch.diag_embed(diag) @ vh
    t = mu_d - (rot @ mu_s.unsqueeze(-1)).squeeze(-1)
    return rot.to(dtype), t.to(dtype)


def matrix_to_axis_angle(rot: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 3) axis-angle (radians), robust near 0 and pi."""
    r = rot.double()
    tr = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    cos = ((tr - 1.0) / 2.0).clamp(-1.0, 1.0)
    angle = torch.acos(cos)
    vee = torch.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
        dim=-1,
    )
    sin = torch.sin(angle)
    small = sin.abs() < 1e-6
    # Generic case: axis = vee / (2 sin).
    axis = vee / (2.0 * sin.clamp(min=1e-12)).unsqueeze(-1)
    out = axis * angle.unsqueeze(-1)
    # Near zero: first order, the vee vector is 2 * angle * axis.
    near0 = small & (cos > 0)
    out = torch.where(near0.unsqueeze(-1), vee / 2.0, out)
    # Near pi: axis from the symmetric part, R = 2 a a^T - I.
    nearpi = small & (cos <= 0)
    if nearpi.any():
        b = (r + torch.eye(3, dtype=r.dtype, device=r.device)) / 2.0
        diag = torch.diagonal(b, dim1=-2, dim2=-1).clamp(min=0.0)
        k = diag.argmax(dim=-1)
        col = torch.gather(b, -1, k[..., None, None].expand(*b.shape[:-1], 1)).squeeze(-1)
        a = col / col.norm(dim=-1, keepdim=True).clamp(min=1e-12)
        out = torch.where(nearpi.unsqueeze(-1), a * angle.unsqueeze(-1), out)
    return out.to(rot.dtype)


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle (radians) -> (..., 3, 3) rotation matrices (Rodrigues), differentiable."""
    angle = aa.norm(dim=-1, keepdim=True)
    small = angle < 1e-8
    axis = aa / torch.where(small, torch.ones_like(angle), angle)
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*aa.shape[:-1], 3, 3)
    s = torch.sin(angle)[..., None]
    c = torch.cos(angle)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(*aa.shape[:-1], 3, 3)
    rot = eye + s * k + (1.0 - c) * (k @ k)
    # Keep the gradient at zero finite: first-order expansion I + [aa]_x there.
    x0, y0, z0 = aa.unbind(-1)
    k0 = torch.stack([zero, -z0, y0, z0, zero, -x0, -y0, x0, zero], dim=-1).reshape(
        *aa.shape[:-1], 3, 3
    )
    return torch.where(small[..., None], eye + k0, rot)


def rigid_to_hand_params(
    rot: torch.Tensor, t: torch.Tensor, root_joint: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """MANO global parameters of the rigid motion ``x -> R x + t`` applied to a hand at zero global pose.

    MANO rotates about the root joint: ``v = R (v_posed - j0) + j0 + transl``, so ``transl =
    t + R j0 - j0``.

    Args:
        rot: (B, 3, 3); t: (B, 3) metres; root_joint: (B, 3) or (3,) the root joint at zero global pose.

    Returns:
        global_orient (B, 3) axis-angle, transl (B, 3) metres.
    """
    j0 = root_joint.to(t.dtype).expand_as(t)
    transl = t + (rot @ j0.unsqueeze(-1)).squeeze(-1) - j0
    return matrix_to_axis_angle(rot), transl


def flipped_registrations(
    rot: torch.Tensor, t: torch.Tensor, src: torch.Tensor, dst: torch.Tensor, weights: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The registration ``(rot, t)`` and its two half-turns about the targets' in-plane axes.

    A proper rotation cannot mirror a hand, so when the targets' triangle is met with the wrong
    handedness the best fit leaves the hand's body on the object's side of the targets. Turning the
    fitted hand by pi about a line through the targets' weighted centroid, along either of the two
    principal directions of greatest spread of the targets, puts the body on the other side; the
    translation then maps the weighted source centroid back onto the target centroid.

    Args:
        rot: (B, 3, 3), t: (B, 3) metres: the fit of :func:`weighted_kabsch` (``dst ~ R src + t``).
        src, dst: (B, K, 3) metres; weights: (B, K) non-negative, each row with a positive sum.

    Returns:
        rots (B, 3, 3, 3) and ts (B, 3, 3) metres: index 0 of dim 1 is the given fit, 1 and 2 the
        half-turns about the first and second principal axis.
    """
    w = weights.to(dst.dtype)
    wn = (w / w.sum(dim=1, keepdim=True)).unsqueeze(-1)  # (B, K, 1)
    mu_d = (wn * dst).sum(dim=1)  # (B, 3)
    mu_s = (wn * src).sum(dim=1)
    centred = (dst - mu_d[:, None]) * wn.sqrt()
    # Principal directions of the targets (rows of vh, by decreasing spread); with fewer than three
    # distinct targets the SVD still returns an orthonormal frame.
    _, _, vh = torch.linalg.svd(centred.double(), full_matrices=True)
    rots = [rot]
    ts = [t]
    for k in (0, 1):
        a = vh[:, k].to(rot.dtype)  # (B, 3) unit axis
        half_turn = 2.0 * a[:, :, None] * a[:, None, :] - torch.eye(3, dtype=rot.dtype)
        r = half_turn @ rot
        rots.append(r)
        ts.append(mu_d - (r @ mu_s.unsqueeze(-1)).squeeze(-1))
    return torch.stack(rots, dim=1), torch.stack(ts, dim=1)
