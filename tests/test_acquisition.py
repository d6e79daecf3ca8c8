"""The opt-in uncertainty observations and the acquisition-function perception strategies: the maps'
values on hand-made logits, each strategy's decision rule on synthetic observations, an episode that is
the same step for step with and without the keys, one sandboxed tiny episode per new agent, and
(slow) committed records of the five baselines replayed exactly with the keys asked for."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from baselines import BounceAgent, FrontierAgent
from baselines.acquisition import (
    ACQUISITION_STRATEGIES,
    THRESHOLDS,
    BaldPerception,
    CoresetPerception,
    EntropyPerception,
    LeastConfidencePerception,
    MarginPerception,
    descriptor,
    nearest_distance,
)
from evl_bench.actions import ANNOTATE, COLLECT, MOVE_FORWARD
from evl_bench.agents.base import agent_problems
from evl_bench.taxonomy import UNKNOWN

TINY = "evl/TinyFixedSteps-v0"
REPO = Path(__file__).resolve().parents[1]
#: The observation keys before the opt-in ones: what an agent without a declaration gets.
OLD_KEYS = frozenset({"image", "segmentation", "propagated", "collided", "features", "pose", "depth"})
NEW_AGENTS = ("bounce-entropy", "bounce-least-confidence", "bounce-margin", "bounce-bald", "bounce-coreset",
              "frontier-entropy")  # fmt: skip


# ---------------------------------------------------------------- the maps
def test_softmax_maps_on_known_distributions() -> None:
    import torch

    from evl_bench.perception.uncertainty import softmax_maps

    p = torch.tensor([[0.5, 0.25, 0.125, 0.125], [0.25, 0.25, 0.25, 0.25], [1.0, 0.0, 0.0, 0.0]])
    logits = p.clamp_min(1e-45).log().T.reshape(1, 4, 1, 3)  # three pixels in a row
    maps = softmax_maps(logits)[0, :, 0].numpy()
    np.testing.assert_allclose(maps[0], [1.75 * math.log(2), math.log(4), 0.0], atol=1e-6)  # entropy
    np.testing.assert_allclose(maps[1], [0.5, 0.25, 1.0], atol=1e-6)  # max probability
    np.testing.assert_allclose(maps[2], [0.25, 0.0, 1.0], atol=1e-6)  # margin


def test_mutual_information_of_agreeing_and_disagreeing_samples() -> None:
    import torch

    from evl_bench.perception.uncertainty import mutual_information

    a = torch.tensor([1.0, 0.0]).view(1, 1, 2, 1, 1)
    b = torch.tensor([0.0, 1.0]).view(1, 1, 2, 1, 1)
    c = torch.tensor([0.5, 0.5]).view(1, 1, 2, 1, 1)
    assert float(mutual_information(torch.cat([a, b]))) == pytest.approx(math.log(2), abs=1e-6)
    assert float(mutual_information(torch.cat([c, c]))) == pytest.approx(0.0, abs=1e-7)  # unsure, but agreed
    assert float(mutual_information(torch.cat([a, a]))) == pytest.approx(0.0, abs=1e-7)


def test_view_outputs_give_predicts_floats_and_leave_every_stream_alone() -> None:
    import torch

    from evl_bench.perception.network import images_to_tensor
    from evl_bench.perception.trainer import OnlineSegmenter
    from evl_bench.perception.uncertainty import softmax_maps

    seg = OnlineSegmenter("tiny", seed=3, device="cpu")
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
    seg.add_and_refine(image, rng.integers(0, 40, (32, 32), dtype=np.uint8))
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()[1].copy()
    trainer_state = seg.rng.bit_generator.state
    weights = {k: v.clone() for k, v in seg.net.state_dict().items()}
    out = seg.view_outputs(image, uncertainty=True, bald_seed=7)
    assert np.array_equal(out.segmentation, seg.predict(image))
    with torch.no_grad():
        seg.net.eval()
        expected = softmax_maps(seg.net(images_to_tensor(image)))[0].numpy()
        seg.net.train()
    assert out.uncertainty is not None and out.uncertainty.dtype == np.float32
    assert out.uncertainty.shape == (3, 32, 32) and np.array_equal(out.uncertainty, expected)
    assert out.bald is not None and out.bald.shape == (32, 32) and (out.bald >= 0).all()
    assert np.array_equal(out.bald, seg.view_outputs(image, bald_seed=7).bald)  # seeded masks
    assert not np.array_equal(out.bald, seg.view_outputs(image, bald_seed=8).bald)
    assert torch.equal(torch.get_rng_state(), torch_state) and np.array_equal(
        np.random.get_state()[1], np_state
    )
    assert seg.rng.bit_generator.state == trainer_state and seg.net.training
    assert all(torch.equal(v, weights[k]) for k, v in seg.net.state_dict().items())


# ---------------------------------------------------------------- the decision rules
def obs(unknown: float = 0.0, collided: int = 0, n: int = 100, **maps: float | np.ndarray) -> dict:
    """A synthetic observation: ``unknown`` share of P_t unknown, constant maps given by value."""
    propagated = np.zeros(n, np.uint8)
    propagated[: int(round(unknown * n))] = UNKNOWN
    out: dict = {"propagated": propagated.reshape(10, n // 10), "collided": collided}
    u = np.zeros((3, 10, n // 10), np.float32)
    for i, key in enumerate(("entropy", "maxp", "margin")):
        if key in maps:
            u[i] = maps[key]
    out["uncertainty"] = u
    if "bald" in maps:
        out["bald"] = np.broadcast_to(np.asarray(maps["bald"], np.float32), (10, n // 10)).copy()
    if "image" in maps:
        out["image"] = np.asarray(maps["image"], np.uint8)
    return out


def half(low: float, high: float) -> np.ndarray:
    """A (10, 10) map, half ``low`` and half ``high``: its mean is their mean."""
    m = np.full((10, 10), low, np.float32)
    m[5:] = high
    return m


def test_entropy_annotates_at_the_threshold_once_per_view() -> None:
    s = EntropyPerception(threshold=0.5)
    s.reset()
    assert s.choose(obs(entropy=half(0.0, 0.999))) is None  # mean 0.4995 < 0.5: move
    assert s.choose(obs(entropy=half(0.0, 1.0))) == ANNOTATE  # mean 0.5 on a new view
    assert s.choose(obs(entropy=half(0.0, 1.0))) is None  # the same view: never twice
    assert s.choose(obs(entropy=1.0, collided=1)) is None  # the move was blocked: still the same view
    assert s.choose(obs(entropy=1.0)) == ANNOTATE  # moved on


def test_collect_by_the_threshold_rules_collect() -> None:
    s = EntropyPerception(threshold=2.0)
    s.reset()
    assert s.choose(obs(unknown=0.29)) is None
    assert s.choose(obs(unknown=0.30)) == COLLECT
    assert s.choose(obs(unknown=0.9)) is None  # once per annotation cycle: no second Collect
    assert s.choose(obs(unknown=0.9, entropy=2.0)) == ANNOTATE  # the score decides Annotate, not P_t
    assert s.choose(obs(unknown=0.31)) == COLLECT  # a new cycle
    s.reset()
    assert s.choose(obs(unknown=0.5)) == COLLECT  # reset starts a new episode


def test_least_confidence_margin_and_bald_scores() -> None:
    lc, mg, bd = (LeastConfidencePerception(threshold=0.25), MarginPerception(threshold=0.75),
                  BaldPerception(threshold=0.0625))  # fmt: skip
    for s in (lc, mg, bd):
        s.reset()
    assert lc.choose(obs(maxp=0.75)) == ANNOTATE  # 1 - 0.75 = 0.25
    assert lc.choose(obs(maxp=0.8125)) is None  # a new view, but 0.1875 < 0.25
    assert mg.choose(obs(margin=half(0.25, 0.265625))) is None  # 1 - 0.2578125 < 0.75
    assert mg.choose(obs(margin=0.25)) == ANNOTATE  # 0.75
    assert bd.choose(obs(bald=half(0.03125, 0.09))) is None  # 0.060625 < 0.0625
    assert bd.choose(obs(bald=half(0.03125, 0.09375))) == ANNOTATE  # 0.0625


def grey(v: int) -> np.ndarray:
    return np.full((16, 16, 3), v, np.uint8)


def test_descriptor_and_nearest_distance_exactly() -> None:
    img = np.zeros((16, 16, 3), np.uint8)
    img[:8, :, 0] = 255  # top half red
    d = descriptor(img, grid=2)
    np.testing.assert_array_equal(d, [1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0])
    assert nearest_distance(
        descriptor(grey(51)), [descriptor(grey(0)), descriptor(grey(153))]
    ) == pytest.approx(0.2)
    assert nearest_distance(descriptor(grey(0)), []) == math.inf
    with pytest.raises(ValueError, match="at least 8 x 8"):
        descriptor(np.zeros((4, 4, 3), np.uint8))


def test_coreset_annotates_views_far_from_every_annotated_one() -> None:
    s = CoresetPerception(threshold=0.2)
    s.reset()
    s.observe_start(obs(image=grey(0)))  # the first view comes annotated
    assert s.choose(obs(image=grey(50))) is None  # 50/255 = 0.196 from the first view
    assert s.choose(obs(image=grey(52))) == ANNOTATE  # 0.204
    assert s.choose(obs(image=grey(52))) is None  # the same view (Annotate moved nothing): move
    assert s.choose(obs(image=grey(104))) == ANNOTATE  # 0.204 from 52 (and 0.408 from 0)
    assert s.choose(obs(image=grey(140))) is None  # 36/255 from 104
    assert s.choose(obs(image=grey(26))) is None  # 26/255 from 0 and from 52
    at = CoresetPerception(threshold=nearest_distance(descriptor(grey(51)), [descriptor(grey(0))]))
    at.reset()
    at.observe_start(obs(image=grey(0)))
    assert at.choose(obs(image=grey(51))) == ANNOTATE  # a distance equal to the threshold annotates


def test_matched_threshold_takes_the_candidate_closest_to_the_rate(load_script) -> None:
    matched = load_script("benchmarks/analyses/acquisition_thresholds.py").matched_threshold
    scores = np.arange(1.0, 11.0)
    assert matched(scores, 0.1) == (10.0, 0.1, 10)  # 1 of 10 at >= 10
    assert matched(scores, 0.25) == (9.0, 0.2, 10)  # >= 8: 0.3, >= 9: 0.2, a tie: the larger
    assert matched(np.array([0.5, 0.5, 0.5, 2.0]), 0.3) == (2.0, 0.25, 2)  # distinct values only
    with pytest.raises(ValueError, match="no scores"):
        matched(np.array([]), 0.1)


def test_a_strategy_needs_a_threshold() -> None:
    for name, cls in ACQUISITION_STRATEGIES.items():
        assert THRESHOLDS.get(name) is not None, name  # chosen on train houses and committed
        assert cls().threshold == THRESHOLDS[name]
    with pytest.raises(ValueError, match="no threshold chosen"):
        EntropyPerception(threshold=float("nan"))


def test_agents_names_keys_and_that_old_agents_are_unchanged() -> None:
    old = frozenset({"propagated", "collided", "pose", "depth"})
    assert BounceAgent().observation_keys == old and BounceAgent().name == "bounce"
    assert BounceAgent(perception="random").name == "bounce-random-perception"
    assert BounceAgent(perception="random").observation_keys == old
    a = BounceAgent(perception="entropy")
    assert a.name == "bounce-entropy" and a.observation_keys == old | {"uncertainty"}
    assert BounceAgent(perception="bald").observation_keys == old | {"bald"}
    assert BounceAgent(perception="coreset").observation_keys == old | {"image"}
    f = FrontierAgent(perception="entropy")
    assert f.name == "frontier-entropy" and agent_problems(f) == [] and agent_problems(a) == []


def test_an_acquisition_agent_composes_with_movement() -> None:
    a = BounceAgent(perception="entropy", seed=0)
    a.perception.threshold = 1.0
    calm, hot = obs(entropy=0.5), obs(entropy=1.5)
    a.reset(calm, {})
    assert a.act(calm) == MOVE_FORWARD
    assert a.act(hot) == ANNOTATE
    assert a.act(hot) == MOVE_FORWARD  # the same view: the movement policy acts


# ---------------------------------------------------------------- the env
def test_observation_space_is_unchanged_without_the_keys() -> None:
    from evl_bench.env.actions import DEFAULT_OBSERVATION_KEYS, OBSERVATION_KEYS
    from evl_bench.env.core import check_observation_keys, observation_space
    from evl_bench.world.geometry import CameraConfig

    cam = CameraConfig(width=32, height=32)
    assert DEFAULT_OBSERVATION_KEYS == OLD_KEYS and check_observation_keys(None) == OLD_KEYS
    assert set(observation_space(cam, frozenset({"pose"}))) == {
        "image",
        "segmentation",
        "propagated",
        "collided",
        "pose",
    }
    space = observation_space(cam, frozenset(), keys=frozenset({"uncertainty", "bald", "collided"}))
    assert set(space) == {"uncertainty", "bald", "collided"}
    assert space["uncertainty"].shape == (3, 32, 32) and space["bald"].shape == (32, 32)
    assert float(space["uncertainty"].high[0].max()) == pytest.approx(math.log(40))
    assert {"uncertainty", "bald"} <= OBSERVATION_KEYS


#: Moves, Annotates and a Collect (tests/test_env_observation_keys.py): the network trains.
ACTIONS = [0, 5, 3, 0, 6, 4, 1, 0, 5, 2, 0, 3]


def run_env(keys: frozenset[str]) -> tuple[dict, list[dict]]:
    """The summary and the observations of tiny val episode 0 with ``ACTIONS`` and ``keys``."""
    import evl_bench.env as evl

    env = evl.make(TINY, observation_keys=keys)
    o, _ = env.reset(options={"split": "val", "episode": 0})
    seen = [o]
    for a in ACTIONS:
        o, _, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(o)
        seen.append(o)
    assert terminated or truncated
    env.close()
    return dataclasses.asdict(info["episode_summary"]), seen


@pytest.mark.render
def test_an_episode_is_the_same_step_for_step_with_the_keys() -> None:
    base = frozenset({"propagated", "collided", "segmentation"})
    s0, o0 = run_env(base)
    s1, o1 = run_env(base | {"uncertainty", "bald"})
    assert s0["n_annotations"] == 2 and s0["n_collects"] == 1 and len(o0) == len(o1) == 13
    assert {k: v for k, v in s0.items() if k != "timing"} == {k: v for k, v in s1.items() if k != "timing"}
    assert s1["timing"]["uncertainty"] > 0 and "predict" not in s1["timing"]  # S_t from the same pass
    for x, y in zip(o0, o1, strict=True):
        assert set(y) == set(x) | {"uncertainty", "bald"}
        assert all(np.array_equal(x[k], y[k]) for k in x)  # S_t from the same pass: the same labels
        assert y["uncertainty"].dtype == np.float32 and y["bald"].dtype == np.float32
        assert (y["uncertainty"][0] >= 0).all() and (y["uncertainty"][2] <= 1).all()


@pytest.mark.render
@pytest.mark.parametrize("agent", NEW_AGENTS)
def test_one_sandboxed_tiny_episode(agent: str, tmp_path: Path) -> None:
    from evl_bench.runner.records import iter_records
    from evl_bench.runner.run import RunConfig, run

    summary = run(RunConfig(agent=agent, task_id=TINY, split="val", episodes="0", results_dir=tmp_path,
                            progress=False))  # fmt: skip
    assert summary.n_ok == 1 and summary.n_error == 0
    (d,) = list(iter_records(summary.path))
    assert d["agent"] == agent and d["status"] == "ok" and d["isolation"]["mode"] == "bwrap"
    assert d["n_steps"] == 12 and len(d["actions"]) == 12


# ---------------------------------------------------------------- committed records, replayed (slow)
#: One committed records-schema-2 FixedSteps-v0 record of each baseline, the shortest of its file.
REPLAYED = {
    "bounce": "challenge-round-1.jsonl",
    "frontier": "challenge-round-1.jsonl",
    "random": "challenge-round-1.jsonl",
    "rotate": "val.jsonl",
    "space-filler": "challenge-round-1.jsonl",
}


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("agent", sorted(REPLAYED))
def test_committed_records_replay_exactly_with_the_uncertainty_keys(agent: str) -> None:
    """The record's episode run again from its actions, the env computing ``uncertainty`` and
    ``bald`` (and S_t with them) at every step: every field about the episode as the runner's own
    replay (which asks for ``collided`` alone) gives it, and, on the CPU the record was made on, as
    committed (floats differ across CPU families: tests/test_verify.py)."""
    from evl_bench.challenge.rounds import load_round
    from evl_bench.runner.episode import cpu_fingerprint, run_episode
    from evl_bench.runner.local import limited_threads
    from evl_bench.runner.replay import REPLAY_KEYS, ReplayAgent, compare, record_threads, replay, replay_job

    path = REPO / "results" / "evl__FixedSteps-v0" / agent / REPLAYED[agent]
    records = [d for d in map(json.loads, path.read_text().splitlines()) if d.get("schema_version") == 2]
    d = min(records, key=lambda r: r["wall_time_s"])
    rnd = load_round("round-1") if d["split"].startswith("challenge") else None
    job = replay_job(d, challenge=rnd)
    job = dataclasses.replace(job, observation_keys=REPLAY_KEYS | {"segmentation", "uncertainty", "bald"})
    with limited_threads(record_threads(d)):
        replayed = run_episode(job, d["split"], d["episode"], agent=ReplayAgent(d["actions"])).to_dict()  # type: ignore[arg-type]
    assert replayed["timing"]["uncertainty"] > 0 and replayed["status"] == d["status"]
    assert compare(replay(d, challenge=rnd), replayed) == []  # with and without the keys: the same
    if d["versions"]["cpu"] == cpu_fingerprint():
        assert compare(d, replayed) == []
