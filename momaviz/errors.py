"""Error types. The library raises these; only ``cli`` turns them into terminal output."""


class MomavizError(Exception):
    """Base class of every error momaviz raises on purpose. ``exit_code`` is what the CLI exits with."""

    exit_code = 2


class UsageError(MomavizError):
    """An argument or option that cannot work (unknown split, bad range)."""

    exit_code = 2


class DatasetError(MomavizError):
    """A dataset file that is missing, malformed or not in the MOMA layout."""

    exit_code = 2


class PredictionsError(MomavizError):
    """A predictions (COCO results) file that is missing, malformed or does not fit the dataset."""

    exit_code = 1


class CheckpointError(MomavizError):
    """A checkpoint that is missing, malformed or does not fit the requested model."""

    exit_code = 2


class ResultsError(MomavizError):
    """A results file (output of ``momaviz eval``) that is missing or malformed."""

    exit_code = 2


class OutputError(MomavizError):
    """An output that cannot be written: the disk is full, a folder where a file should be, no
    permission. Nothing half-written is left behind. ``reason``: the why, in words."""

    exit_code = 1

    def __init__(self, message: str, reason: str = "") -> None:
        super().__init__(message)
        self.reason = reason


class Interrupted(MomavizError):
    """Ctrl+C, with what was kept (a training run's last complete checkpoint). Exit 130."""

    exit_code = 130
