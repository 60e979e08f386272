"""How many pixels of a camera image an object covers, from MuJoCo's segmentation render.

Used to place cameras by measurement instead of by eye: a policy learns from scratch
only what its input resolution shows, so a camera is judged at the size the model
reads (24x32 for the small preset), not at a size a person would look at.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np


def geoms_of_bodies(model: mujoco.MjModel, body_substrings: Iterable[str]) -> list[int]:
    """Geom ids whose own name or body name contains any of ``body_substrings``."""
    parts = tuple(body_substrings)
    ids = []
    for g in range(model.ngeom):
        names = (model.geom(g).name or "", model.body(int(model.geom_bodyid[g])).name or "")
        if any(part in name for part in parts for name in names):
            ids.append(g)
    return ids


def pixel_counts(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: str,
    height: int,
    width: int,
    objects: dict[str, Iterable[str]],
    renderer: mujoco.Renderer | None = None,
) -> dict[str, int]:
    """Object name -> pixels its geoms cover in ``camera``'s (height, width) image.

    ``objects`` maps a label to substrings of the body or geom names that make it up.
    ``renderer`` (of that size) is used and left open, for measurements taken many times
    in an episode: making a renderer costs far more than a small frame.
    """
    own = renderer is None
    if renderer is None:
        renderer = mujoco.Renderer(model, height=height, width=width)
    elif (renderer.height, renderer.width) != (height, width):
        raise ValueError(f"renderer is {renderer.height}x{renderer.width}, not {height}x{width}")
    try:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=camera)
        seg = renderer.render()
    finally:
        renderer.disable_segmentation_rendering()
        if own:
            renderer.close()
    # Channel 0 is the object id, channel 1 its type; keep geoms only.
    ids, types = seg[..., 0], seg[..., 1]
    is_geom = types == int(mujoco.mjtObj.mjOBJ_GEOM)
    return {
        label: int(np.sum(is_geom & np.isin(ids, geoms_of_bodies(model, parts))))
        for label, parts in objects.items()
    }
