import dataclasses

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from evl_bench.perception import trainer as trainer_mod
from evl_bench.perception.network import SegNet, images_to_tensor
from evl_bench.perception.presets import PRESETS, PerceptionPreset, get_preset
from evl_bench.perception.trainer import (
    OnlineSegmenter,
    crop_scale_theta,
    labelled_cross_entropy,
    sample_batch_indices,
)
from evl_bench.taxonomy import UNKNOWN

TINY = PRESETS["tiny"]


def _scene(seed: int, size: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Three vertical bands of classes 3, 7, 11, each with its own colour plus noise."""
    rng = np.random.default_rng(seed)
    labels = np.full((size, size), 3, np.uint8)
    cut1, cut2 = rng.integers(6, 14), rng.integers(18, 26)
    labels[:, cut1:cut2], labels[:, cut2:] = 7, 11
    colours = {3: (200, 40, 40), 7: (40, 200, 40), 11: (40, 40, 200)}
    img = np.zeros((size, size, 3), np.float64)
    for c, col in colours.items():
        img[labels == c] = col
    img += rng.normal(0, 10, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), labels


def test_segnet_shapes_and_errors():
    net = SegNet(num_classes=5, widths=(4, 8, 16))
    out = net(torch.zeros(2, 3, 31, 29))
    assert out.shape == (2, 5, 31, 29)
    assert len(net.heads) == 3 and [b[0].stride for b in net.blocks] == [(2, 2)] * 3
    assert sum(isinstance(m, torch.nn.Conv2d) and m.kernel_size == (3, 3) for m in net.modules()) == 9
    with pytest.raises(ValueError, match="widths"):
        SegNet(widths=(4, 8))
    x = images_to_tensor(np.zeros((2, 4, 5, 3), np.uint8))
    assert x.shape == (2, 3, 4, 5) and x.dtype == torch.float32
    with pytest.raises(TypeError, match="uint8"):
        images_to_tensor(np.zeros((4, 5, 3)))


def test_presets():
    p = get_preset("paper")
    assert (p.image_size, p.widths, p.max_iters, p.acc_stop, p.batch_size) == (
        127,
        (64, 128, 256),
        1000,
        0.95,
        8,
    )
    assert (p.lr, p.momentum, p.weight_decay) == (0.01, 0.9, 1e-5)
    assert set(PRESETS) == {"paper", "cpu", "rl-train", "tiny", "tiny-48"} and TINY.image_size == 32
    with pytest.raises(KeyError, match="valid: cpu, paper, rl-train, tiny"):
        get_preset("gpu")
    with pytest.raises(ValueError, match="crop_fraction"):
        PerceptionPreset(name="bad", crop_fraction=1.5)


def test_sample_batch_indices():
    rng = np.random.default_rng(0)
    for n in (1, 3, 8, 20):
        for _ in range(20):
            idx = sample_batch_indices(rng, n, 8)
            assert len(idx) == 8 and idx[0] == n - 1 and idx.min() >= 0 and idx.max() < n
            if n >= 8:
                assert len(set(idx.tolist())) == 8  # enough pairs: no repeats


def test_identity_augmentation_keeps_labels():
    theta = torch.from_numpy(crop_scale_theta(np.random.default_rng(0), 2, 16, 16, 16, (1.0, 1.0)))
    labels = torch.from_numpy(np.random.default_rng(1).integers(0, 40, (2, 16, 16)).astype(np.uint8))
    imgs = torch.rand(2, 3, 16, 16)
    x, y = trainer_mod.augment(imgs, labels, theta, 16)
    assert torch.equal(y, labels.long()) and torch.allclose(x, imgs, atol=1e-5)
    theta = torch.from_numpy(crop_scale_theta(np.random.default_rng(0), 4, 16, 16, 12, (0.8, 1.5)))
    _, y = trainer_mod.augment(imgs[:1].expand(4, -1, -1, -1), labels[:1].expand(4, -1, -1), theta, 12)
    assert y.shape == (4, 12, 12) and set(y.unique().tolist()) <= set(labels[0].unique().tolist())


def test_unknown_pixels_get_no_gradient():
    torch.manual_seed(0)
    logits = torch.randn(2, 5, 4, 4, requires_grad=True)
    labels = torch.randint(0, 5, (2, 4, 4))
    labels[0, :2] = UNKNOWN
    loss, correct, count = labelled_cross_entropy(logits, labels)
    loss.backward()
    unknown = (labels == UNKNOWN)[:, None].expand_as(logits)
    assert count == 24 and (logits.grad[unknown] == 0).all() and (logits.grad[~unknown] != 0).any()
    keep = labels != UNKNOWN
    expected = F.cross_entropy(logits.detach().permute(0, 2, 3, 1)[keep], labels[keep])
    assert loss.item() == pytest.approx(expected.item(), rel=1e-6)  # averaged over labelled pixels
    assert correct == int((logits.detach().argmax(1) == labels)[keep].sum())
    empty, _, n = labelled_cross_entropy(logits, torch.full_like(labels, UNKNOWN))
    assert n == 0 and empty.item() == 0.0


def test_overfits_one_image_and_stops_early():
    preset = dataclasses.replace(TINY, max_iters=300)
    seg = OnlineSegmenter(preset, seed=0, device="cpu")
    img, lab = _scene(0)
    stats = seg.add_and_refine(img, lab)
    assert stats.iterations < preset.max_iters and stats.final_batch_acc > 0.95
    assert (seg.predict(img[None])[0] == lab).mean() > 0.9
    assert seg.num_samples == 1 and seg.total_iterations == stats.iterations


def test_latest_pair_in_every_minibatch(monkeypatch):
    seen: list[tuple[int, np.ndarray]] = []

    def recording(rng, n, b):
        idx = sample_batch_indices(rng, n, b)
        seen.append((n, idx))
        return idx

    monkeypatch.setattr(trainer_mod, "sample_batch_indices", recording)
    seg = OnlineSegmenter(dataclasses.replace(TINY, max_iters=5, acc_stop=1.1), seed=1, device="cpu")
    for i in range(4):
        seg.add_and_refine(*_scene(i))
    assert len(seen) == 20 and all(idx[0] == n - 1 and len(idx) == 8 for n, idx in seen)
    assert [n for n, _ in seen] == [1] * 5 + [2] * 5 + [3] * 5 + [4] * 5


def test_unlabelled_pair_is_stored_without_crash():
    seg = OnlineSegmenter(TINY, seed=0, device="cpu")
    img, lab = _scene(0)
    stats = seg.add_and_refine(img, np.full_like(lab, UNKNOWN))
    assert seg.num_samples == 1 and stats.iterations == 0 and np.isnan(stats.final_batch_acc)
    assert seg.add_and_refine(img, lab).iterations > 0


def test_deterministic_with_seed():
    def run(seed: int) -> tuple[dict, np.ndarray]:
        seg = OnlineSegmenter(TINY, seed=seed, device="cpu")
        for i in range(3):
            seg.add_and_refine(*_scene(i))
        return seg.net.state_dict(), seg.predict(np.stack([_scene(9)[0]]))

    (w1, p1), (w2, p2), (w3, _) = run(5), run(5), run(6)
    assert all(torch.equal(w1[k], w2[k]) for k in w1) and np.array_equal(p1, p2)
    assert not torch.equal(w1["blocks.0.0.weight"], w3["blocks.0.0.weight"])
    seg = OnlineSegmenter(TINY, seed=6, device="cpu")
    seg.add_and_refine(*_scene(0))
    seg.reset(5)
    assert seg.num_samples == 0
    for i in range(3):
        seg.add_and_refine(*_scene(i))
    assert all(torch.equal(w1[k], seg.net.state_dict()[k]) for k in w1)


def test_bad_input_errors():
    seg = OnlineSegmenter(TINY, seed=0, device="cpu")
    img, lab = _scene(0)
    with pytest.raises(ValueError, match="labels must be < 40"):
        seg.add_and_refine(img, np.full_like(lab, 41))
    with pytest.raises(ValueError, match="labels must be uint8"):
        seg.add_and_refine(img, lab[:5])
    seg.add_and_refine(img, lab)
    with pytest.raises(ValueError, match="differs"):
        seg.add_and_refine(*_scene(1, size=24))
    with pytest.raises(RuntimeError, match="at least one"):
        OnlineSegmenter(TINY, seed=0, device="cpu").refine()


def _weights(seg: OnlineSegmenter) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in seg.net.state_dict().items()}


def test_a_diverging_refinement_is_undone_and_the_next_one_starts_from_before_it():
    seg = OnlineSegmenter(dataclasses.replace(TINY, max_iters=50, acc_stop=1.1), seed=0, device="cpu")
    first = seg.add_and_refine(*_scene(0))  # lr 0.01: finite
    assert not first.diverged and np.isfinite(first.loss)
    before, momentum = _weights(seg), seg.optimizer.state_dict()["state"][0]["momentum_buffer"].clone()
    for group in seg.optimizer.param_groups:
        group["lr"] = 1e6  # certain to blow up within a few iterations
    blown = seg.add_and_refine(*_scene(1))
    assert blown.diverged and 1 < blown.iterations < 50 and np.isnan(blown.loss)
    after = _weights(seg)
    assert all(torch.equal(before[k], after[k]) for k in before)  # back to the weights before it
    assert torch.equal(seg.optimizer.state_dict()["state"][0]["momentum_buffer"], momentum)
    assert seg.num_samples == 2  # the pair stays in the training set
    pred = seg.predict(np.stack([_scene(0)[0]]))
    assert (pred[0] == _scene(0)[1]).mean() > 0.5  # still the network of the first refinement
    for group in seg.optimizer.param_groups:
        group["lr"] = 0.01
    again = seg.add_and_refine(*_scene(2))
    assert not again.diverged and np.isfinite(again.loss) and again.iterations == 50


def test_the_guard_changes_nothing_while_the_loss_is_finite(monkeypatch):
    """The same seed and pairs give the same weights with the guard's checkpoint and check as without
    them (an unguarded copy of the loop, as before the guard)."""

    def unguarded(self):
        p = self.preset
        h, w = self._images[0].shape[-2:]
        crop = p.crop_for(min(h, w))
        iters = 0
        while iters < p.max_iters:
            idx = sample_batch_indices(self.rng, self.num_samples, p.batch_size)
            theta = torch.from_numpy(crop_scale_theta(self.rng, len(idx), h, w, crop, p.scale_range))
            imgs = torch.stack([self._images[i] for i in idx])
            labs = torch.stack([self._labels[i] for i in idx])
            x, y = trainer_mod.augment(imgs, labs, theta, crop)
            loss, correct, count = labelled_cross_entropy(self.net(x), y)
            iters += 1
            if count == 0:
                continue
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            if correct / count > p.acc_stop:
                break

    def run(refine) -> dict[str, torch.Tensor]:
        seg = OnlineSegmenter(dataclasses.replace(TINY, max_iters=30), seed=3, device="cpu")
        for i in range(4):
            seg.add(*_scene(i))
            refine(seg)
        return _weights(seg)

    guarded, plain = run(OnlineSegmenter.refine), run(unguarded)
    assert all(torch.equal(guarded[k], plain[k]) for k in guarded)
