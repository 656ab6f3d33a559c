"""Run App. C's protocol on RoboCasa GR-1 tabletop against a policy server — inside RoboCasa's own environment.

RoboCasa pins mujoco 3.2.6 and robosuite from git (docs/design.md §14), so it cannot live in gala-exp's environment.
This client imports only numpy, pyzmq, msgpack (msgpack-numpy for the N1.6 / main wire), gymnasium and the stdlib
(plus, lazily and optionally, matplotlib / PyAV / tqdm for the plot, the videos and the progress bar), and runs the same protocol code as the embedded suite
(:func:`gala_exp.eval.rollout.evaluate`)::

    # terminal 1, gala-exp's environment: serve a policy on 127.0.0.1:5555
    python run.py experiment=serve_policy policy=random
    # terminal 2, RoboCasa's environment (robocasa-gr1-tabletop-tasks installed), with gala-exp's src on the path
    pip install pyzmq msgpack msgpack-numpy && PYTHONPATH=<gala-exp>/src python -m gala_exp.eval.robocasa \\
        --out runs/robocasa_random --episodes 50 --workers 4 [--envelope n1.6|main|n1.5]
    # back in gala-exp's environment: the table beside the published GR00T N1.6 column
    python -m gala_exp.eval.tables --robocasa runs/robocasa_random

It makes ``gym.make("gr1_unified/<Task>_GR1ArmsAndWaistFourierHands_Env", enable_render=True)`` for the 24 ids of
:data:`ROBOCASA_TASKS` and renames ``video.ego_view_bg_crop_pad_res256_freq20`` to ``video.ego_view`` as GR00T's
simulation client does; the other keys (``state.{left,right}_{arm,hand}``, ``state.waist``,
``annotation.human.coarse_action``) are RoboCasa's own. NOTE: tested here only against a fake env registered under
the 24 ids; it has never been run against RoboCasa itself.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from gala_exp.contracts.rollout import ACTION_STEPS, MAX_STEPS
from gala_exp.eval.rollout import evaluate

log = logging.getLogger(__name__)

__all__ = ["ROBOCASA_INSTALL", "ROBOCASA_TASKS", "RoboCasaEnvFactory", "RoboCasaNotInstalled", "main",
           "published_rates"]

#: (env id, group, GR00T N1.6's published success rate), as tests/artifacts/reference/robocasa_gr1_tabletop_tasks.tsv.
ROBOCASA_TASKS: tuple[tuple[str, str, float], ...] = tuple(
    (f"gr1_unified/{name}_GR1ArmsAndWaistFourierHands_Env", group, rate) for name, group, rate in (
        ("PnPBottleToCabinetClose", "container_closing", 0.515),
        ("PnPCanToDrawerClose", "container_closing", 0.130),
        ("PnPCupToDrawerClose", "container_closing", 0.085),
        ("PnPMilkToMicrowaveClose", "container_closing", 0.140),
        ("PnPPotatoToMicrowaveClose", "container_closing", 0.415),
        ("PnPWineToCabinetClose", "container_closing", 0.165),
        ("PosttrainPnPNovelFromCuttingboardToBasketSplitA", "novel_object_transfer", 0.580),
        ("PosttrainPnPNovelFromCuttingboardToCardboardboxSplitA", "novel_object_transfer", 0.465),
        ("PosttrainPnPNovelFromCuttingboardToPanSplitA", "novel_object_transfer", 0.685),
        ("PosttrainPnPNovelFromCuttingboardToPotSplitA", "novel_object_transfer", 0.650),
        ("PosttrainPnPNovelFromCuttingboardToTieredbasketSplitA", "novel_object_transfer", 0.465),
        ("PosttrainPnPNovelFromPlacematToBasketSplitA", "novel_object_transfer", 0.585),
        ("PosttrainPnPNovelFromPlacematToBowlSplitA", "novel_object_transfer", 0.575),
        ("PosttrainPnPNovelFromPlacematToPlateSplitA", "novel_object_transfer", 0.630),
        ("PosttrainPnPNovelFromPlacematToTieredshelfSplitA", "novel_object_transfer", 0.285),
        ("PosttrainPnPNovelFromPlateToBowlSplitA", "novel_object_transfer", 0.570),
        ("PosttrainPnPNovelFromPlateToCardboardboxSplitA", "novel_object_transfer", 0.435),
        ("PosttrainPnPNovelFromPlateToPanSplitA", "novel_object_transfer", 0.510),
        ("PosttrainPnPNovelFromPlateToPlateSplitA", "novel_object_transfer", 0.787),
        ("PosttrainPnPNovelFromTrayToCardboardboxSplitA", "novel_object_transfer", 0.515),
        ("PosttrainPnPNovelFromTrayToPlateSplitA", "novel_object_transfer", 0.710),
        ("PosttrainPnPNovelFromTrayToPotSplitA", "novel_object_transfer", 0.645),
        ("PosttrainPnPNovelFromTrayToTieredbasketSplitA", "novel_object_transfer", 0.570),
        ("PosttrainPnPNovelFromTrayToTieredshelfSplitA", "novel_object_transfer", 0.315),
    ))
ROBOCASA_VIDEO_KEY = "video.ego_view_bg_crop_pad_res256_freq20"  # what the policy sees (GR00T renames it)
ROBOCASA_INSTALL = ("RoboCasa GR-1 tabletop is not installed in this Python environment. In a separate environment "
                    "(it pins mujoco 3.2.6 and robosuite from git): git clone "
                    "https://github.com/robocasa/robocasa-gr1-tabletop-tasks && cd robocasa-gr1-tabletop-tasks && "
                    "pip install -e . && python robocasa/scripts/download_tabletop_assets.py -y ; then pip install "
                    "pyzmq msgpack and run this client there with gala-exp's src/ on PYTHONPATH.")


class RoboCasaNotInstalled(ImportError):
    """``import robocasa`` failed: the message says how to install it."""


def published_rates() -> dict[str, float]:
    """GR00T N1.6's published success rate per env id."""
    return {task: rate for task, _group, rate in ROBOCASA_TASKS}


class _RenameEgoView(gym.ObservationWrapper):
    """``video.ego_view_bg_crop_pad_res256_freq20`` -> ``video.ego_view``, as GR00T's simulation client does."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)

    def observation(self, observation: dict) -> dict:
        obs = dict(observation)
        if ROBOCASA_VIDEO_KEY in obs:
            obs["video.ego_view"] = obs.pop(ROBOCASA_VIDEO_KEY)
        return obs


def _import_robocasa() -> None:
    try:
        import robocasa  # noqa: F401
        from robocasa.utils.gym_utils import GrootRoboCasaEnv  # noqa: F401  (registers the gr1_unified/* ids)
    except ImportError as exc:
        raise RoboCasaNotInstalled(f"{ROBOCASA_INSTALL} (import error: {exc})") from None


class RoboCasaEnvFactory:
    """Picklable ``task id -> env``: RoboCasa's registered env, its ego view renamed. ``make_kwargs`` go to
    ``gym.make`` (default ``enable_render=True``: the ego view needs rendering)."""

    def __init__(self, **make_kwargs: Any) -> None:
        self.make_kwargs = {"enable_render": True, **make_kwargs}

    def __call__(self, task: str) -> gym.Env:
        _import_robocasa()
        if task not in gym.envs.registry:
            raise ValueError(f"{task!r} is not a registered RoboCasa env (known ids: {[t for t, _, _ in ROBOCASA_TASKS]})")
        return _RenameEgoView(gym.make(task, **self.make_kwargs))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gala_exp.eval.robocasa", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="run directory (episodes.jsonl, per_task.*, success.png, videos/)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=5555)
    p.add_argument("--api-token", default=None)
    p.add_argument("--timeout-ms", type=int, default=60000, help="per request; a dead server is an error after it")
    p.add_argument("--tasks", nargs="*", default=None, help="env ids or short names (default: all 24)")
    p.add_argument("--episodes", type=int, default=50, help="per task (App. C: 50)")
    p.add_argument("--max-steps", type=int, default=MAX_STEPS)
    p.add_argument("--action-steps", type=int, default=ACTION_STEPS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=0, help="parallel env processes (0: this process)")
    p.add_argument("--videos-per-task", type=int, default=1, help="-1: every episode (captioned)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--envelope", choices=("n1.6", "main", "n1.5"), default="n1.6",
                   help="the GR00T generation the server speaks: n1.6 / main (msgpack-numpy, (B, T) arrays, "
                        "[action, info] replies) or n1.5 (np.save arrays, bare observation and action)")
    args = p.parse_args(argv)
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")  # RoboCasa's env renders offscreen; a display-less GL by default
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    from gala_exp.policies.server import PolicyClient

    known = {t: t for t, _, _ in ROBOCASA_TASKS} | {t.split("/")[-1].split("_GR1")[0]: t for t, _, _ in ROBOCASA_TASKS}
    tasks = [t for t, _, _ in ROBOCASA_TASKS] if not args.tasks else []
    for name in args.tasks or []:
        if name not in known:
            p.error(f"unknown task {name!r}; choose among {sorted(known)}")
        tasks.append(known[name])
    try:
        _import_robocasa()
    except RoboCasaNotInstalled as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    client = PolicyClient(args.host, args.port, timeout_ms=args.timeout_ms, api_token=args.api_token,
                          gr00t_envelope=args.envelope)
    if not client.ping():
        print(f"error: no policy server answers at {client.address} (start one: python run.py "
              f"experiment=serve_policy server.port={args.port})", file=sys.stderr)
        return 3
    metrics = evaluate(client, tasks, args.episodes, args.max_steps, args.action_steps, args.seed,
                       env_factory=RoboCasaEnvFactory(), out_dir=args.out, workers=args.workers,
                       videos_per_task=args.videos_per_task, progress=not args.no_progress,
                       reference=published_rates())
    client.close()
    print(json.dumps({"success_rate_mean": metrics["success_rate_mean"], "episodes": metrics["episodes"],
                      "out": args.out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
