"""The fine-grained motion probe (App. B): :mod:`.module` (network, eq. 22 loss, metrics, LightningModule). The
cached frozen stage-1 latents and balanced sampling it trains on live in ``gala_exp.eval.probe_cache`` (models read
no datasets or caches); the task that runs it is ``gala_exp.tasks.probe``."""

from gala_exp.models.probe.module import (
    BLOCKS,
    MotionProbe,
    MotionProbeModule,
    TargetNormalizer,
    probe_loss,
    streams_for,
)

__all__ = ["BLOCKS", "MotionProbe", "MotionProbeModule", "TargetNormalizer", "probe_loss", "streams_for"]
