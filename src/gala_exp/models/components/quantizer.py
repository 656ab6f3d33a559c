"""Vector quantiser (VQ-VAE) with straight-through gradients, masking and dead-code restart.

For encoder outputs z and their nearest codes e = E[argmin_k |z - E_k|]::

    loss = |sg[z] - e|^2 + beta |z - sg[e]|^2          (codebook term + commitment term, mean over channels)
    quantized = z + sg[e - z]                           (straight-through: the forward value is e, d/dz is identity)

With ``ema=True`` the codebook is not learned by gradient but as an exponential moving average of the encoder
outputs assigned to each code (VQ-VAE-2), and the loss is the commitment term alone.

Code lookup space (Improved VQGAN, Yu et al. 2021; both off by default, the paper's plain VQ-VAE):

- ``lookup_dim`` L < D: factorised codes. z is projected to L by a learned linear map, quantised there against a
  (K, L) codebook, and the straight-through code is projected back to D. Losses, restarts and EMA live in the
  L-dimensional space.
- ``cosine``: z (projected, if factorised) and the codes are l2-normalised before the lookup and the losses, so the
  nearest code is the one of largest cosine similarity and the loss is ``|ẑ - ê|^2 = 2 - 2 cos``. A latent that is
  mostly a sample-independent offset cannot then sit close to one code by shrinking its variation's scale.

Code-usage regulariser (off by default, not in the paper): with ``entropy_weight`` w > 0 and soft assignments
p_i = softmax(-|z_i - E_k|^2 / tau) over the codes (gradient into z only), every valid vector's loss gains
``w * (H(p_i) - H(mean_j p_j))``, the mean over the valid vectors of the call: confident per-vector assignments and
a spread-out batch usage (the entropy loss of MAGVIT / MaskGIT-style tokenisers). Why: a collapsed encoder puts
every latent on one code, and the nearest-code losses alone never push it off.

Masked inputs (e.g. the latent of a sample without a valid hand) are excluded from the loss, the statistics and the
codebook updates; their output is zero and their index -1.

Dead-code restart: a code that no valid input chose for ``dead_code_threshold`` consecutive updates is
re-initialised from encoder outputs of the current batch (training only; never in ``encode``/eval). With
``init_from_data`` the first update initialises every code that way (data-dependent initialisation). Under
torch.distributed, usage counts and EMA sums are all-reduced so every rank sees the same dead codes, and the
replacement vectors are drawn on rank 0 and broadcast, so the codebooks stay identical across ranks. The optimiser
state of a restarted code is not reset (its moments decay within a few steps). The replacement rows are drawn
from the quantiser's own generator, whose state the LatentActionModule writes into every checkpoint, so a resumed
run restarts the same codes with the same rows as an uninterrupted one.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["QuantizerOutput", "VectorQuantizer", "perplexity"]


class QuantizerOutput(NamedTuple):
    """``quantized`` (..., D) straight-through codes, zero where masked; ``indices`` (...) int64, -1 where masked;
    ``loss`` scalar (``reduction="mean"``) or (...) per vector, zero where masked; ``stats`` 0-d tensors
    ``perplexity``, ``used_codes``, ``dead_codes``, ``restarted``."""

    quantized: Tensor
    indices: Tensor
    loss: Tensor
    stats: dict[str, Tensor]


def perplexity(counts: Tensor) -> Tensor:
    """exp(entropy) of the code-usage distribution ``counts (K,)``; 0 when nothing was counted."""
    total = counts.sum()
    p = counts / total.clamp_min(1e-12)
    entropy = -(p * torch.log(p.clamp_min(1e-12))).sum()  # 0 log 0 = 0
    return torch.where(total > 0, entropy.exp(), torch.zeros_like(entropy))


def _distributed() -> bool:
    return dist.is_available() and dist.is_initialized()


class VectorQuantizer(nn.Module):
    """Nearest-code vector quantiser over the last dimension.

    Args:
        num_codes: K (Table VI: 16 visual, 8 geometric).
        dim: D (Table VI: 128).
        commitment: beta (Table VI: 0.25).
        dead_code_threshold: consecutive updates without use after which a code is restarted.
        restart: enable dead-code restart.
        ema: learn the codebook by EMA instead of by gradient.
        ema_decay: EMA decay.
        init_from_data: initialise all codes from the first training batch.
        eps: Laplace smoothing of the EMA cluster sizes.
        lookup_dim: L, the dimension codes are looked up in (None or ``dim``: no projection, the paper's VQ).
        cosine: l2-normalise inputs and codes before the lookup (cosine-similarity codes).
        entropy_weight, entropy_temperature: the code-usage regulariser's w (0: off) and tau.

    ``forward(z (..., D), mask (...) bool | None, *, update=None, reduction="mean") -> QuantizerOutput``;
    ``update`` (default ``self.training``) enables usage tracking, restarts and EMA updates.
    """

    def __init__(
        self,
        num_codes: int,
        dim: int,
        commitment: float = 0.25,
        dead_code_threshold: int = 100,
        restart: bool = True,
        ema: bool = False,
        ema_decay: float = 0.99,
        init_from_data: bool = True,
        eps: float = 1e-5,
        lookup_dim: int | None = None,
        cosine: bool = False,
        entropy_weight: float = 0.0,
        entropy_temperature: float = 0.1,
    ) -> None:
        super().__init__()
        if entropy_weight < 0 or entropy_temperature <= 0:
            raise ValueError(f"entropy_weight must be >= 0 and entropy_temperature > 0, got {entropy_weight}, "
                             f"{entropy_temperature}")
        self.entropy_weight, self.entropy_temperature = float(entropy_weight), float(entropy_temperature)
        if num_codes < 1 or dim < 1:
            raise ValueError(f"num_codes and dim must be positive, got {num_codes}, {dim}")
        if dead_code_threshold < 1:
            raise ValueError(f"dead_code_threshold must be >= 1, got {dead_code_threshold}")
        lookup_dim = dim if lookup_dim is None else int(lookup_dim)
        if not 1 <= lookup_dim <= dim:
            raise ValueError(f"lookup_dim must lie in 1..dim={dim}, got {lookup_dim}")
        self.num_codes, self.dim, self.lookup_dim, self.cosine = num_codes, dim, lookup_dim, bool(cosine)
        # Factorised codes: learned projections into and out of the lookup space.
        self.in_proj = nn.Linear(dim, lookup_dim) if lookup_dim != dim else None
        self.out_proj = nn.Linear(lookup_dim, dim) if lookup_dim != dim else None
        self.commitment = float(commitment)
        self.dead_code_threshold = dead_code_threshold
        self.restart, self.ema, self.ema_decay, self.eps = restart, ema, ema_decay, eps
        init = torch.empty(num_codes, lookup_dim).uniform_(-1.0 / num_codes, 1.0 / num_codes)
        if ema:
            self.register_buffer("codebook", init)
            self.register_buffer("ema_count", torch.ones(num_codes))
            self.register_buffer("ema_sum", init.clone())
        else:
            self.codebook = nn.Parameter(init)
        self.register_buffer("steps_since_used", torch.zeros(num_codes, dtype=torch.long))
        self.register_buffer("initialized", torch.tensor(not init_from_data))
        self._generator: torch.Generator | None = None  # restart draws; seeded at the first draw (rng_state)

    def extra_repr(self) -> str:
        return (f"num_codes={self.num_codes}, dim={self.dim}, lookup_dim={self.lookup_dim}, cosine={self.cosine}, "
                f"commitment={self.commitment}, ema={self.ema}, entropy_weight={self.entropy_weight}")

    def _draws(self) -> torch.Generator:
        """The CPU generator of the restart draws: seeded from the global torch RNG at the first draw (so a seeded
        run repeats), then on its own, so that its state can travel in a checkpoint (:meth:`rng_state`; the global
        RNG does not) and a resumed run draws the same replacement codes as an uninterrupted one."""
        if self._generator is None:
            self._generator = torch.Generator().manual_seed(int(torch.randint(2**62, (), dtype=torch.int64)))
        return self._generator

    def rng_state(self) -> Tensor | None:
        """State of the restart draws' generator (None before the first draw); see :meth:`set_rng_state`."""
        return None if self._generator is None else self._generator.get_state()

    def set_rng_state(self, state: Tensor | None) -> None:
        """Restore :meth:`rng_state` (None: unseeded, as a fresh module)."""
        if state is None:
            self._generator = None
        else:
            self._generator = torch.Generator()
            self._generator.set_state(state)

    @torch.no_grad()
    def _replace_codes(self, codes: Tensor, candidates: Tensor) -> int:
        """Overwrite ``codes`` (d,) with rows drawn from ``candidates`` (n, L) (rank 0's, broadcast). Returns d or 0."""
        d = codes.numel()
        new = torch.zeros(d, self.lookup_dim, dtype=self.codebook.dtype, device=self.codebook.device)
        ok = torch.zeros((), dtype=torch.long, device=self.codebook.device)
        if not _distributed() or dist.get_rank() == 0:
            n = candidates.shape[0]
            if n:
                g = self._draws()
                pick = torch.randperm(n, generator=g)[:d] if n >= d else torch.randint(n, (d,), generator=g)
                new = candidates[pick.to(candidates.device)].to(new.dtype)
                ok.fill_(1)
        if _distributed():
            dist.broadcast(ok, src=0)
            dist.broadcast(new, src=0)
        if not ok:
            return 0
        self.codebook.data[codes] = new
        self.steps_since_used[codes] = 0
        if self.ema:
            self.ema_count[codes] = 1.0
            self.ema_sum[codes] = new
        return d

    def project(self, z: Tensor) -> Tensor:
        """(..., D) -> (..., L) inputs in the lookup space (projected if factorised, l2-normalised if cosine)."""
        if self.in_proj is not None:
            z = self.in_proj(z)
        return F.normalize(z, dim=-1) if self.cosine else z

    def codes(self) -> Tensor:
        """(K, L) float32 codes in the lookup space (l2-normalised if cosine)."""
        c = self.codebook.float()
        return F.normalize(c, dim=-1) if self.cosine else c

    def dead_codes(self) -> Tensor:
        """(K,) bool: codes unused for at least ``dead_code_threshold`` updates."""
        return self.steps_since_used >= self.dead_code_threshold

    def forward(
        self,
        z: Tensor,
        mask: Tensor | None = None,
        *,
        update: bool | None = None,
        reduction: str = "mean",
    ) -> QuantizerOutput:
        if z.shape[-1] != self.dim:
            raise ValueError(f"expected last dimension {self.dim}, got {tuple(z.shape)}")
        if reduction not in ("mean", "none"):
            raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")
        lead = z.shape[:-1]
        if mask is None:
            mask = torch.ones(lead, dtype=torch.bool, device=z.device)
        elif mask.shape != lead or mask.dtype != torch.bool:
            raise ValueError(f"mask must be a bool tensor of shape {tuple(lead)}, got {mask.dtype} {tuple(mask.shape)}")
        update = self.training if update is None else update
        # Distances and codes in float32 even under bf16 autocast: near-ties between codes need the precision.
        with torch.autocast(device_type=z.device.type, enabled=False):
            flat = self.project(z.reshape(-1, self.dim).float())  # (M, L)
            m = mask.reshape(-1)
            valid = flat.detach()[m]
            restarted = 0
            if update and not bool(self.initialized):
                restarted = self._replace_codes(torch.arange(self.num_codes, device=z.device), valid)
                self.initialized.fill_(bool(restarted))  # retried next update if no valid input came
            elif update and self.restart:
                dead = self.dead_codes().nonzero().squeeze(-1)
                if dead.numel():
                    restarted = self._replace_codes(dead, valid)
            codebook = self.codes()
            d = torch.cdist(flat.detach(), codebook.detach(), compute_mode="donot_use_mm_for_euclid_dist")
            idx = d.argmin(dim=1)  # (M,)
            e = F.embedding(idx, codebook)
            commit = (flat - e.detach()).pow(2).mean(-1)
            if self.ema:
                per = self.commitment * commit
            else:
                per = (flat.detach() - e).pow(2).mean(-1) + self.commitment * commit
            if self.entropy_weight > 0 and bool(m.any()):
                per = per + self.entropy_weight * self._entropy_terms(flat, codebook.detach(), m)
            zero = torch.zeros((), dtype=per.dtype, device=per.device)
            per = torch.where(m, per, zero)
            quantized = flat + (e - flat).detach()
            if self.out_proj is not None:
                quantized = self.out_proj(quantized)
            quantized = torch.where(m[:, None], quantized, zero)
            idx = torch.where(m, idx, torch.full_like(idx, -1))

            counts = torch.bincount(idx[m], minlength=self.num_codes).float()
            if update:
                self._update_usage(counts, flat.detach()[m], idx[m])
            stats = {
                "perplexity": perplexity(counts),
                "used_codes": (counts > 0).sum(),
                "dead_codes": self.dead_codes().sum(),
                "restarted": torch.tensor(restarted, device=z.device),
            }
        loss = per.reshape(lead) if reduction == "none" else per.sum() / m.sum().clamp_min(1)
        return QuantizerOutput(quantized.reshape(z.shape).to(z.dtype), idx.reshape(lead), loss, stats)

    def _entropy_terms(self, flat: Tensor, codebook: Tensor, m: Tensor) -> Tensor:
        """(M,) per-vector ``H(p_i) - H(mean over valid j of p_j)``; ``flat`` (M, L), ``codebook`` (K, L), ``m`` (M,)."""
        logits = -(flat[:, None, :] - codebook[None]).pow(2).sum(-1) / self.entropy_temperature  # (M, K)
        logp = logits.log_softmax(-1)
        per_vector = -(logp.exp() * logp).sum(-1)
        mean_p = logp.exp()[m].mean(0)
        batch = -(mean_p * mean_p.clamp_min(1e-12).log()).sum()
        return per_vector - batch

    @torch.no_grad()
    def _update_usage(self, counts: Tensor, z: Tensor, idx: Tensor) -> None:
        """Track usage (all ranks' counts) and, with EMA, move the codes. Mutates ``counts`` to the global counts."""
        sums = torch.zeros(self.num_codes, self.lookup_dim, device=z.device).index_add_(0, idx, z) if self.ema else None
        if _distributed():
            dist.all_reduce(counts)
            if sums is not None:
                dist.all_reduce(sums)
        self.steps_since_used.copy_(torch.where(counts > 0, torch.zeros_like(self.steps_since_used),
                                                self.steps_since_used + 1))
        if self.ema:
            self.ema_count.mul_(self.ema_decay).add_(counts, alpha=1 - self.ema_decay)
            self.ema_sum.mul_(self.ema_decay).add_(sums, alpha=1 - self.ema_decay)
            n = self.ema_count.sum()
            smoothed = (self.ema_count + self.eps) / (n + self.num_codes * self.eps) * n
            self.codebook.copy_(self.ema_sum / smoothed[:, None])
