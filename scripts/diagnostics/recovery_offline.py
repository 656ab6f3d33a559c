"""Does a trained policy predict the way back from a knocked-over can? (docs/results.md §5.1)::

    python scripts/diagnostics/recovery_offline.py <checkpoint> [--recover data/sim_demos_recover]
        [--disturbed data/sim_demos_dart] [--episodes 8] [--tasks PnPCanFromPlateToBin ...]

The closed loop's query (the ego frame, the 44-d state split into parts, the instruction -> 16 absolute joint
targets through ``VLAPolicy``) on demonstration frames, against the expert's recorded targets of the next 16 steps:
every 16th frame of the recovery demonstrations that show a fall and a re-grasp (``Rollout.regrasps`` > 0, knocked
before step 64), before the knock and in the 160 steps after it, and of the first 3 disturbed demonstrations per
task (steps 8-200). Prints the mean and median squared error per part (radians squared). The frames are the
training run's own (bar one validation episode per source): a high error after the knock means the recipe did not
fit the recovery, not that it fails to generalise.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

PARTS = ("action.right_arm", "action.waist", "action.right_hand")


def _errors(policy, root: Path, task: str, episode: int, starts, instruction: str) -> list[dict[str, float]]:
    import pyarrow.parquet as pq

    from gala_exp.contracts.gr00t import LANGUAGE_KEY
    from gala_exp.lerobot.video import decode_all
    from gala_exp.synth.sim_demos import from_44

    table = pq.read_table(root / task / f"data/chunk-000/episode_{episode:06d}.parquet").to_pydict()
    states, actions = np.asarray(table["observation.state"]), np.asarray(table["action"])
    frames, _ = decode_all(root / task / f"videos/chunk-000/observation.images.ego_view/episode_{episode:06d}.mp4")
    out = []
    for i in starts:
        if i + 16 > len(actions):
            continue
        obs = {"video.ego_view": frames[i], LANGUAGE_KEY: instruction,
               **{k: v.astype(np.float32) for k, v in from_44(states[i], prefix="state.").items()}}
        chunk = policy.get_action(obs)
        label = from_44(actions[i:i + 16], prefix="action.")
        out.append({k: float(np.mean((np.asarray(chunk[k])[:16] - label[k]) ** 2)) for k in PARTS})
    return out


def main(argv=None) -> int:
    from gala_exp.policies.vla import VLAPolicy
    from gala_exp.synth.sim_demos import Rollout

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--recover", type=Path, default=Path("data/sim_demos_recover"))
    p.add_argument("--disturbed", type=Path, default=Path("data/sim_demos_dart"))
    p.add_argument("--episodes", type=int, default=8, help="recovery demonstrations read per task")
    p.add_argument("--tasks", nargs="*", default=["PnPCanFromPlateToBin", "PnPCanFromCuttingboardToPan"])
    args = p.parse_args(argv)
    policy = VLAPolicy(args.checkpoint, seed=42)
    rows: dict[tuple[str, str], list[float]] = {}

    def add(name, errs):
        for e in errs:
            for k, v in e.items():
                rows.setdefault((name, k), []).append(v)

    for task in args.tasks:
        meta = json.loads((args.recover / task / "meta" / "sim_demos.json").read_text())
        first = json.loads((args.recover / task / "meta" / "episodes.jsonl").read_text().splitlines()[0])
        instruction = first["tasks"][0]  # the task description: what the env's observation carries
        for ep, attempt in enumerate(meta["kept_attempts"][: args.episodes]):
            r = Rollout.load(args.recover / ".progress" / task / f"attempt_{attempt:04d}.npz", arrays=False)
            if not r.regrasps or r.knocked_at is None or r.knocked_at > 64:
                continue
            k = r.knocked_at
            add("before the knock", _errors(policy, args.recover, task, ep, range(8, k, 16), instruction))
            add("after the knock", _errors(policy, args.recover, task, ep, range(k + 16, k + 160, 16), instruction))
        add("disturbed set", _errors(policy, args.disturbed, task, 0, range(8, 200, 16), instruction)
            + _errors(policy, args.disturbed, task, 1, range(8, 200, 16), instruction)
            + _errors(policy, args.disturbed, task, 2, range(8, 200, 16), instruction))
    print("| frames | part | n | mean squared error | median |")
    print("|---|---|---|---|---|")
    for (name, part), v in sorted(rows.items()):
        print(f"| {name} | {part} | {len(v)} | {np.mean(v):.4f} | {np.median(v):.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
