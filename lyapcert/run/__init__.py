"""Run directories: :class:`Run` (save and load a run, its typed metadata :class:`RunInfo`,
its demonstrations, its default audit box, its reports) and the machinery that writes a run
whole or not at all (:mod:`.directory`)."""

from .folder import Run
from .info import RunFileError, RunInfo

__all__ = ["Run", "RunFileError", "RunInfo"]
