"""The fine-grained motion probe (App. B): :mod:`.module` (network, eq. 22 loss, metrics, LightningModule) and
:mod:`.embeddings` (cached frozen stage-1 latents, balanced sampling). The task that runs it:
``gala_exp.eval.probe_task.probe``."""

from gala_exp.models.probe.module import (
    BLOCKS,
    METHODS,
    MotionProbe,
    MotionProbeModule,
    TargetNormalizer,
    probe_loss,
    streams_for,
)

__all__ = ["BLOCKS", "METHODS", "MotionProbe", "MotionProbeModule", "TargetNormalizer", "probe_loss", "streams_for"]
