"""Where an experiment's stages run: this machine (default) or a Ray cluster.

Backends are looked up by name (``gelloforce experiment --backend``); each implements
:class:`gelloforce.learning.experiment.Backend`. Ray is imported only by the Ray
backend's ``run``, so the local backend works without it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from gelloforce.learning.backends.local import LocalBackend
from gelloforce.learning.backends.ray_backend import ExperimentError, RayBackend

if TYPE_CHECKING:
    from gelloforce.learning.experiment import Backend

#: Name -> factory taking the backend's options (``address`` for Ray).
BACKENDS: dict[str, Callable[..., Backend]] = {"local": LocalBackend, "ray": RayBackend}

__all__ = ["BACKENDS", "ExperimentError", "LocalBackend", "RayBackend", "make_backend"]


def make_backend(name: str, **options: object) -> Backend:
    """The backend called ``name``, built with ``options``.

    Raises:
        ValueError: unknown name, or options that backend does not take.
    """
    try:
        factory = BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; choose from {sorted(BACKENDS)}") from None
    try:
        return factory(**options)
    except TypeError as exc:
        raise ValueError(f"backend {name!r}: {exc}") from None
