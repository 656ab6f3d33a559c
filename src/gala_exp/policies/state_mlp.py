"""The state-MLP control: behaviour cloning of the demonstrations' action chunks from joint states (and, as the
privileged control, the can's and receptacle's positions) with a plain MLP — no image, no VLA, no bridge.

It answers one question the VLA's closed-loop number cannot: **how much of the demonstrations is learnable by
cloning at all**, on this protocol (16 actions executed per query, 720 steps)? A VLA that fits worse than this
control is limited by its fitting; a control that fails too says the data (no recovery, narrow demonstrations)
limits every cloned policy::

    python run.py experiment=state_control                        # trains on data/sim_demos -> <run>/state_mlp.pt
    python run.py experiment=eval evaluator=sim_mini policy=state_mlp policy.path=<run>/state_mlp.pt \
        evaluator.env.render=false evaluator.env.privileged=true evaluator.videos_per_task=0

Inputs: the commanded parts' joints (GR00T key order of :data:`PARTS`), a one-hot of the instruction (the tasks
the demonstrations name), and with ``privileged`` the 6-d ``observation.environment_state`` (the env's
``state.environment`` in closed loop). Target: the next ``horizon`` actions of those parts — relative to the current
joints when ``relative`` — flattened, each entry standardised with the training set's mean and std (per step of
the chunk and per joint). Loss: MSE. A chunk that runs past the episode's end repeats its last action (as the
stage-2 datamodule pads). The whole set sits in memory (57k frames: 25 MB).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gala_exp.contracts.gr00t import ACTION_HORIZON, LANGUAGE_KEY, PRIVILEGED_KEY, ObservationError, gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS, ENV_STATE_KEY
from gala_exp.policies.base import BasePolicy

__all__ = ["PARTS", "StateMLP", "StateMLPPolicy", "load_demo_chunks", "train_state_mlp"]

#: the commanded parts, in the order the inputs and targets concatenate them
PARTS: tuple[str, ...] = tuple(BODY_PARTS)


def _columns(modality: Mapping[str, Any] | None, group: str, parts: Sequence[str], root: Path) -> np.ndarray:
    spec = (modality or {}).get(group, {})
    missing = [p for p in parts if p not in spec]
    if missing:
        raise ValueError(f"{root}/meta/modality.json: {group} has no {missing} (it has {sorted(spec)}; the control "
                         "reads GR00T-layout datasets, as python run.py experiment=make_sim_demos writes them)")
    return np.concatenate([np.arange(int(spec[p]["start"]), int(spec[p]["end"])) for p in parts])


def load_demo_chunks(roots: Sequence[str | os.PathLike], *, parts: Sequence[str] = PARTS,
                     horizon: int = ACTION_HORIZON, relative: bool = True,
                     privileged: bool = True) -> dict[str, Any]:
    """Every frame of the LeRobot datasets under ``roots`` (read by :class:`~gala_exp.lerobot.reader.LeRobotSource`;
    the GR00T layout's ``meta/modality.json`` names the parts' columns) as (inputs, target chunk) pairs (module
    docstring).

    Returns ``x`` (N, F) float32, ``y`` (N, horizon * A) float32, ``episode`` (N,) int (a running index over all
    datasets), ``instructions`` (the one-hot's vocabulary, in first-seen order), ``dims`` {part: d}, and the
    settings the pairs were built with (``horizon``, ``relative``, ``privileged``)."""
    from gala_exp.lerobot.reader import LeRobotSource

    if not roots:
        raise ValueError("load_demo_chunks: no dataset roots")
    frames = []  # per episode: (state, action chunk, environment state or None, instruction)
    dims: dict[str, int] | None = None
    for root in roots:
        src = LeRobotSource(root, video_keys=[])
        sidx, aidx = _columns(src.modality, "state", parts, src.root), _columns(src.modality, "action", parts, src.root)
        d_root = {p: int(src.modality["state"][p]["end"]) - int(src.modality["state"][p]["start"]) for p in parts}
        if dims is not None and d_root != dims:
            raise ValueError(f"{src.root}: part widths {d_root} differ from the other datasets' {dims}")
        dims = d_root
        keys = ["observation.state", "action", "task_index"] + ([ENV_STATE_KEY] if privileged else [])
        for ep in src.episodes:
            n = ep.length
            try:
                d = src.get_frames(ep.episode_index, np.arange(n), keys)
            except KeyError as exc:
                extra = " (the privileged control needs the demonstrations' environment state)" if privileged else ""
                raise ValueError(f"{src.root}, episode {ep.episode_index}: {exc.args[0]}{extra}") from None
            s = d["observation.state"].reshape(n, -1)[:, sidx].astype(np.float32)
            a = d["action"].reshape(n, -1)[:, aidx].astype(np.float32)
            ti = np.unique(d["task_index"])
            if n == 0 or len(ti) != 1 or int(ti[0]) not in src.tasks:
                raise ValueError(f"{src.root}, episode {ep.episode_index}: expected frames of one task_index listed "
                                 f"in the dataset's tasks, got {ti.tolist()}")
            chunk = a[np.minimum(np.arange(n)[:, None] + np.arange(horizon)[None], n - 1)]
            if relative:
                chunk = chunk - s[:, None, :]
            env = d[ENV_STATE_KEY].astype(np.float32).reshape(n, -1) if privileged else None
            if not (np.isfinite(s).all() and np.isfinite(chunk).all() and (env is None or np.isfinite(env).all())):
                raise ValueError(f"{src.root}, episode {ep.episode_index}: non-finite state, action or environment "
                                 "state")
            frames.append((s, chunk, env, src.tasks[int(ti[0])]))
        src.close()
    vocab = list(dict.fromkeys(t for *_, t in frames))  # the instructions episodes carry, first seen first
    xs, ys, eps = [], [], []
    for i, (s, chunk, env, text) in enumerate(frames):
        onehot = np.zeros((len(s), len(vocab)), np.float32)
        onehot[:, vocab.index(text)] = 1.0
        xs.append(np.concatenate([s, onehot] + ([env] if env is not None else []), axis=1))
        ys.append(chunk.reshape(len(s), -1))
        eps.append(np.full(len(s), i))
    return {"x": np.concatenate(xs), "y": np.concatenate(ys), "episode": np.concatenate(eps),
            "instructions": vocab, "dims": dims, "horizon": int(horizon), "relative": bool(relative),
            "privileged": bool(privileged)}


class StateMLP(nn.Module):
    """An MLP on standardised inputs to standardised flattened chunks; the statistics and the settings ride along
    as buffers and :attr:`config` (one file restores it: :meth:`load`)."""

    def __init__(self, config: Mapping[str, Any]) -> None:
        super().__init__()
        self.config = dict(config)
        fi, fo, w, depth = (int(self.config[k]) for k in ("in_dim", "out_dim", "width", "depth"))
        layers: list[nn.Module] = []
        for i in range(depth):
            layers += [nn.Linear(fi if i == 0 else w, w), nn.GELU()]
        self.net = nn.Sequential(*layers, nn.Linear(w, fo))
        for name, dim in (("x_mean", fi), ("x_std", fi), ("y_mean", fo), ("y_std", fo)):
            self.register_buffer(name, torch.zeros(dim) if "mean" in name else torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Raw inputs (B, F) -> raw target chunks (B, horizon * A)."""
        return self.net((x - self.x_mean) / self.x_std) * self.y_std + self.y_mean

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
        torch.save({"config": self.config, "state_dict": self.state_dict()}, tmp)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> StateMLP:
        blob = torch.load(Path(path), map_location="cpu", weights_only=True)
        m = cls(blob["config"])
        m.load_state_dict(blob["state_dict"], strict=True)
        return m.eval()


def train_state_mlp(data: Mapping[str, Any], *, steps: int = 6000, batch_size: int = 256, lr: float = 1e-3,
                    width: int = 512, depth: int = 3, weight_decay: float = 1e-4, seed: int = 42,
                    min_std: float = 1e-3, progress: bool = True, log_every: int = 500) -> tuple[StateMLP, list]:
    """AdamW with cosine decay to 0 over ``steps`` on :func:`load_demo_chunks`'s pairs (whose settings the model
    records, so the policy undoes what the pairs did); returns the model (eval mode) and the loss curve
    ``[(step, standardised MSE of the batch)]`` at step 1, every ``log_every`` steps
    and at the last."""
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be >= 1, got {steps}, {batch_size}")
    x, y = torch.from_numpy(np.asarray(data["x"], np.float32)), torch.from_numpy(np.asarray(data["y"], np.float32))
    if len(x) != len(y) or len(x) == 0:
        raise ValueError(f"inputs and targets must be non-empty and match, got {len(x)} and {len(y)}")
    g = torch.Generator().manual_seed(int(seed))
    torch.manual_seed(int(seed))
    model = StateMLP({"in_dim": x.shape[1], "out_dim": y.shape[1], "width": width, "depth": depth,
                      "horizon": int(data["horizon"]), "relative": bool(data["relative"]),
                      "privileged": bool(data["privileged"]),
                      "parts": dict(data["dims"]), "instructions": list(data["instructions"])})
    with torch.no_grad():
        model.x_mean.copy_(x.mean(0)), model.x_std.copy_(x.std(0).clamp_min(min_std))
        model.y_mean.copy_(y.mean(0)), model.y_std.copy_(y.std(0).clamp_min(min_std))
    xn, yn = (x - model.x_mean) / model.x_std, (y - model.y_mean) / model.y_std
    opt = torch.optim.AdamW(model.net.parameters(), lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    curve = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc="state MLP", unit="step")
    model.train()
    for step in range(1, steps + 1):
        b = torch.randint(0, len(xn), (batch_size,), generator=g)
        loss = nn.functional.mse_loss(model.net(xn[b]), yn[b])
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite state-MLP loss at step {step}")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if step == 1 or step % log_every == 0 or step == steps:
            curve.append((step, float(loss.detach())))
            if bar is not None:
                bar.set_postfix(loss=f"{curve[-1][1]:.4f}")
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return model.eval(), curve


class StateMLPPolicy(BasePolicy):
    """A trained :class:`StateMLP` as a policy (module docstring): ``state.<part>`` (+ ``state.environment`` when
    privileged) and the instruction in, ``{"action.<part>": (horizon, d)}`` absolute joint targets out.

    Args:
        path: ``state_mlp.pt`` as ``experiment=state_control`` writes it.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.model = StateMLP.load(path)
        c = self.model.config
        self.parts = {str(k): int(v) for k, v in c["parts"].items()}
        self.horizon, self.relative, self.privileged = int(c["horizon"]), bool(c["relative"]), bool(c["privileged"])
        self.instructions = [str(t) for t in c["instructions"]]
        states = {**self.parts, **({PRIVILEGED_KEY.split(".", 1)[1]: int(c["in_dim"]) - sum(self.parts.values())
                                     - len(self.instructions)} if self.privileged else {})}
        self._modality = gr1_modality_config(self.parts, video_keys=(), horizon=self.horizon, state_parts=states)

    def get_modality_config(self) -> dict[str, Any]:
        return self._modality

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        s = np.concatenate([np.asarray(batch[f"state.{p}"], np.float64).reshape(size, -1) for p in self.parts], 1)
        texts = batch.get(LANGUAGE_KEY)
        if texts is None:
            raise ObservationError(f"the state-MLP control needs the instruction ({LANGUAGE_KEY})")
        onehot = np.zeros((size, len(self.instructions)))
        for i, t in enumerate(np.asarray(texts, dtype=object).ravel()[:size]):
            if str(t) not in self.instructions:
                raise ObservationError(f"instruction {str(t)!r} is not one the control was trained on "
                                       f"({self.instructions})")
            onehot[i, self.instructions.index(str(t))] = 1.0
        feats = [s, onehot]
        if self.privileged:
            if PRIVILEGED_KEY not in batch:
                raise ObservationError(f"the privileged control reads {PRIVILEGED_KEY}: evaluate with "
                                       "evaluator.env.privileged=true")
            feats.append(np.asarray(batch[PRIVILEGED_KEY], np.float64).reshape(size, -1))
        x = torch.from_numpy(np.concatenate(feats, 1).astype(np.float32))
        with torch.no_grad():
            y = self.model(x).double().numpy().reshape(size, self.horizon, -1)
        if self.relative:
            y = y + s[:, None, :]
        out, o = {}, 0
        for p, d in self.parts.items():
            out[f"action.{p}"] = y[:, :, o:o + d].astype(np.float32)
            o += d
        return out
