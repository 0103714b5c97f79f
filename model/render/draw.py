"""Grasp pictures with matplotlib's Agg backend (headless, no GL): hand and object flat-shaded in
painter's order, contacts coloured by normal force, keypoints with force arrows, gravity.

``render_grasp(scene, path)`` draws one grasp from two or three views; ``contact_sheet(scenes,
path)`` a grid of grasps, one small panel each. Both take :class:`~.scene.GraspScene` arrays.
matplotlib is imported when a picture is drawn (``pip install matplotlib``, part of the server
extra).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from forcegrasp.model.render.camera import View, camera, default_views
from forcegrasp.model.render.scene import GraspScene, decimate, face_normals, unit

HAND_RGB = np.array([0.93, 0.70, 0.55])  # skin
OBJECT_RGB = np.array([0.42, 0.60, 0.82])  # steel blue
FORCE_CMAP = "plasma"
AMBIENT = 0.45
MAX_OBJECT_FACES = 12_000


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError(
            "pictures need matplotlib: pip install matplotlib (or the forcegrasp[server] extra)"
        ) from e
    return plt


def shade(normals: np.ndarray, cam: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """(F, 3) RGB of faces with unit ``normals`` (F, 3) seen by camera ``cam`` (3, 3): ambient plus
    two-sided Lambert from a light above-left of the camera."""
    right, up, forward = cam
    light = unit(-forward * 1.0 + up * 0.45 - right * 0.3)
    lambert = np.abs(normals @ light)
    k = AMBIENT + (1.0 - AMBIENT) * lambert
    return np.clip(k[:, None] * rgb[None, :], 0.0, 1.0)


def _triangles(scene: GraspScene, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both meshes' triangles in screen coordinates, farthest first: (T, 3, 2) corners, (T, 3)
    colours, and (T,) True for hand triangles."""
    ov, of = decimate(scene.object_vertices, scene.object_faces, MAX_OBJECT_FACES)
    hv = np.asarray(scene.hand_vertices, dtype=np.float64)
    hf = np.asarray(scene.hand_faces, dtype=np.int64)
    verts = np.concatenate([hv, ov])
    faces = np.concatenate([hf, of + len(hv)])
    is_hand = np.arange(len(faces)) < len(hf)
    colours = np.concatenate(
        [shade(face_normals(hv, hf), cam, HAND_RGB), shade(face_normals(ov, of), cam, OBJECT_RGB)]
    )
    screen = verts @ cam.T  # (x, y, depth)
    tri = screen[faces]  # (T, 3, 3)
    order = np.argsort(-tri[:, :, 2].mean(axis=1), kind="stable")
    return tri[order, :, :2], colours[order], is_hand[order]


def scene_size(scene: GraspScene) -> float:
    """The diagonal of the box around hand and object, metres."""
    pts = np.concatenate([scene.hand_vertices, scene.object_vertices])
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


ARROW_RGB = "#b2182b"  # keypoint force arrows


def draw_panel(
    ax: Any,
    scene: GraspScene,
    view: View,
    norm: Any,
    cmap: Any,
    keypoint_scale_n: float,
    label: str | None = None,
    marker_scale: float = 1.0,
) -> None:
    """Draw ``scene`` seen from ``view`` on the 2D axes ``ax``.

    ``norm``/``cmap`` colour the contact points by normal force; a keypoint force of
    ``keypoint_scale_n`` newtons is drawn as an arrow a quarter of the scene's size long.
    """
    from matplotlib.collections import PolyCollection

    cam = camera(scene, view)
    tris, colours, _ = _triangles(scene, cam)
    ax.add_collection(
        PolyCollection(
            list(tris), facecolors=colours, edgecolors=colours, linewidths=0.25, antialiased=True
        )
    )
    size = scene_size(scene)
    extra_xy: list[np.ndarray] = []
    if scene.contact_points is not None and len(scene.contact_points):
        p = np.asarray(scene.contact_points) @ cam.T
        if scene.contact_forces is not None:
            order = np.argsort(scene.contact_forces)  # strongest on top
            ax.scatter(
                p[order, 0], p[order, 1], c=np.asarray(scene.contact_forces)[order], cmap=cmap,
                norm=norm, s=14 * marker_scale, edgecolors="black", linewidths=0.3, zorder=3,
            )  # fmt: skip
        else:
            ax.scatter(
                p[:, 0], p[:, 1], c="#00c8e0", s=12 * marker_scale, edgecolors="black",
                linewidths=0.4, zorder=3,
            )  # fmt: skip
    if scene.keypoint_points is not None and len(scene.keypoint_points):
        kp = np.asarray(scene.keypoint_points, dtype=np.float64)
        forces = (
            np.zeros(len(kp))
            if scene.keypoint_forces is None
            else np.asarray(scene.keypoint_forces, dtype=np.float64)
        )
        tips = kp @ cam.T
        if scene.keypoint_normals is not None and keypoint_scale_n > 0:
            n = np.asarray(scene.keypoint_normals, dtype=np.float64)
            length = (forces / keypoint_scale_n)[:, None] * (size / 4.0)
            tails = (kp + n * length) @ cam.T
            extra_xy.append(tails[:, :2])
            for t0, t1, f in zip(tails, tips, forces, strict=True):
                if f <= 0:
                    continue
                ax.annotate(
                    "", xy=(t1[0], t1[1]), xytext=(t0[0], t0[1]), zorder=4,
                    arrowprops={"arrowstyle": "-|>", "color": ARROW_RGB, "lw": 1.6 * marker_scale,
                                "mutation_scale": 12 * marker_scale, "shrinkA": 0,
                                "shrinkB": 4 * marker_scale},
                )  # fmt: skip
                if marker_scale >= 1.0:
                    ax.annotate(
                        f"{f:.1f} N", xy=(t0[0], t0[1]), fontsize=7.5, color=ARROW_RGB,
                        ha="center", va="center", zorder=6,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                              "alpha": 0.8},
                    )  # fmt: skip
        ax.scatter(
            tips[:, 0], tips[:, 1], c="white", marker="o", s=42 * marker_scale,
            edgecolors="black", linewidths=1.3 * marker_scale, zorder=5,
        )  # fmt: skip
    all_xy = np.concatenate(
        [(np.concatenate([scene.hand_vertices, scene.object_vertices]) @ cam.T)[:, :2], *extra_xy]
    )
    lo, hi = all_xy.min(axis=0), all_xy.max(axis=0)
    pad = 0.06 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    _gravity_glyph(ax, scene.gravity, cam, marker_scale)
    if label:
        ax.set_title(label, fontsize=9 * max(0.8, marker_scale), pad=3)


def _gravity_glyph(ax: Any, gravity: np.ndarray, cam: np.ndarray, scale: float) -> None:
    """An arrow for gravity as seen in this view, in the panel's top-right corner."""
    g = unit(gravity) @ cam.T
    x0, y0, r = 0.90, 0.84, 0.09
    flat = math.hypot(g[0], g[1])
    kw = {"xycoords": "axes fraction", "textcoords": "axes fraction", "zorder": 6}
    if flat > 0.2:
        d = g[:2] / flat * min(1.0, flat + 0.3)
        ax.annotate(
            "", xy=(x0 + r * d[0], y0 + r * d[1]), xytext=(x0 - r * d[0], y0 - r * d[1]),
            arrowprops={"arrowstyle": "-|>", "color": "#2a7f2a", "lw": 2.0 * scale,
                        "mutation_scale": 14 * scale}, **kw,
        )  # fmt: skip
    else:  # looking along gravity: a dot (towards the viewer) or a cross (away)
        ax.annotate(
            "\u2299" if g[2] < 0 else "\u2297", xy=(x0, y0), ha="center", va="center",
            fontsize=14 * scale, color="#2a7f2a", **kw,
        )  # fmt: skip
    if scale < 1.0:
        return
    ax.annotate(
        "g", xy=(x0 - r - 0.03, y0), ha="right", va="center", fontsize=9 * scale,
        color="#2a7f2a", fontweight="bold", **kw,
    )  # fmt: skip


def _scales(scenes: Sequence[GraspScene]) -> tuple[float, float]:
    """(largest contact force, largest keypoint force) over ``scenes``, newtons."""
    return (
        max((s.max_contact_force() for s in scenes), default=0.0),
        max((s.max_keypoint_force() for s in scenes), default=0.0),
    )


def _colour_norm(fmax: float) -> Any:
    from matplotlib.colors import Normalize

    return Normalize(vmin=0.0, vmax=fmax if fmax > 0 else 1.0)


def render_grasp(
    scene: GraspScene,
    out: str | Path,
    views: Sequence[View] | int = 3,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Write a PNG of ``scene`` from ``views`` (a count 1 to 3, or explicit ``View`` s)."""
    plt = _pyplot()
    vs = default_views(scene, views) if isinstance(views, int) else list(views)
    fig, axes = plt.subplots(1, len(vs), figsize=(3.6 * len(vs) + 1.0, 4.0), squeeze=False)
    cmax, kmax = _scales([scene])
    norm, cmap = _colour_norm(cmax), plt.get_cmap(FORCE_CMAP)
    for ax, v in zip(axes[0], vs, strict=True):
        draw_panel(ax, scene, v, norm, cmap, kmax, label=v.name)
    _legend(fig, axes, [scene], norm, cmap, cmax, kmax)
    heading = title if title is not None else scene.caption
    if heading:
        fig.suptitle(heading, fontsize=11)
    return _save(fig, out, dpi)


def sheet_columns(n: int) -> int:
    """Columns of a sheet of ``n`` panels: the fewest empty cells for a grid about 1.3 times as wide
    as high (ties: the wider grid)."""
    lo = max(1, math.ceil(math.sqrt(n)))
    hi = max(lo, math.ceil(math.sqrt(n * 1.6)) + 1)
    return min(n, min(range(lo, hi + 1), key=lambda c: (c * math.ceil(n / c) - n, -c)))


def contact_sheet(
    scenes: Sequence[GraspScene],
    out: str | Path,
    captions: Sequence[str] | None = None,
    cols: int | None = None,
    title: str | None = None,
    view: View | None = None,
    dpi: int = 100,
) -> Path:
    """Write a PNG grid of ``scenes``, one small panel each (seen from the hand's side unless
    ``view`` is given), captioned with ``captions`` (default: each scene's ``caption``)."""
    if not scenes:
        raise ValueError("a contact sheet needs at least one grasp")
    if captions is not None and len(captions) != len(scenes):
        raise ValueError(f"{len(captions)} captions for {len(scenes)} grasps")
    plt = _pyplot()
    n = len(scenes)
    cols = cols or sheet_columns(n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(2.5 * cols + 0.9, 2.6 * rows + 0.4), squeeze=False
    )
    cmax, kmax = _scales(scenes)
    norm, cmap = _colour_norm(cmax), plt.get_cmap(FORCE_CMAP)
    for i, ax in enumerate(axes.ravel()):
        if i >= n:
            ax.set_axis_off()
            continue
        s = scenes[i]
        v = view or default_views(s, 1)[0]
        cap = captions[i] if captions is not None else s.caption
        draw_panel(ax, s, v, norm, cmap, kmax, label=cap, marker_scale=0.6)
    if title:  # before the colour bar takes its share of the figure
        fig.suptitle(title, fontsize=11)
        fig.subplots_adjust(top=1.0 - 0.55 / fig.get_figheight())
    _legend(fig, axes, scenes, norm, cmap, cmax, kmax)
    return _save(fig, out, dpi)


def _legend(
    fig: Any,
    axes: Any,
    scenes: Sequence[GraspScene],
    norm: Any,
    cmap: Any,
    contact_max_n: float,
    keypoint_max_n: float,
) -> None:
    from matplotlib.cm import ScalarMappable

    notes = []
    if any(s.contact_forces is not None for s in scenes) and contact_max_n > 0:
        sm = ScalarMappable(norm=norm, cmap=cmap)
        cb = fig.colorbar(sm, ax=list(np.ravel(axes)), fraction=0.03, pad=0.02, shrink=0.85)
        cb.set_label("contact normal force (N)", fontsize=9)
        cb.ax.tick_params(labelsize=8)
        notes.append("dots: contact points, coloured by normal force")
    elif any(s.contact_points is not None and len(s.contact_points) for s in scenes):
        notes.append("cyan dots: hand-object contacts (no force map drawn)")
    if any(s.keypoint_points is not None and len(s.keypoint_points) for s in scenes):
        text = "white circles: keypoints"
        if keypoint_max_n > 0:
            text += f"; red arrows: their normal forces (longest {keypoint_max_n:.1f} N)"
        notes.append(text)
    notes.append("green arrow: gravity")
    width_chars = int(fig.get_figwidth() * 17)
    text = "\n".join(textwrap.wrap("  \u00b7  ".join(notes), width=max(40, width_chars)))
    fig.text(0.01, 0.01, text, fontsize=7, color="0.3", ha="left", va="bottom")


def _save(fig: Any, out: str | Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt

    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, facecolor="white")
    plt.close(fig)
    return path
