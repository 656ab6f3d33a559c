"""Does the stage-2 flow-matching head fit the privileged-state -> chunk map as well as a plain MLP, at the same
samples? (docs/results.md §5.2)::

    python scripts/diagnostics/head_capacity.py STEPS BATCH mlp tiny deep4 wide

No backbone: the head's context is one zero token; its state input is the standardised privileged state (joints,
instruction one-hot, object positions) and its target the standardised relative chunk, as the state-MLP control's
(``gala_exp.policies.state_mlp.load_demo_chunks`` on ``data/sim_demos``). Variants: ``mlp`` (the control's MLP),
``tiny`` (conf/model/action_head/tiny.yaml, dropout 0), ``deep<N>`` (N blocks), ``wide`` (width 128). Prints the
standardised MSE of the 4-step Euler sample (the MLP: its prediction) on 1,024 training frames.
"""
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "src"))
from gala_exp.models.vla.action_head import FlowMatchingActionHead  # noqa: E402
from gala_exp.policies.state_mlp import load_demo_chunks, train_state_mlp  # noqa: E402

torch.set_num_threads(1)
steps, bs = int(sys.argv[1]), int(sys.argv[2])
variants = sys.argv[3:]
data = load_demo_chunks([REPO / "data" / "sim_demos" / t for t in
                         ["PnPCanFromPlateToBin", "PnPCanFromCuttingboardToPan", "PnPCanFromPlacematToBasket",
                          "PnPCanToBoxClose"]])
x, y = torch.tensor(data["x"]), torch.tensor(data["y"])
xn = (x - x.mean(0)) / x.std(0).clamp_min(1e-3)
yn = (y - y.mean(0)) / y.std(0).clamp_min(1e-3)
N, F = xn.shape
A = 29
g = torch.Generator().manual_seed(0)
ev = torch.randint(0, N, (1024,), generator=g)


def pad(v, n):
    return torch.cat([v, torch.zeros(*v.shape[:-1], n - v.shape[-1])], -1)


for var in variants:
    t0 = time.time()
    if var == "mlp":
        m, _curve = train_state_mlp(data, steps=steps, batch_size=bs, progress=False)
        with torch.no_grad():
            pred = (m(x[ev]) - m.y_mean) / m.y_std
        mse = float(((pred - yn[ev]) ** 2).mean())
        print(f"{var:<12} steps {steps} bs {bs} eval std-MSE {mse:.4f} ({time.time()-t0:.0f}s)", flush=True)
        continue
    cfg = OmegaConf.to_container(OmegaConf.load(REPO / "conf" / "model" / "action_head" / "tiny.yaml"))
    cfg.pop("_target_"); cfg.pop("_partial_")
    cfg.update(dropout=0.0, vl_dropout=0.0)
    if var.startswith("deep"):
        cfg["num_layers"] = int(var[4:] or 4)
    if var == "wide":
        cfg.update(hidden_size=128, input_embedding_dim=128, num_heads=8)
    torch.manual_seed(0)
    head = FlowMatchingActionHead(backbone_embedding_dim=128, **cfg)
    opt = torch.optim.AdamW(head.parameters(), lr=1e-3, weight_decay=1e-5)
    sch = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    ids = torch.full((bs,), 24, dtype=torch.long)
    for i in range(steps):
        b = torch.randint(0, N, (bs,), generator=g)
        st = pad(xn[b], 128)
        act = pad(yn[b].reshape(bs, 16, A), 128)
        mask = torch.zeros_like(act, dtype=torch.bool); mask[..., :A] = True
        out = head(torch.zeros(bs, 1, 128), st, act, mask, ids)
        opt.zero_grad(); out["loss"].backward(); opt.step(); sch.step()
    head.eval()
    with torch.no_grad():
        e = len(ev)
        pred = head.get_action(torch.zeros(e, 1, 128), pad(xn[ev], 128), torch.full((e,), 24, dtype=torch.long),
                               generator=torch.Generator().manual_seed(1))[..., :A].reshape(e, -1)
    mse = float(((pred - yn[ev]) ** 2).mean())
    print(f"{var:<12} steps {steps} bs {bs} eval std-MSE {mse:.4f} final flow loss {float(out['loss'].detach()):.4f} "
          f"params {sum(p.numel() for p in head.parameters())} ({time.time()-t0:.0f}s)", flush=True)
