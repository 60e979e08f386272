"""Training, evaluation and experiment jobs: a registry of kinds and a process runner."""

from gelloforce.app.web.jobs.kinds import JOB_KINDS, JobKind, JobParamsError, build_argv
from gelloforce.app.web.jobs.runner import JobRunner

__all__ = ["JOB_KINDS", "JobKind", "JobParamsError", "JobRunner", "build_argv"]
