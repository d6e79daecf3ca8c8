"""``evl-bench train-rl`` and ``evl-bench pretrain-backbone``: ``register(subparsers)`` adds them."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

#: One line per subcommand (``evl-bench --help`` shows them without importing torch).
SUMMARIES = {
    "train-rl": "train the RL agent (recurrent PPO) or one of its ablations",
    "train-bc": "behaviour-clone a baseline's movements into a movement pretraining (a starting point for train-rl)",
    "export-rl": "write a trained run's policy alone (float16, no optimizer state) for committing",
    "rl-curves": "learning curves of a train-rl run (summary + PNG)",
    "pretrain-backbone": "pre-train the default F_t backbone on train houses (defaults reproduce the shipped file)",
}


def _parser(subparsers: argparse._SubParsersAction, name: str) -> argparse.ArgumentParser:
    return subparsers.add_parser(name, help=SUMMARIES[name], description=SUMMARIES[name] + ".")


def _open_interval(low: float, high: float, what: str, example: str) -> Callable[[str], float]:
    """An argparse type: a number strictly between ``low`` and ``high``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not low < value < high:
            raise argparse.ArgumentTypeError(f"{what} in ({low:g}, {high:g}), e.g. {example}; got {text}")
        return value

    return parse


_rate = _open_interval(0, 0.5, "a probability", "0.1")  # an initial perception probability
_step_size = _open_interval(0, 1, "a step size", "3e-4")  # a learning rate


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the RL subcommands (each sets ``func``); imports torch and SB3 (for their choices)."""
    from evl_bench.env.explore import EXPLORE_REWARDS
    from evl_bench.perception.presets import PRESETS
    from evl_bench.rl.features import ARCHS, DEFAULT_ARCH, default_backbone_path
    from evl_bench.rl.train import SCALES
    from evl_bench.rl.variants import VARIANTS

    p = _parser(subparsers, "train-rl")
    p.add_argument("--variant", default="full", choices=list(VARIANTS), help="agent variant (default: full)")
    p.add_argument("--scale", default="cpu", choices=list(SCALES), help="compute preset (default: cpu)")
    p.add_argument("--out", dest="out_dir", help="run folder (checkpoints, curves.csv, rl_meta.json)")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's latest checkpoint")
    p.add_argument(
        "--init-from", help="exported policy folder to start from when the run folder has no checkpoint"
    )
    p.add_argument(
        "--init-annotate-rate", type=_rate, help="with --init-from an explore_pretrain run: the new policy's "
        "first P(Annotate) (default: bounce's on FixedSteps-v0 val, 0.101)",
    )  # fmt: skip
    p.add_argument(
        "--init-collect-rate", type=_rate, help="... and its first P(Collect) (default: bounce's, 0.096)"
    )
    p.add_argument("--task", dest="task_id", help="training task id (default: the scale's)")
    p.add_argument("--env-factory", help="'module:function' with evl_bench.env.make's signature")
    p.add_argument("--env-preset", help="perception preset of the training env (default: the scale's)")
    p.add_argument("--total-steps", dest="total_timesteps", type=int, help="environment steps to train for")
    p.add_argument(
        "--total-episodes", type=int, help="also stop after the PPO update that completes this many training "
        "episodes (for exploration_only, whose threshold steps are not policy steps: its episodes are shorter)",
    )  # fmt: skip
    p.add_argument("--n-envs", type=int, help="training environments (default: the scale's)")
    p.add_argument("--n-steps", type=int, help="rollout length per env (batch = n_steps * n_envs)")
    p.add_argument("--minibatch-size", type=int, help="PPO minibatch size (default: the scale's)")
    p.add_argument(
        "--learning-rate", type=_step_size, help="PPO's Adam step size (default: the paper's, 1e-4); a "
        "resumed run keeps its own, another starts from its export with --init-from",
    )  # fmt: skip
    p.add_argument(
        "--eps-ann", type=_step_size, help="training only: what an Annotate costs in the perception reward "
        "(eq. 2) in place of the task's eps_ann (0.01); evaluation is unchanged",
    )  # fmt: skip
    p.add_argument("--max-steps", type=int, help="episode length in training")
    p.add_argument("--backbone-weights", help="F_t backbone weights (torchvision ResNet state_dict or ours)")
    p.add_argument(
        "--movement-policy", help="what the learnt_perception variant follows: 'module:Class' (a baseline's "
        "path) or the folder of a movement pretraining (explore_pretrain; kept in the run's movement/)",
    )  # fmt: skip
    p.add_argument(
        "--explore-reward", choices=list(EXPLORE_REWARDS), help="the explore_pretrain variant's reward: "
        "eq. 4 (exploration, the default) or the share of the hidden reference views newly seen (reference_seen)",
    )  # fmt: skip
    p.add_argument("--vec-env", choices=["subproc", "dummy"], help="one process per env or all in this one")
    p.add_argument("--checkpoint-every", type=int, help="PPO updates between checkpoints")
    p.add_argument("--seed", type=int, help="training seed (default: the scale's)")
    p.add_argument("--device", help="torch device of the policy, e.g. cpu or cuda (default: the scale's)")
    p.set_defaults(func=_train_rl, parser=p)

    b = _parser(subparsers, "train-bc")
    b.add_argument(
        "--expert", default="baselines.frontier:FrontierAgent", help="'module:Class' whose movements are "
        "cloned (its next_move; it gets the privileged information it declares) (default: %(default)s)",
    )  # fmt: skip
    b.add_argument(
        "--out", dest="out_dir", required=True, help="run folder (demos/, latest.zip, bc_curves.csv)"
    )
    b.add_argument("--resume", action="store_true", help="continue at the epoch bc_curves.csv reached")
    b.add_argument(
        "--scale", default="cpu", choices=list(SCALES), help="env and network preset (default: cpu)"
    )
    b.add_argument(
        "--episodes", type=int, default=64, help="demonstrations, train episodes (default: %(default)s)"
    )
    b.add_argument("--held-out", type=int, default=8, help="of them for validation (default: %(default)s)")
    b.add_argument(
        "--epochs", type=int, default=20, help="passes over the demonstrations (default: %(default)s)"
    )
    b.add_argument(
        "--sequences", type=int, default=2, help="episodes per gradient step (default: %(default)s)"
    )
    b.add_argument("--lr", type=float, default=3e-4, help="Adam learning rate (default: %(default)s)")
    b.add_argument(
        "--seed", type=int, default=0, help="seed of the episodes and the init (default: %(default)s)"
    )
    b.add_argument("--max-steps", type=int, help="episode length (default: the scale's)")
    b.set_defaults(func=_train_bc)

    e = _parser(subparsers, "export-rl")
    e.add_argument("checkpoint", help="train-rl run folder or one of its .zip checkpoints")
    e.add_argument(
        "--out", required=True, help="folder for policy.zip, rl_meta.json, backbone.pt, curves.csv"
    )
    e.add_argument("--full-precision", action="store_true", help="store float32 (default: float16)")
    e.add_argument(
        "--name", help="agent name its results are filed under (default rl-<variant>[-<path>]-<k steps>k)"
    )
    e.set_defaults(func=_export_rl)

    c = _parser(subparsers, "rl-curves")
    c.add_argument("run", help="train-rl run folder, exported policy folder, or curves.csv")
    c.add_argument("--out", help="PNG to write (default: only the summary)")
    c.add_argument("--window", type=int, default=10, help="episodes per moving average / summary window")
    c.set_defaults(func=_rl_curves)

    q = _parser(subparsers, "pretrain-backbone")
    q.add_argument("--out", default=None, help=f"weights file (default {default_backbone_path()})")
    q.add_argument(
        "--arch", default=DEFAULT_ARCH, choices=list(ARCHS), help="backbone (default: %(default)s)"
    )
    q.add_argument("--steps", type=int, default=480, help="optimiser steps (default: %(default)s)")
    q.add_argument("--batch-size", type=int, default=16, help="views per batch (default: %(default)s)")
    q.add_argument("--lr", type=float, default=1e-3, help="learning rate (default: %(default)s)")
    q.add_argument(
        "--image-size", type=int, default=PRESETS["cpu"].image_size, help="default: the cpu preset's"
    )
    q.add_argument(
        "--views-per-house", type=int, default=128, help="views rendered per house (default: %(default)s)"
    )
    q.add_argument("--shuffle-buffer", type=int, default=512, help="views mixed across houses per batch")
    q.add_argument(
        "--seed", type=int, default=0, help="seed of the views and the init (default: %(default)s)"
    )
    q.add_argument("--device", default="cpu", help="torch device (default: %(default)s)")
    q.add_argument("--threads", type=int, default=1, help="torch threads")
    q.add_argument("--full-precision", action="store_true", help="store float32 (default: float16)")
    q.set_defaults(func=_pretrain_backbone)


def _train_rl(args: argparse.Namespace) -> None:
    from evl_bench.actions import ANNOTATE, COLLECT
    from evl_bench.loader import LoadError
    from evl_bench.rl.checkpoints import RunSetupError
    from evl_bench.rl.train import SCALES, make_config, train
    from evl_bench.rl.transfer import BOUNCE_VAL_RATES
    from evl_bench.rl.variants import get_variant

    keys = (
        "variant", "out_dir", "task_id", "env_factory", "env_preset", "total_timesteps", "total_episodes", "n_envs", "n_steps",
        "minibatch_size", "learning_rate", "eps_ann", "max_steps", "backbone_weights", "movement_policy", "vec_env", "checkpoint_every",
        "seed", "device",
    )  # fmt: skip
    changes = {k: getattr(args, k) for k in keys}
    if changes["out_dir"] is None:
        changes["out_dir"] = f"runs/rl/{args.variant}-{args.scale}"
    pretraining = get_variant(args.variant).explore_pretrain
    if args.explore_reward is not None:
        if not pretraining:
            args.parser.error("--explore-reward is the explore_pretrain variant's (its explore env's reward)")
        changes["env_overrides"] = {**SCALES[args.scale].env_overrides, "reward": args.explore_reward}
    if args.eps_ann is not None and pretraining:
        args.parser.error("--eps-ann is a perception reward's: the explore_pretrain variant never annotates")
    cfg = make_config(args.scale, **changes)
    rates = dict(BOUNCE_VAL_RATES)
    for action, rate in ((ANNOTATE, args.init_annotate_rate), (COLLECT, args.init_collect_rate)):
        if rate is not None:
            rates[action] = rate
    try:
        summary = train(cfg, resume=args.resume, init_from=args.init_from, init_rates=rates)
    except (RunSetupError, FileNotFoundError, LoadError) as e:  # before any training step
        print(f"evl-bench train-rl: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(summary, indent=2))


def _train_bc(args: argparse.Namespace) -> None:
    from evl_bench.loader import LoadError
    from evl_bench.rl.imitation import CloningError, ImitationConfig, clone, imitation_config

    try:
        icfg = ImitationConfig(
            expert=args.expert, episodes=args.episodes, held_out=args.held_out, epochs=args.epochs,
            sequences=args.sequences, learning_rate=args.lr, seed=args.seed,
        )  # fmt: skip
        cfg = imitation_config(
            args.scale, out_dir=args.out_dir, seed=args.seed, max_steps=args.max_steps, n_envs=1, vec_env="dummy"
        )  # fmt: skip
        summary = clone(cfg, icfg, resume=args.resume)
    except (CloningError, LoadError) as e:  # a run that cannot start as asked; finished demos stay
        print(f"evl-bench train-bc: {str(e).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(summary, indent=2))


def _export_rl(args: argparse.Namespace) -> None:
    from evl_bench.rl.checkpoints import export_policy

    path = export_policy(args.checkpoint, args.out, half=not args.full_precision, name=args.name)
    print(f"{path} ({path.stat().st_size / 1e6:.1f} MB)")


def _rl_curves(args: argparse.Namespace) -> None:
    from evl_bench.rl.report import plot, read_curves, summary

    df = read_curves(args.run)
    print(json.dumps(summary(df, args.window), indent=2))
    if args.out:
        print(plot(df, args.out, args.window))


def _pretrain_backbone(args: argparse.Namespace) -> None:
    import time

    import torch

    from evl_bench.rl.features import (
        default_backbone_path,
        loss_summary,
        pretrain_backbone,
        shuffled,
        train_house_views,
    )

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    houses: list[int] = []
    views = shuffled(
        train_house_views(args.image_size, args.seed, args.views_per_house, houses),
        args.shuffle_buffer,
        args.seed,
    )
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
        half=not args.full_precision,
    )
    card = {
        "what": "F_t backbone pre-trained on the train split houses only (not ImageNet): segmentation of "
        "rendered views into the 40 mpcat40 classes, a 1x1 classifier on the last map, then frozen",
        "command": "evl-bench " + " ".join(sys.argv[1:]) if sys.argv[1:] else "evl-bench pretrain-backbone",
        "arch": args.arch,
        "steps": len(losses),
        "batch_size": args.batch_size,
        "lr": args.lr,
        "image_size": args.image_size,
        "views": len(losses) * args.batch_size,
        "views_per_house": args.views_per_house,
        "shuffle_buffer": args.shuffle_buffer,
        "seed": args.seed,
        "split": "train",
        "houses": sorted(set(houses)),
        "n_houses": len(set(houses)),
        "precision": "float32" if args.full_precision else "float16",
        "loss": loss_summary(losses),
        "wall_s": round(time.perf_counter() - t0, 1),
        "torch_threads": args.threads,
        "torch": torch.__version__,
        "file_bytes": path.stat().st_size,
    }
    path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps({"weights": str(path), "steps": len(losses), "final_loss": card["loss"]["last10_mean"]}))


def main(argv: list[str] | None = None) -> None:
    """Stand-alone entry point (``python -m evl_bench.rl.commands train-rl ...``)."""
    parser = argparse.ArgumentParser(prog="evl-bench-rl")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
