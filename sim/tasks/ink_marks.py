"""Marker drawings for the simulated whiteboard: which cells of an ink grid a mark covers.

A pure function of the episode's random generator, so a mark is known without a model
(tools, tests) and the same seed always draws the same mark. Two kinds of mark, so a
policy cannot learn one fixed wiping path: a filled blob (an ellipse of random size and
tilt, like a coloured-in patch) and a stroke (a thick curved line, like a scribbled
arc). Both stay inside the grid, which is the board's centre region.
"""

from __future__ import annotations

import math

import numpy as np

MARK_KINDS: tuple[str, ...] = ("blob", "stroke")


def cell_centres_m(shape: tuple[int, int], cell_m: float) -> np.ndarray:
    """(nx, ny, 2) centres of a grid's cells, in m, relative to the grid's middle."""
    nx, ny = shape
    xs = (np.arange(nx) - 0.5 * (nx - 1)) * cell_m
    ys = (np.arange(ny) - 0.5 * (ny - 1)) * cell_m
    return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)


def _blob(rng: np.random.Generator, centres: np.ndarray, half_m: np.ndarray) -> np.ndarray:
    """An ellipse of random radii and tilt, its middle near the grid's middle."""
    middle = rng.uniform(-0.3, 0.3, size=2) * half_m
    radii = rng.uniform(0.55, 0.95, size=2) * half_m.min()
    tilt = rng.uniform(0.0, math.pi)
    c, s = math.cos(tilt), math.sin(tilt)
    rel = centres - middle
    u = c * rel[..., 0] + s * rel[..., 1]
    v = -s * rel[..., 0] + c * rel[..., 1]
    inked: np.ndarray = (u / radii[0]) ** 2 + (v / radii[1]) ** 2 <= 1.0
    return inked


def _stroke(rng: np.random.Generator, centres: np.ndarray, half_m: np.ndarray) -> np.ndarray:
    """A thick quadratic curve across the grid, through a random bend."""
    heading = rng.uniform(0.0, math.pi)
    reach = rng.uniform(0.75, 1.0) * half_m.min()
    ends = np.array([math.cos(heading), math.sin(heading)]) * reach
    p0, p2 = -ends, ends
    bend = rng.uniform(-0.6, 0.6, size=2) * half_m
    t = np.linspace(0.0, 1.0, 60)[:, None]
    curve = (1 - t) ** 2 * p0 + 2 * (1 - t) * t * bend + t**2 * p2  # (60, 2)
    width = rng.uniform(0.55, 0.75) * half_m.min()
    dist = np.linalg.norm(centres[..., None, :] - curve, axis=-1).min(axis=-1)
    inked: np.ndarray = dist <= 0.5 * width
    return inked


def draw_mark(
    rng: np.random.Generator, shape: tuple[int, int], cell_m: float, min_cells: int
) -> tuple[str, np.ndarray]:
    """(kind, inked cells as a (nx, ny) bool array) of a mark with at least ``min_cells``.

    Draws again (a few times, then falls back to a blob over the middle) when a shape
    came out too thin to make a fair task: a two-cell mark is "mostly erased" by a touch.
    """
    if min_cells > shape[0] * shape[1]:
        raise ValueError(f"min_cells {min_cells} is more than the grid's {shape} cells")
    centres = cell_centres_m(shape, cell_m)
    half_m = 0.5 * cell_m * np.asarray(shape, dtype=float)
    for _ in range(20):
        kind = MARK_KINDS[int(rng.integers(len(MARK_KINDS)))]
        inked = (_blob if kind == "blob" else _stroke)(rng, centres, half_m)
        if int(inked.sum()) >= min_cells:
            return kind, inked
    radius = math.sqrt(min_cells / math.pi) * cell_m + cell_m
    return "blob", np.linalg.norm(centres, axis=-1) <= radius
