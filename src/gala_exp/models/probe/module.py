"""The fine-grained motion probe (App. B, eq. 20-22; docs/design.md §9): an MLP on frozen post-quantisation latents.

::

    state (B, 21) ─ LN ─ Linear(21, 128) ─ GELU ───────────────────────────────┐
    visual X_v (B, 4, 128) ─ LN(128) ─ vec ─ Linear(512, 256) ─ GELU ──────────┤  concat (B, d_in)
    hand stream X_m (B, T_m, D_m) ─ LN(D_m) ─ vec ─ Linear(T_m D_m, 256) ─ GELU ┤      │
    ... one independent branch per stream (eq. 20) ─────────────────────────────┘      ▼
                    head: Linear(d_in, 256) ─ GELU ─ Dropout(0.1) ─ Linear(256, 18)  (eq. 21)  -> ŷ (standardised)

    y = [dp (0:3) | dr (3:6) | dq_finger (6:18)]   metres | rotation vector (rad) | rad (padded to 12)

Streams per method (:func:`streams_for`; App. B):

    gala               visual (4, 128); its one shared bimanual geometric latent (4, 128) fed to BOTH hand slots
                       ``left`` and ``right`` (*reading*: the same tensor twice, docs/design.md §9)
    gala_wo_pc         visual (4, 128) only
    opfa               GALA w/o PC's visual latent (4, 128), matched by sample id, + four (1, 1024) streams
                       ``left_start``, ``right_start``, ``left_goal``, ``right_goal``
    metis              visual (4, 128), ``left`` (4, 128), ``right`` (4, 128)
    native_kinematics  as metis

Targets are standardised per dimension with a mean and std computed on the valid training entries only
(:class:`TargetNormalizer`, buffers of the LightningModule, so a checkpoint carries them). The loss (eq. 22) sums
over the pos / rot / finger blocks a masked Smooth-L1 mean over that block's valid (sample, dimension) entries.
Test metrics are in physical units after de-standardisation: wrist position error (m, Euclidean norm), rotation
error (degrees, geodesic angle between exp(dr̂) and exp(dr)) and the finger block's mean absolute error over its
valid entries *per unit* (:data:`FINGER_METRICS`): ``finger_err_rad`` over revolute-joint slots only,
``finger_err_m`` over prismatic ones, ``gripper_err_opening`` over normalised gripper openings. A slot's unit is the
embodiment registry's ``native_units`` for the sample's embodiment (``finger_units``, handed in by the probe protocol;
never guessed). *Reading*: App. B computes "finger error over all samples with valid articulation targets"; averaging
a Robotiq opening in [0, 1] with hand angles in rad would give a number in no unit, so each unit gets its own.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pytorch_lightning as pl
import torch
from torch import Tensor, nn
from torch.nn import functional as F
from torchmetrics import Metric

from gala_exp.models import methods
from gala_exp.batch import FRAMES, SIDES
from gala_exp.geometry.rotations import geodesic_angle, rotvec_to_matrix

__all__ = [
    "BLOCKS",
    "FINGER_METRICS",
    "FINGER_UNITS",
    "MotionProbe",
    "MotionProbeModule",
    "StreamBranch",
    "TargetNormalizer",
    "block_sums",
    "entry_mask",
    "finger_unit_codes",
    "motion_error_sums",
    "probe_loss",
    "streams_for",
]

#: Target blocks of y (18,): wrist translation, wrist rotation vector, finger articulation (up to 12 dims).
BLOCKS: dict[str, slice] = {"pos": slice(0, 3), "rot": slice(3, 6), "finger": slice(6, 18)}
TARGET_DIM = 18
STATE_DIM = 21
#: OPFA's four per-frame, per-hand streams: left_start, right_start, left_goal, right_goal.
OPFA_STREAMS = tuple(f"{side}_{frame}" for frame in FRAMES for side in SIDES)
#: The units a finger slot may have: the embodiment registry's ``NATIVE_UNITS`` ("rad" revolute joint angle, "m"
#: prismatic joint position, "opening" normalised gripper command in [0, 1]); models import no embodiment code, so a
#: test checks the two agree.
FINGER_UNITS = ("rad", "m", "opening")
#: The test metric of each finger unit: one mean absolute error per unit, never one across units.
FINGER_METRICS = {"rad": "finger_err_rad", "m": "finger_err_m", "opening": "gripper_err_opening"}


def streams_for(method: str, *, num_tokens: int = 4, dim: int = 128, opfa_dim: int = 1024
                ) -> dict[str, tuple[int, int]]:
    """The probe's input streams for ``method``: ``{name: (T_m, D_m)}`` in concatenation order (after the state).

    Args:
        method: a registered method (:mod:`gala_exp.models.methods`); its ``streams`` layout decides the inputs.
        num_tokens, dim: the visual and hand latents' token count and width (App. B: 4 x 128).
        opfa_dim: the width of one OPFA post-quantisation embedding (App. B: 1024).
    """
    if method not in methods.names():
        raise ValueError(f"unknown probe method {method!r}; choose one of {methods.names()}")
    layout = methods.get(method).streams
    streams = {"visual": (num_tokens, dim)}  # its own visual latent, or its partner's
    if layout == "per_frame":
        streams.update({name: (1, opfa_dim) for name in OPFA_STREAMS})
    elif layout in ("shared", "per_hand"):  # a shared latent goes to both hand slots, the same tensor twice
        streams.update({name: (num_tokens, dim) for name in SIDES})
    return streams


class StreamBranch(nn.Module):
    """Eq. 20: ``h = GELU(W vec(LN(X)))``.  X: (B, T, D) -> h: (B, out_dim); LN over D, then flatten T x D."""

    def __init__(self, num_tokens: int, dim: int, out_dim: int = 256) -> None:
        super().__init__()
        self.shape = (int(num_tokens), int(dim))
        self.norm = nn.LayerNorm(dim)
        self.proj = nn.Linear(num_tokens * dim, out_dim)

    def forward(self, x: Tensor) -> Tensor:
        if x.ndim != 3 or tuple(x.shape[1:]) != self.shape:
            raise ValueError(f"stream must be (B, {self.shape[0]}, {self.shape[1]}), got {tuple(x.shape)}")
        return F.gelu(self.proj(self.norm(x).flatten(1)))


class MotionProbe(nn.Module):
    """App. B's probe network (eq. 20-21); predicts the *standardised* 18-d target.

    Args:
        stream_shapes: ``{name: (T_m, D_m)}``, e.g. :func:`streams_for`; concatenated in this order after the state.
        state_dim: the current state's width (App. B: 21).
        branch_dim: width of each stream branch (256). state_hidden: the state branch's width (128).
        head_hidden: the head's hidden width (256). out_dim: the target's width (18). dropout: in the head (0.1).

    ``forward(state (B, state_dim), streams {name: (B, T_m, D_m)}) -> (B, out_dim)``.
    """

    def __init__(self, stream_shapes: Mapping[str, Sequence[int]], state_dim: int = STATE_DIM, branch_dim: int = 256,
                 state_hidden: int = 128, head_hidden: int = 256, out_dim: int = TARGET_DIM,
                 dropout: float = 0.1) -> None:
        super().__init__()
        shapes = {str(k): tuple(int(s) for s in v) for k, v in stream_shapes.items()}
        for name, shape in shapes.items():
            if len(shape) != 2 or min(shape) < 1:
                raise ValueError(f"stream {name!r}: shape must be (T_m, D_m) with positive sizes, got {shape}")
        self.stream_shapes = shapes
        self.state_dim = int(state_dim)
        self.branches = nn.ModuleDict({n: StreamBranch(t, d, branch_dim) for n, (t, d) in shapes.items()})
        self.state_encoder = nn.Sequential(nn.LayerNorm(state_dim), nn.Linear(state_dim, state_hidden), nn.GELU())
        self.d_in = state_hidden + branch_dim * len(shapes)
        self.head = nn.Sequential(nn.Linear(self.d_in, head_hidden), nn.GELU(), nn.Dropout(dropout),
                                  nn.Linear(head_hidden, out_dim))

    def forward(self, state: Tensor, streams: Mapping[str, Tensor]) -> Tensor:
        missing = [n for n in self.branches if n not in streams]
        if missing:
            raise KeyError(f"MotionProbe: missing input stream(s) {missing}; expects {list(self.branches)}")
        if state.ndim != 2 or state.shape[1] != self.state_dim:
            raise ValueError(f"state must be (B, {self.state_dim}), got {tuple(state.shape)}")
        h = [self.state_encoder(state)] + [branch(streams[n]) for n, branch in self.branches.items()]
        return self.head(torch.cat(h, dim=-1))


# ---------------------------------------------------------------------------------------------------- targets
def entry_mask(motion_mask: Tensor, motion_dim_mask: Tensor | None = None) -> Tensor:
    """Per-entry validity (B, 18) bool: the block mask (B, 3) spread over its dims, AND the per-dim mask (B, 18).

    A missing ``motion_dim_mask`` means every dim of a valid block counts.
    """
    if motion_mask.ndim != 2 or motion_mask.shape[1] != len(BLOCKS):
        raise ValueError(f"motion_mask must be (B, {len(BLOCKS)}), got {tuple(motion_mask.shape)}")
    widths = torch.tensor([s.stop - s.start for s in BLOCKS.values()], device=motion_mask.device)
    m = motion_mask.bool().repeat_interleave(widths, dim=1)
    if motion_dim_mask is not None:
        if motion_dim_mask.shape != m.shape:
            raise ValueError(f"motion_dim_mask must be {tuple(m.shape)}, got {tuple(motion_dim_mask.shape)}")
        m = m & motion_dim_mask.bool()
    return m


class TargetNormalizer(nn.Module):
    """Per-dimension standardisation ``ỹ = (y - mean) / std`` with statistics of valid training entries only.

    Buffers (carried by the state dict): ``mean`` (D,), ``std`` (D,), ``count`` (D,) valid entries used.
    *Reading*: std is the population std (ddof = 0); a dimension with no valid entry, or with std < ``min_std``,
    keeps mean 0 / std 1 there (nothing to standardise, and no division by ~0).
    """

    def __init__(self, dim: int = TARGET_DIM, min_std: float = 1e-6) -> None:
        super().__init__()
        self.min_std = float(min_std)
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.register_buffer("count", torch.zeros(dim, dtype=torch.long))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def fit(self, targets: Tensor, mask: Tensor) -> "TargetNormalizer":
        """targets (N, D) float, mask (N, D) bool (:func:`entry_mask`) — statistics over the masked entries."""
        if targets.shape != mask.shape or targets.ndim != 2 or targets.shape[1] != self.mean.shape[0]:
            raise ValueError(f"targets and mask must both be (N, {self.mean.shape[0]}), got "
                             f"{tuple(targets.shape)} and {tuple(mask.shape)}")
        y = targets.double()
        m = mask.bool()
        if not bool(torch.isfinite(y[m]).all()):
            raise ValueError("non-finite values among the valid training targets")
        n = m.sum(0)
        mean = torch.where(m, y, torch.zeros_like(y)).sum(0) / n.clamp_min(1)
        var = torch.where(m, (y - mean) ** 2, torch.zeros_like(y)).sum(0) / n.clamp_min(1)
        std = var.sqrt()
        usable = (n > 0) & (std >= self.min_std)
        self.mean.copy_(torch.where(n > 0, mean, torch.zeros_like(mean)).to(self.mean))
        self.std.copy_(torch.where(usable, std, torch.ones_like(std)).to(self.std))
        self.count.copy_(n)
        self.fitted.fill_(True)
        return self

    def normalize(self, y: Tensor) -> Tensor:
        return (y - self.mean) / self.std

    def denormalize(self, y: Tensor) -> Tensor:
        return y * self.std + self.mean


# ---------------------------------------------------------------------------------------------------- loss (eq. 22)
def block_sums(pred: Tensor, target: Tensor, mask: Tensor, beta: float = 1.0) -> tuple[Tensor, Tensor]:
    """Per block b: (sum of m * SmoothL1(pred, target) over the block's entries, number of valid entries).

    pred, target: (B, 18) standardised; mask: (B, 18) bool.  Returns two (3,) tensors in BLOCKS order.
    """
    pred = pred.float()
    # Masked entries may hold anything (even NaN): give them zero error and zero gradient, not 0 * NaN.
    target = torch.where(mask, target.float(), pred.detach())
    err = F.smooth_l1_loss(pred, target, reduction="none", beta=beta)
    err = torch.where(mask, err, torch.zeros_like(err))
    num = torch.stack([err[:, s].sum() for s in BLOCKS.values()])
    den = torch.stack([mask[:, s].sum() for s in BLOCKS.values()]).to(num)
    return num, den


def probe_loss(pred: Tensor, target: Tensor, mask: Tensor, beta: float = 1.0) -> tuple[Tensor, dict[str, Tensor]]:
    """Eq. 22: ``sum_b  sum_i m_ib SmoothL1(ŷ_ib, ỹ_ib) / sum_i m_ib``; a block with no valid entry adds 0.

    *Reading*: within a block the Smooth-L1 (``beta``, torch's default 1) is averaged over the valid (sample,
    dimension) entries, so a finger block with 1 valid dim (a gripper) and one with 12 weigh per entry.
    pred, target: (B, 18) standardised; mask: (B, 18) bool.  Returns (loss, {block: its term}).
    """
    num, den = block_sums(pred, target, mask, beta)
    terms = num / den.clamp_min(1.0)  # den == 0 -> num == 0 -> term 0, never NaN
    return terms.sum(), dict(zip(BLOCKS, terms.unbind()))


# ---------------------------------------------------------------------------------------------------- metrics
def finger_unit_codes(finger_units: Sequence[Sequence[str | None]]) -> Tensor:
    """Per embodiment id, the unit of each finger slot as an index into :data:`FINGER_UNITS` (-1: the slot never
    holds a value). ``finger_units[e]``: 12 units or None (``gala_exp.data.motion.finger_slot_units``). -> (V, 12)."""
    width = BLOCKS["finger"].stop - BLOCKS["finger"].start
    rows = []
    for e, units in enumerate(finger_units):
        units = list(units)
        if len(units) != width:
            raise ValueError(f"finger_units[{e}] must give {width} slot units, got {len(units)}: {units}")
        bad = [u for u in units if u is not None and u not in FINGER_UNITS]
        if bad:
            raise ValueError(f"finger_units[{e}]: unknown unit(s) {bad}; known: {FINGER_UNITS}")
        rows.append([-1 if u is None else FINGER_UNITS.index(u) for u in units])
    return torch.tensor(rows, dtype=torch.int64).reshape(len(rows), width)


def motion_error_sums(pred: Tensor, target: Tensor, mask: Tensor, finger_units: Tensor | None = None
                      ) -> dict[str, Tensor]:
    """Physical-unit error sums over a batch (pred, target: (B, 18) de-standardised; mask: (B, 18) bool).

    - position: over samples whose 3 position dims are valid, the Euclidean norm of the dp error (m);
    - rotation: over samples whose 3 rotation dims are valid, the geodesic angle between exp(dr̂) and exp(dr) (deg);
    - finger, per unit u of :data:`FINGER_UNITS`: over every valid finger entry whose slot has unit u, the absolute
      error (in u). ``finger_units`` (B, 12) int64: each entry's unit as an index into FINGER_UNITS, -1 for none
      (:func:`finger_unit_codes` of the sample's embodiment). A valid finger entry without a unit is an error.

    Returns 0-d float64 tensors ``pos_sum, pos_n, rot_sum, rot_n`` and, per unit u, ``finger_sum_<u>``,
    ``finger_n_<u>`` (entries) and ``finger_rows_<u>`` (samples with at least one such entry).
    """
    p, r, f = BLOCKS["pos"], BLOCKS["rot"], BLOCKS["finger"]
    pred, target = pred.double(), target.double()
    pos_ok, rot_ok, fin_ok = mask[:, p].all(1), mask[:, r].all(1), mask[:, f].bool()
    if finger_units is None:
        if bool(fin_ok.any()):
            raise ValueError("motion_error_sums: valid finger entries but no finger_units: the unit of each slot "
                             "(the embodiment registry's native_units) decides which error it enters")
        finger_units = torch.full_like(fin_ok, -1, dtype=torch.int64)
    if finger_units.shape != fin_ok.shape:
        raise ValueError(f"finger_units must be {tuple(fin_ok.shape)}, got {tuple(finger_units.shape)}")
    finger_units = finger_units.to(fin_ok.device)
    unitless = fin_ok & (finger_units < 0)
    if bool(unitless.any()):
        rows = unitless.any(1).nonzero().flatten().tolist()
        raise ValueError(f"motion_error_sums: rows {rows[:5]} have valid finger entries in slots without a unit "
                         "(their embodiment declares fewer native dims): the targets and finger_units disagree")
    pos_err = torch.linalg.vector_norm(pred[:, p] - target[:, p], dim=1)
    zero = torch.zeros_like(pos_err)
    rot_err = torch.rad2deg(geodesic_angle(rotvec_to_matrix(pred[:, r]), rotvec_to_matrix(target[:, r])))
    fin_err = (pred[:, f] - target[:, f]).abs()
    out = {
        "pos_sum": torch.where(pos_ok, pos_err, zero).sum(), "pos_n": pos_ok.sum().double(),
        "rot_sum": torch.where(rot_ok, rot_err, zero).sum(), "rot_n": rot_ok.sum().double(),
    }
    for code, unit in enumerate(FINGER_UNITS):
        ok = fin_ok & (finger_units == code)
        out[f"finger_sum_{unit}"] = torch.where(ok, fin_err, torch.zeros_like(fin_err)).sum()
        out[f"finger_n_{unit}"] = ok.sum().double()
        out[f"finger_rows_{unit}"] = ok.any(1).sum().double()
    return out


class _Sums(Metric):
    """Named float64 sums reduced across processes (DDP-correct epoch totals)."""

    full_state_update = False

    def __init__(self, names: Sequence[str], shape: tuple[int, ...] = ()) -> None:
        super().__init__()
        self.names = tuple(names)
        for n in self.names:
            self.add_state(n, default=torch.zeros(shape, dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, **values: Tensor) -> None:
        for n in self.names:
            setattr(self, n, getattr(self, n) + values[n].detach().to(torch.float64))

    def compute(self) -> dict[str, Tensor]:
        return {n: getattr(self, n) for n in self.names}


_ERROR_SUMS = ("pos_sum", "pos_n", "rot_sum", "rot_n",
               *(f"finger_{k}_{u}" for u in FINGER_UNITS for k in ("sum", "n", "rows")))


# ---------------------------------------------------------------------------------------------------- Lightning
class MotionProbeModule(pl.LightningModule):
    """Trains :class:`MotionProbe` on cached embeddings (App. B protocol; hyper-parameters from conf/probe/app_b.yaml).

    Batches (from ``gala_exp.eval.probe_cache.CachedEmbeddings``)::

        streams          {name: (B, T_m, D_m) float32}    as ``stream_shapes``
        state            (B, 21) float32, state_mask (B, 21) bool   (invalid entries are zeroed here)
        motion_target    (B, 18) float32 physical units, motion_mask (B, 3) bool, motion_dim_mask (B, 18) bool

        embodiment       (B,) int64, the embodiment id (test batches with a valid finger entry need it)

    ``finger_units``: per embodiment id (the data's vocabulary order), the unit of each of the 12 finger slots or None
    (``gala_exp.data.motion.finger_slot_units`` of the registry's ``native_units``; the probe protocol passes it).
    Without it, a test batch with a valid finger entry is an error: no unit is guessed.

    Call :meth:`fit_normalizer` on the training targets before ``Trainer.fit`` (an unfitted normaliser is an
    error). Logged: ``train/loss``, ``val/loss`` (eq. 22 over the whole validation set, from epoch sums, so it does
    not depend on how the set is batched) and its block terms; test: ``test/pos_err_m``, ``test/rot_err_deg`` (present
    only when the test split has a wrist entry; ``n_test_wrist`` always), per finger unit its :data:`FINGER_METRICS`
    error (``finger_err_rad``: revolute joints only; ``gripper_err_opening``; ``finger_err_m``), present only when the
    test split has an entry of that unit, and the counts behind each (``n_test_finger_entries_<unit>``,
    ``n_test_finger_samples_<unit>``, always present), also kept in :attr:`test_results`.
    """

    def __init__(self, stream_shapes: Mapping[str, Sequence[int]], method: str | None = None,
                 state_dim: int = STATE_DIM, branch_dim: int = 256, state_hidden: int = 128, head_hidden: int = 256,
                 out_dim: int = TARGET_DIM, dropout: float = 0.1, lr: float = 1e-3, weight_decay: float = 1e-4,
                 smooth_l1_beta: float = 1.0, finger_units: Sequence[Sequence[str | None]] | None = None) -> None:
        super().__init__()
        if out_dim != TARGET_DIM:
            raise ValueError(f"out_dim must be {TARGET_DIM} (the pos/rot/finger blocks of App. B), got {out_dim}")
        stream_shapes = {str(k): [int(s) for s in v] for k, v in stream_shapes.items()}
        if finger_units is not None:
            finger_units = [[None if u is None else str(u) for u in row] for row in finger_units]
        self.save_hyperparameters({
            "stream_shapes": stream_shapes, "method": method, "state_dim": state_dim, "branch_dim": branch_dim,
            "state_hidden": state_hidden, "head_hidden": head_hidden, "out_dim": out_dim, "dropout": dropout,
            "lr": lr, "weight_decay": weight_decay, "smooth_l1_beta": smooth_l1_beta, "finger_units": finger_units,
        })
        self.probe = MotionProbe(stream_shapes, state_dim, branch_dim, state_hidden, head_hidden, out_dim, dropout)
        self.normalizer = TargetNormalizer(out_dim)
        self.lr, self.weight_decay, self.beta = float(lr), float(weight_decay), float(smooth_l1_beta)
        self.val_sums = _Sums(("num", "den"), shape=(len(BLOCKS),))
        self.test_sums = _Sums((*_ERROR_SUMS, "n"))
        self.test_results: dict[str, float] = {}
        # (V, 12) unit index per embodiment id and finger slot; a hyper-parameter, so not in the state dict
        codes = finger_unit_codes(finger_units) if finger_units is not None else None
        self.register_buffer("finger_unit_codes", codes, persistent=False)

    def fit_normalizer(self, motion_target: Tensor, motion_mask: Tensor, motion_dim_mask: Tensor | None) -> None:
        """Standardisation statistics from the training split's valid entries: (N, 18), (N, 3), (N, 18)."""
        self.normalizer.fit(motion_target, entry_mask(motion_mask, motion_dim_mask))

    def forward(self, state: Tensor, streams: Mapping[str, Tensor], state_mask: Tensor | None = None) -> Tensor:
        """-> (B, 18) prediction in physical units."""
        return self.normalizer.denormalize(self._predict(state, streams, state_mask))

    def _predict(self, state: Tensor, streams: Mapping[str, Tensor], state_mask: Tensor | None) -> Tensor:
        if state_mask is not None:
            state = torch.where(state_mask.bool(), state, torch.zeros_like(state))
        return self.probe(state, streams)

    def _pass(self, batch: Mapping[str, Any]) -> tuple[Tensor, Tensor, Tensor]:
        if not bool(self.normalizer.fitted):
            raise RuntimeError("MotionProbeModule: call fit_normalizer(...) on the training targets first")
        mask = entry_mask(batch["motion_mask"], batch.get("motion_dim_mask"))
        target = self.normalizer.normalize(batch["motion_target"])
        pred = self._predict(batch["state"], batch["streams"], batch.get("state_mask"))
        return pred, target, mask

    def training_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        pred, target, mask = self._pass(batch)
        loss, terms = probe_loss(pred, target, mask, self.beta)
        B = pred.shape[0]
        self.log("train/loss", loss, on_step=True, on_epoch=True, prog_bar=True, batch_size=B)
        self.log_dict({f"train/loss_{k}": v for k, v in terms.items()}, on_step=False, on_epoch=True, batch_size=B)
        return loss

    def validation_step(self, batch: Mapping[str, Any], batch_idx: int) -> None:
        pred, target, mask = self._pass(batch)
        num, den = block_sums(pred, target, mask, self.beta)
        self.val_sums.update(num=num, den=den)

    def on_validation_epoch_end(self) -> None:
        s = self.val_sums.compute()
        terms = (s["num"] / s["den"].clamp_min(1.0)).float()
        self.log("val/loss", terms.sum(), prog_bar=True)
        self.log_dict({f"val/loss_{k}": v for k, v in zip(BLOCKS, terms.unbind())})
        self.val_sums.reset()

    def batch_finger_units(self, batch: Mapping[str, Any]) -> Tensor | None:
        """(B, 12) int64 unit index of each finger entry of ``batch`` (by its ``embodiment`` ids), or None when the
        module has no ``finger_units``."""
        if self.finger_unit_codes is None:
            return None
        if "embodiment" not in batch:
            raise KeyError("MotionProbeModule: test batches need the 'embodiment' ids, whose registry native_units "
                           "give each finger slot's unit")
        ids = batch["embodiment"].to(self.finger_unit_codes.device).long()
        V = self.finger_unit_codes.shape[0]
        if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= V):
            raise ValueError(f"embodiment ids {sorted(set(ids.tolist()))} outside the {V} of finger_units")
        return self.finger_unit_codes[ids]

    def test_step(self, batch: Mapping[str, Any], batch_idx: int) -> None:
        pred, _, mask = self._pass(batch)
        sums = motion_error_sums(self.normalizer.denormalize(pred), batch["motion_target"], mask,
                                 self.batch_finger_units(batch))
        self.test_sums.update(**sums, n=pred.new_tensor(float(pred.shape[0])))

    def on_test_epoch_end(self) -> None:
        s = self.test_sums.compute()
        results: dict[str, Any] = {}
        # A split without a wrist entry (e.g. grippers scored on their opening only) has no wrist error at all:
        # absent, like a finger unit without entries, so that no NaN reaches metrics.json or a table's mean.
        if float(s["pos_n"]) > 0:
            results["pos_err_m"] = float(s["pos_sum"] / s["pos_n"])
        if float(s["rot_n"]) > 0:
            results["rot_err_deg"] = float(s["rot_sum"] / s["rot_n"])
        for unit in FINGER_UNITS:  # a unit without a test entry has no error at all: absent, not NaN, not 0
            if float(s[f"finger_n_{unit}"]) > 0:
                results[FINGER_METRICS[unit]] = float(s[f"finger_sum_{unit}"] / s[f"finger_n_{unit}"])
        results.update({"n_test": int(s["n"]), "n_test_wrist": int(s["pos_n"])})
        for unit in FINGER_UNITS:
            results[f"n_test_finger_entries_{unit}"] = int(s[f"finger_n_{unit}"])
            results[f"n_test_finger_samples_{unit}"] = int(s[f"finger_rows_{unit}"])
        self.test_results = results
        self.log_dict({f"test/{k}": float(v) for k, v in self.test_results.items()})
        self.test_sums.reset()

    def configure_optimizers(self) -> torch.optim.Optimizer:
        # App. B: AdamW, lr 1e-3, weight decay 1e-4 (on every parameter; the appendix names no exclusions).
        return torch.optim.AdamW(self.probe.parameters(), lr=self.lr, weight_decay=self.weight_decay)
