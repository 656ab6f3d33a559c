"""The `state_control` task (``python run.py experiment=state_control``): the state-MLP behaviour-cloning control
of :mod:`gala_exp.policies.state_mlp`, trained on the demonstrations; its closed loop runs through the usual
evaluator (``experiment=eval evaluator=sim_mini policy=state_mlp policy.path=<run>/state_mlp.pt ...``)."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

from gala_exp.contracts.gr00t import ACTION_HORIZON
from gala_exp.policies.state_mlp import load_demo_chunks, train_state_mlp

log = logging.getLogger(__name__)

__all__ = ["state_control"]


def state_control(cfg, *, roots: Sequence[str], out: str, privileged: bool = True, relative: bool = True,
                  horizon: int = ACTION_HORIZON, steps: int = 6000, batch_size: int = 256, lr: float = 1e-3,
                  width: int = 512, depth: int = 3, seed: int = 42, threads: int | None = None,
                  progress: bool = True) -> dict:
    """Load every frame of ``roots``, train, save ``out``; returns sizes, the loss curve's ends and the time."""
    import torch

    if threads:
        torch.set_num_threads(int(threads))
    t0 = time.time()
    data = load_demo_chunks(list(roots), horizon=horizon, relative=relative, privileged=privileged)
    t_load = time.time() - t0
    model, curve = train_state_mlp(data, steps=steps, batch_size=batch_size, lr=lr, width=width, depth=depth,
                                   seed=seed, progress=progress)
    model.save(out)
    log.info("wrote %s (%d frames, %d episodes, final loss %.4f)", out, len(data["x"]), int(data["episode"].max()) + 1,
             curve[-1][1])
    print(f"wrote {out}")
    return {"frames": len(data["x"]), "episodes": int(data["episode"].max()) + 1,
            "inputs": int(data["x"].shape[1]), "targets": int(data["y"].shape[1]),
            "loss_first": curve[0][1], "loss_final": curve[-1][1], "load_seconds": round(t_load, 2),
            "train_seconds": round(time.time() - t0 - t_load, 2), "model": str(out)}
