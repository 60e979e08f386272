"""Shared fixtures for the learning tests: one thread, synthetic episodes on disk."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from gelloforce.episode.synthetic import write_synthetic_dataset


@contextmanager
def _torch_on_one_thread() -> Iterator[None]:
    try:
        import torch
    except ImportError:  # the episode tests do not need torch
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@pytest.fixture(scope="session", autouse=True)
def _one_torch_thread_for_the_session() -> Iterator[None]:
    """The same, for what module- and session-scoped fixtures train: they are set up
    before any function-scoped fixture, so with only the fixture below the robot-eval
    policy trained on torch's default threads, two per worker beside a second worker
    and one busy core, and ran past the 300 s timeout (stress CI of b420ecf)."""
    with _torch_on_one_thread():
        yield


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """Two cores are shared by several engineers; one thread also keeps runs deterministic."""
    with _torch_on_one_thread():
        yield


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five short synthetic episodes with one 48x64 camera (written once per session)."""
    directory = tmp_path_factory.mktemp("synthetic_dataset")
    write_synthetic_dataset(directory, 5, num_steps=40, cameras=("top",), image_hw=(24, 32))
    return directory
