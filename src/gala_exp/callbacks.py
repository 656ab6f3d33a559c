"""Lightning callbacks of the framework: reconstruction pictures written as PNG and sent to the loggers, and the
post-fit checks a stage config chooses (``stage.callbacks``; stage 1: :class:`CollapseChecks`)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytorch_lightning as pl

log = logging.getLogger(__name__)


class ReconstructionFigure(pl.Callback):
    """After each validation, draw `pl_module.reconstruction_figure(batch)` for the first validation batch.

    Writes `<dirpath>/recon.png` (the latest) and `<dirpath>/recon/step<step>.png` (history), and hands the same
    figure to every logger that takes images (TensorBoard `add_figure`, W&B `log_image`). Only rank 0 draws.

    Each row of the picture names its sample's source and embodiment. The batch carries ids only, and models do not
    import the data package that owns the vocabularies, so the names come from here: `embodiment_names` /
    `source_names` when given, else the datamodule's (`trainer.datamodule.embodiment_names` / `.source_names`,
    position = id), else the picture shows the ids.
    """

    def __init__(self, dirpath: str | Path, *, keep_history: bool = True,
                 embodiment_names: Sequence[str] | None = None, source_names: Sequence[str] | None = None) -> None:
        self.dirpath = Path(dirpath)
        self.keep_history = keep_history
        self.embodiment_names = None if embodiment_names is None else tuple(embodiment_names)
        self.source_names = None if source_names is None else tuple(source_names)
        self._batch: Any = None

    def names(self, trainer) -> dict[str, tuple[str, ...] | None]:
        """The vocabularies that name the batch's ids: `embodiment_names`, `source_names` (None where unknown)."""
        datamodule = getattr(trainer, "datamodule", None)

        def vocabulary(given, attribute):
            found = given if given is not None else getattr(datamodule, attribute, None)
            return None if found is None else tuple(str(n) for n in found)

        return {"embodiment_names": vocabulary(self.embodiment_names, "embodiment_names"),
                "source_names": vocabulary(self.source_names, "source_names")}

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0) -> None:
        if batch_idx == 0 and dataloader_idx == 0 and trainer.is_global_zero:
            self._batch = batch

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if self._batch is None or trainer.sanity_checking or not trainer.is_global_zero:
            return
        if not hasattr(pl_module, "reconstruction_figure"):
            return
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        fig = pl_module.reconstruction_figure(self._batch, **self.names(trainer))
        self._batch = None
        step = trainer.global_step
        fig.suptitle(f"{fig._suptitle.get_text() + ' — ' if fig._suptitle else ''}step {step}", fontsize=9)
        self.dirpath.mkdir(parents=True, exist_ok=True)
        fig.savefig(self.dirpath / "recon.png", dpi=100)
        if self.keep_history:
            (self.dirpath / "recon").mkdir(exist_ok=True)
            fig.savefig(self.dirpath / "recon" / f"step{step:07d}.png", dpi=80)
        for logger in trainer.loggers:
            experiment = getattr(logger, "experiment", None)
            try:
                if hasattr(experiment, "add_figure"):  # TensorBoard
                    experiment.add_figure("val/reconstruction", fig, global_step=step, close=False)
                elif hasattr(logger, "log_image"):  # W&B
                    logger.log_image(key="val/reconstruction", images=[str(self.dirpath / "recon.png")], step=step)
            except Exception as exc:  # a logger failing to take a picture must not stop training
                log.warning("could not log the reconstruction figure to %s: %s", type(logger).__name__, exc)
        plt.close(fig)


class CollapseChecks(pl.Callback):
    """At the end of fit, log whether the latent carries the motion (:mod:`gala_exp.eval.collapse`).

    Judged from the validation diagnostics the run logged (``val/*`` of ``trainer.callback_metrics``); a run that
    did not validate (or logged non-finite diagnostics) gets a ``latent checks skipped: <why>`` line instead.
    Chosen by ``conf/stage/stage1.yaml``'s ``callbacks`` node: the checks are stage 1's, not every fit's.
    """

    def on_fit_end(self, trainer, pl_module) -> None:
        from gala_exp.eval.collapse import collapse_checks, format_checks

        metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
        try:
            checks = collapse_checks(metrics)
        except ValueError as exc:  # no diagnostics (no validation ran) or non-finite ones: say so, judge nothing
            log.info("latent checks skipped: %s", exc)
            return
        log.info("%s", format_checks(checks))
