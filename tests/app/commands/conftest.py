"""The learning tests' fixtures, for the CLI verbs that train (``gelloforce train``)."""

from tests.learning.conftest import _one_torch_thread, synthetic_dataset  # noqa: F401
