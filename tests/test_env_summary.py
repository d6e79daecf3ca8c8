"""The env -> runner seam: an EpisodeSummary becomes the record's fields, and nothing else passes."""

import dataclasses
import json

import pytest

from evl_bench.env.summary import RECORD_FIELDS, CurvePoint, EpisodeSummary, Metrics
from evl_bench.runner.episode import _fill_from_summary, _summary_of
from evl_bench.runner.records import EpisodeRecord, RecordError, validate


def summary(**changes) -> EpisodeSummary:
    s = EpisodeSummary(
        task_id="evl/FixedBudget-v0", task_hash="sha256:abc", protocol="fixed_budget", split="val", episode=3,
        house_seed=2001, start_index=1, metrics=Metrics(miou=0.25, acc=0.5, miou_top10=0.3), n_annotations=2,
        n_collects=1, n_steps=7, privileged=["pose"], total_reward=0.1, timing={"render": 0.5},
        curve=[CurvePoint(step=0, n_ann=0, n_coll=0, miou=0.1, acc=0.2), CurvePoint(step=7, n_ann=2, n_coll=1, miou=0.25, acc=0.5)],
    )  # fmt: skip
    return dataclasses.replace(s, **changes)


def blank_record(**changes) -> EpisodeRecord:
    base = dict(task_id="evl/FixedBudget-v0", task_hash="sha256:abc", split="val", episode=3, agent="a",
                agent_identity={"name": "a", "version": "1", "sha256": "sha256:0", "source": "file"})  # fmt: skip
    return EpisodeRecord(**{**base, **changes})


def test_every_record_field_of_the_summary_reaches_the_record():
    s, record = summary(), blank_record()
    assert set(RECORD_FIELDS) <= {f.name for f in dataclasses.fields(EpisodeRecord)}
    _fill_from_summary(record, _summary_of({"episode_summary": s}, 3))
    assert {k: getattr(record, k) for k in RECORD_FIELDS} == {k: s.to_dict()[k] for k in RECORD_FIELDS}
    validate(record.to_dict())
    assert (
        json.loads(json.dumps(s.to_dict())) == s.to_dict()
    )  # plain JSON, as records schema v2 will store it


def test_anything_but_the_summary_of_the_asked_episode_is_a_bug_of_the_env():
    with pytest.raises(RuntimeError, match="without an EpisodeSummary .* is dict"):
        _summary_of({"episode_summary": summary().to_dict()}, 3)
    with pytest.raises(RuntimeError, match="without an EpisodeSummary .* is NoneType"):
        _summary_of({}, 3)
    for wrong in ({"episode": 4}, {"task_hash": "sha256:old"}, {"split": "test"}):
        with pytest.raises(RuntimeError, match="the runner asked for"):
            _fill_from_summary(blank_record(), summary(**wrong))


def test_a_record_with_an_unknown_protocol_is_rejected():
    d = blank_record(protocol="fixed_time", status="error", error="boom").to_dict()
    with pytest.raises(RecordError, match="protocol must be one of"):
        validate(d)
    validate({**d, "protocol": None})  # records made before the field existed
