"""Episode storage: one crash-safe HDF5 file per demonstration, in ACT's layout."""

from gelloforce.episode.info import DatasetInfo, EpisodeSummary, dataset_info
from gelloforce.episode.reader import (
    DamagedEpisodeError,
    Episode,
    IncompleteEpisodeError,
    list_episodes,
    list_invalid_episodes,
    list_partial_episodes,
    load_episode,
    next_episode_index,
    recorded_rate_hz,
    verify_episode,
)
from gelloforce.episode.step import EpisodeStep
from gelloforce.episode.writer import EpisodeWriter

__all__ = [
    "DamagedEpisodeError",
    "DatasetInfo",
    "Episode",
    "EpisodeStep",
    "EpisodeSummary",
    "EpisodeWriter",
    "IncompleteEpisodeError",
    "dataset_info",
    "list_episodes",
    "list_invalid_episodes",
    "list_partial_episodes",
    "load_episode",
    "next_episode_index",
    "recorded_rate_hz",
    "verify_episode",
]
