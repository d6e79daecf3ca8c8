"""``evl-bench train-rl`` and ``evl-bench pretrain-backbone``: ``register(subparsers)`` adds them."""

from __future__ import annotations

import argparse
import json

from evl_bench.rl.features import ARCHS, DEFAULT_ARCH, default_backbone_path
from evl_bench.rl.variants import VARIANTS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train-rl`` and ``pretrain-backbone`` subcommands (each sets ``func``)."""
    from evl_bench.rl.train import SCALES

    p = subparsers.add_parser("train-rl", help="train the RL agent (recurrent PPO) or one of its ablations")
    p.add_argument("--variant", default="full", choices=list(VARIANTS))
    p.add_argument("--scale", default="cpu", choices=list(SCALES), help="compute preset (default: cpu)")
    p.add_argument("--out", dest="out_dir", help="run folder (checkpoints, curves.csv, rl_meta.json)")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    p.add_argument("--task", dest="task_id")
    p.add_argument("--env-factory", help="'module:function' with evl_bench.env.make's signature")
    p.add_argument("--env-preset")
    p.add_argument("--total-steps", dest="total_timesteps", type=int)
    p.add_argument("--n-envs", type=int)
    p.add_argument("--n-steps", type=int, help="rollout length per env (batch = n_steps * n_envs)")
    p.add_argument("--minibatch-size", type=int)
    p.add_argument("--max-steps", type=int, help="episode length in training")
    p.add_argument("--backbone-weights", help="F_t backbone weights (torchvision ResNet state_dict or ours)")
    p.add_argument("--movement-policy", help="'module:Class' followed by the learnt_perception variant")
    p.add_argument("--vec-env", choices=["subproc", "dummy"])
    p.add_argument("--checkpoint-every", type=int, help="PPO updates between checkpoints")
    p.add_argument("--seed", type=int)
    p.add_argument("--device")
    p.set_defaults(func=_train_rl)

    q = subparsers.add_parser("pretrain-backbone", help="pre-train the default F_t backbone on train houses")
    q.add_argument("--out", default=None, help=f"weights file (default {default_backbone_path()})")
    q.add_argument("--arch", default=DEFAULT_ARCH, choices=list(ARCHS))
    q.add_argument("--steps", type=int, default=2000)
    q.add_argument("--batch-size", type=int, default=16)
    q.add_argument("--lr", type=float, default=1e-3)
    q.add_argument("--image-size", type=int, default=127)
    q.add_argument("--views-per-house", type=int, default=64)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--device", default="cpu")
    q.set_defaults(func=_pretrain_backbone)


def _train_rl(args: argparse.Namespace) -> None:
    from evl_bench.rl.train import make_config, train

    keys = (
        "variant", "out_dir", "task_id", "env_factory", "env_preset", "total_timesteps", "n_envs", "n_steps",
        "minibatch_size", "max_steps", "backbone_weights", "movement_policy", "vec_env", "checkpoint_every",
        "seed", "device",
    )  # fmt: skip
    changes = {k: getattr(args, k) for k in keys}
    if changes["out_dir"] is None:
        changes["out_dir"] = f"runs/rl/{args.variant}-{args.scale}"
    print(json.dumps(train(make_config(args.scale, **changes), resume=args.resume), indent=2))


def _pretrain_backbone(args: argparse.Namespace) -> None:
    from evl_bench.rl.features import pretrain_backbone, train_house_views

    views = train_house_views(args.image_size, args.seed, args.views_per_house)
    path, losses = pretrain_backbone(
        views,
        args.out or default_backbone_path(),
        arch=args.arch,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        device=args.device,
        meta={"data": "random views of the train split houses only", "image_size": args.image_size},
    )
    print(json.dumps({"weights": str(path), "steps": len(losses), "final_loss": losses[-1]}))


def main(argv: list[str] | None = None) -> None:
    """Stand-alone entry point (``python -m evl_bench.rl.train train-rl ...``)."""
    parser = argparse.ArgumentParser(prog="evl-bench-rl")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    args.func(args)
