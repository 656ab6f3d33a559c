"""Per-part chunk RMSE (radians) of policies on demonstration frames, beside holding the joints still
(docs/results.md §5.2)::

    python scripts/diagnostics/chunk_error.py <run>/state_mlp.pt <run>/checkpoints/last.ckpt ...

Frames: 12 per episode of episodes 0, 25 and 49 of each task of ``data/sim_demos`` (drawn with seed 0); each policy
(a ``state_mlp.pt`` of ``experiment=state_control`` or a stage-2 checkpoint / ``zoo:<name>``) is asked for the chunk
at that frame, given the frame's image, joints, environment state and instruction, and compared with the next 16
recorded actions (the last repeated past the episode's end). Prints one row per policy.
"""
import json
import sys
from pathlib import Path

import av
import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "src"))
from gala_exp.lerobot.fileio import read_jsonl, read_parquet, table_to_numpy  # noqa: E402
from gala_exp.policies.state_mlp import PARTS, StateMLPPolicy  # noqa: E402

ROOT = REPO / "data" / "sim_demos"
TASKS = ["PnPCanFromPlateToBin", "PnPCanFromCuttingboardToPan", "PnPCanFromPlacematToBasket", "PnPCanToBoxClose"]


def frames_of(path, idx):
    c = av.open(str(path)); out = {}
    for i, f in enumerate(c.decode(video=0)):
        if i in idx:
            out[i] = f.to_ndarray(format="rgb24")
        if i > max(idx):
            break
    c.close(); return out


def samples(episodes=(0, 25, 49), per_ep=12, seed=0):
    rng = np.random.default_rng(seed); out = []
    for t in TASKS:
        mod = json.loads((ROOT / t / "meta/modality.json").read_text())
        task = {r["task_index"]: r["task"] for r in read_jsonl(ROOT / t / "meta/tasks.jsonl")}
        for e in episodes:
            f = ROOT / t / f"data/chunk-000/episode_{e:06d}.parquet"
            d = table_to_numpy(read_parquet(f), f)
            n = len(d["action"])
            ts = sorted(rng.choice(n, per_ep, replace=False).tolist())
            fr = frames_of(ROOT / t / f"videos/chunk-000/observation.images.ego_view/episode_{e:06d}.mp4", set(ts))
            for ti in ts:
                obs = {f"state.{p}": d["observation.state"][ti, mod["state"][p]["start"]:mod["state"][p]["end"]]
                       for p in mod["state"]}
                obs["state.environment"] = d["observation.environment_state"][ti]
                obs["video.ego_view"] = fr[ti]
                obs["annotation.human.coarse_action"] = task[int(d["task_index"][ti])]
                idx = np.minimum(np.arange(ti, ti + 16), n - 1)
                want = {p: d["action"][idx, mod["action"][p]["start"]:mod["action"][p]["end"]] for p in PARTS}
                out.append((t, obs, want))
    return out


def rmse(policy, S):
    err = {p: [] for p in PARTS}
    for t, obs, want in S:
        if policy is None:
            got = {f"action.{p}": np.repeat(obs[f"state.{p}"][None], 16, 0) for p in PARTS}
        else:
            policy.reset(seed=0)
            got = policy.get_action(obs)
        for p in PARTS:
            err[p].append(np.mean((got[f"action.{p}"] - want[p]) ** 2))
    return {p: float(np.sqrt(np.mean(v))) for p, v in err.items()}


if __name__ == "__main__":
    S = samples()
    print("samples", len(S))
    rows = {"hold": rmse(None, S)}
    for a in sys.argv[1:]:
        if a.endswith(".pt"):
            rows[a] = rmse(StateMLPPolicy(a), S)
        else:
            from gala_exp.policies.vla import VLAPolicy
            rows[a] = rmse(VLAPolicy(a), S)
    print(f"{'policy':<60}" + "".join(f"{p:>12}" for p in PARTS))
    for k, r in rows.items():
        print(f"{k[-60:]:<60}" + "".join(f"{r[p]:12.4f}" for p in PARTS))
