"""Offscreen pictures of planned poses (the paper's Figs. 6-7) and a contact sheet of them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from contactplan.emulator.render import Camera, render_configurations
from contactplan.spec.environment import EnvironmentSpec
from contactplan.spec.task import ViewSpec


def save_png(image: np.ndarray, path: Path) -> None:
    # what `pyplot.imsave` calls (the same file), without importing pyplot (0.13 s)
    from matplotlib import image as mpl_image

    path.parent.mkdir(parents=True, exist_ok=True)
    mpl_image.imsave(path, image)


def camera_for(q: np.ndarray, view: ViewSpec | None = None) -> Camera:
    """The task's view, aimed at the robot's pelvis."""
    view = view or ViewSpec()
    target = (float(q[0]), float(q[1]), float(q[2]) - 0.1)
    return Camera(target=target, distance=view.distance, yaw=view.yaw, pitch=view.pitch)


def contact_sheet(images: list[np.ndarray], columns: int = 3) -> np.ndarray:
    """Tile equally sized images row by row (white padding)."""
    h, w, _ = images[0].shape
    rows = (len(images) + columns - 1) // columns
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    for i, image in enumerate(images):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = image
    return sheet


def render_plan(
    plan: dict[str, Any],
    urdf: Path,
    environment: EnvironmentSpec,
    out_dir: Path,
    view: ViewSpec | None = None,
    width: int = 480,
    height: int = 360,
) -> list[Path]:
    """One PNG per phase of the chosen sequence, and `poses.png` with all of them."""
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    configurations = [np.asarray(by_id[node]["q"]) for node in plan["sequence"]]
    images = render_configurations(urdf, environment, configurations,
                                   [camera_for(q, view) for q in configurations], width, height)
    paths = []
    for k, (node, image) in enumerate(zip(plan["sequence"], images, strict=True)):
        path = out_dir / f"pose_{k}_{node.split('/')[0]}.png"
        save_png(image, path)
        paths.append(path)
    if images:
        sheet = out_dir / "poses.png"
        save_png(contact_sheet(images), sheet)
        paths.append(sheet)
    return paths
