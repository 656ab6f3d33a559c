"""Per-part chunk RMSE (radians) of policies on demonstration frames, beside holding the joints still
(docs/results.md §5.2)::

    python scripts/diagnostics/chunk_error.py <run>/state_mlp.pt <run>/checkpoints/last.ckpt ...

Frames: 12 per episode of episodes 0, 25 and 49 of each task of ``data/sim_demos`` (drawn with seed 0); each policy
(a ``state_mlp.pt`` of ``experiment=state_control`` or a stage-2 checkpoint / ``zoo:<name>``) is asked for the chunk
at that frame, given the frame's image, joints, environment state and instruction, and compared with the next 16
recorded actions (the last repeated past the episode's end). Prints one row per policy.
"""
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "src"))
from gala_exp.contracts.gr00t import LANGUAGE_KEY, PRIVILEGED_KEY, VIDEO_KEY  # noqa: E402
from gala_exp.contracts.gr1 import ENV_STATE_KEY  # noqa: E402
from gala_exp.lerobot.reader import LeRobotSource  # noqa: E402
from gala_exp.policies.state_mlp import PARTS, StateMLPPolicy  # noqa: E402

ROOT = REPO / "data" / "sim_demos"
TASKS = ["PnPCanFromPlateToBin", "PnPCanFromCuttingboardToPan", "PnPCanFromPlacematToBasket", "PnPCanToBoxClose"]
CAMERA = "observation.images.ego_view"


def samples(episodes=(0, 25, 49), per_ep=12, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for t in TASKS:
        src = LeRobotSource(ROOT / t, video_keys=[CAMERA])
        mod = src.modality
        for e in episodes:
            n = src.episode(e).length
            d = src.get_frames(e, np.arange(n), ["observation.state", "action", ENV_STATE_KEY, "task_index"])
            ts = sorted(rng.choice(n, per_ep, replace=False).tolist())
            frames = src.get_video_frames(e, ts, CAMERA)
            for ti, frame in zip(ts, frames):
                obs = {f"state.{p}": d["observation.state"][ti, mod["state"][p]["start"]:mod["state"][p]["end"]]
                       for p in mod["state"]}
                obs[PRIVILEGED_KEY] = d[ENV_STATE_KEY][ti]
                obs[VIDEO_KEY] = frame
                obs[LANGUAGE_KEY] = src.tasks[int(d["task_index"][ti])]
                idx = np.minimum(np.arange(ti, ti + 16), n - 1)
                want = {p: d["action"][idx, mod["action"][p]["start"]:mod["action"][p]["end"]] for p in PARTS}
                out.append((t, obs, want))
        src.close()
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
