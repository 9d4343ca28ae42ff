"""The ``detect`` job: checkpoints on a user's own images and videos (no ground truth), each
object's grasp menu, one recording."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import UsageError
from ..models.config import resolve_device
from ..progress import Stage, silent
from ..record.destination import Destination
from ..scoring.protocol import THESIS_SCORE


@dataclass
class DetectJob:
    """``sources``: image files, videos or folders of them; ``checkpoint``: a MAD-Net, or one per
    category; ``every``: a video's every N-th frame."""

    sources: tuple[Path, ...]
    checkpoint: tuple[Path, ...]
    output: Destination  # (a Path is taken too: that file)
    score: float = THESIS_SCORE
    every: int = 1
    device: str = "auto"  # with a checkpoint: cuda where there is one
    min_size: int | None = None
    max_size: int | None = None

    def __post_init__(self) -> None:

        self.device = resolve_device(self.device)
        if not self.checkpoint:
            raise UsageError("give --checkpoint (a MAD-Net, or one per category)")
        self.output = Destination.of(self.output)

    @property
    def key(self) -> str:
        """What the recording's id derives from: the sources and the checkpoints."""
        return (
            "|".join(str(Path(s).resolve()) for s in self.sources) + "|" + "|".join(map(str, self.checkpoint))
        )


def run_detect(job: DetectJob, stage: Stage = silent) -> int:
    """Detect on every frame and record it; returns the frames recorded. Photos (no video, at most
    ``record.detect.RANK_MAX``) are recorded by their detections, most first (the viewer opens on
    the one with the most); a video's frames in their order."""
    from ..inference.detect import VIDEO_SUFFIXES, detect, list_sources
    from ..record.detect import RANK_MAX, record_detections

    files = list_sources(job.sources)
    photos = all(f.suffix.lower() not in VIDEO_SUFFIXES for f in files) and len(files) <= RANK_MAX
    frames = detect(job.sources, job.checkpoint, job.score, job.device, job.every, job.min_size, job.max_size)
    return record_detections(job.output, frames, job.key, stage("detect", 0).update, ranked=photos)
