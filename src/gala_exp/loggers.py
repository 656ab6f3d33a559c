"""Loggers: Lightning's CSV logger, made safe for resuming into the same run directory.

Lightning's ``CSVLogger`` deletes an existing ``metrics.csv`` when its writer starts, so ``ckpt_path=last`` (which
resumes in the run's own directory) lost every row logged before the resume. :class:`ResumableCSVLogger` keeps
them: the rows of steps before the first step the new run logs are kept, and rows of that step and later (logged
by the interrupted run after its last checkpoint, and logged again now) are replaced. A fresh run logs from step 0
and so starts a fresh file, as Lightning's does.
"""

from __future__ import annotations

import csv
from typing import Any

from lightning_fabric.loggers.csv_logs import _ExperimentWriter
from lightning_fabric.loggers.logger import rank_zero_experiment
from pytorch_lightning.loggers import CSVLogger
from pytorch_lightning.loggers.csv_logs import ExperimentWriter

__all__ = ["ResumableCSVLogger"]


class _ResumableWriter(ExperimentWriter):
    def __init__(self, log_dir: str) -> None:
        self._kept: list[dict[str, str]] | None = None
        self._kept_keys: list[str] = []
        self._trimmed = False
        super().__init__(log_dir)

    def _check_log_dir_exists(self) -> None:  # Lightning's deletes metrics.csv here
        if self._fs.isfile(self.metrics_file_path):
            with self._fs.open(self.metrics_file_path, "r", newline="") as f:
                reader = csv.DictReader(f)
                self._kept = list(reader)
                self._kept_keys = list(reader.fieldnames or [])

    def save(self) -> None:
        if self.metrics and not self._trimmed:
            self._trimmed = True
            if self._kept is not None:
                first = min(int(m["step"]) for m in self.metrics)
                rows = [r for r in self._kept if r.get("step") not in (None, "") and int(float(r["step"])) < first]
                self.metrics_keys = sorted(set(self._kept_keys) | set().union(*self.metrics))
                with self._fs.open(self.metrics_file_path, "w", newline="") as f:
                    writer = csv.DictWriter(f, fieldnames=self.metrics_keys)
                    writer.writeheader()
                    writer.writerows(rows)
                self._kept = None
        _ExperimentWriter.save(self)


class ResumableCSVLogger(CSVLogger):
    """``pytorch_lightning.loggers.CSVLogger`` (same arguments) that keeps the rows before a resume."""

    @property
    @rank_zero_experiment
    def experiment(self) -> Any:
        if self._experiment is None:
            self._fs.makedirs(self.root_dir, exist_ok=True)
            self._experiment = _ResumableWriter(log_dir=self.log_dir)
        return self._experiment
