"""Online refinement of the segmentation network on a growing training set (paper, section 3.2)."""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
import torch.nn.functional as F

from evl_bench.perception.network import SegNet, images_to_tensor, resolve_device
from evl_bench.perception.presets import PerceptionPreset, get_preset
from evl_bench.taxonomy import UNKNOWN

if TYPE_CHECKING:
    from evl_bench.perception.uncertainty import ViewOutputs


@dataclass(frozen=True)
class RefineStats:
    """One refinement: SGD iterations run, pixel accuracy and loss of the last mini-batch, wall time."""

    iterations: int
    final_batch_acc: float  # nan when the last mini-batch had no labelled pixel
    loss: float
    seconds: float
    diverged: bool = False  # the loss went non-finite: the refinement was undone (see ``refine``)


def sample_batch_indices(rng: np.random.Generator, num_samples: int, batch_size: int) -> np.ndarray:
    """Indices of one mini-batch: the latest pair (``num_samples - 1``) first, then ``batch_size - 1``
    others, drawn without replacement from the older pairs when there are enough of them, otherwise
    with replacement from the whole set."""
    if num_samples < 1 or batch_size < 1:
        raise ValueError(f"need num_samples >= 1 and batch_size >= 1, got {num_samples}, {batch_size}")
    k = batch_size - 1
    if num_samples - 1 >= k:
        others = rng.choice(num_samples - 1, size=k, replace=False)
    else:
        others = rng.integers(0, num_samples, size=k)
    return np.concatenate([[num_samples - 1], others]).astype(np.int64)


def crop_scale_theta(
    rng: np.random.Generator, n: int, height: int, width: int, crop: int, scale_range: tuple[float, float]
) -> np.ndarray:
    """(n, 2, 3) affine matrices for ``F.affine_grid`` (align_corners=False): each maps a ``crop`` x
    ``crop`` output to a random square window of side ``min(crop / scale, H, W)`` inside the image."""
    scale = rng.uniform(scale_range[0], scale_range[1], size=n)
    side = np.minimum(crop / scale, min(height, width))
    x0 = rng.uniform(0.0, 1.0, size=n) * (width - side)
    y0 = rng.uniform(0.0, 1.0, size=n) * (height - side)
    theta = np.zeros((n, 2, 3), dtype=np.float32)
    theta[:, 0, 0] = side / width
    theta[:, 1, 1] = side / height
    theta[:, 0, 2] = 2.0 * (x0 + side / 2.0) / width - 1.0
    theta[:, 1, 2] = 2.0 * (y0 + side / 2.0) / height - 1.0
    return theta


def augment(images: torch.Tensor, labels: torch.Tensor, theta: torch.Tensor, crop: int):
    """Apply crop/scale windows: bilinear for the images (N,3,H,W), nearest for the labels (N,H,W)."""
    grid = F.affine_grid(theta, [images.shape[0], 1, crop, crop], align_corners=False)
    img = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)
    lab = F.grid_sample(
        labels[:, None].float(), grid, mode="nearest", padding_mode="border", align_corners=False
    )
    return img, lab[:, 0].round().long()


def labelled_cross_entropy(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, int, int]:
    """Cross-entropy averaged over labelled pixels (``UNKNOWN`` ignored) and the batch's pixel
    accuracy counts ``(loss, correct, labelled)``. With no labelled pixel the loss is 0 (no gradient)."""
    labels = labels.long()
    mask = labels != UNKNOWN
    count = int(mask.sum())
    total = F.cross_entropy(logits, labels, ignore_index=UNKNOWN, reduction="sum")
    loss = total / max(count, 1)
    correct = int(((logits.detach().argmax(1) == labels) & mask).sum())
    return loss, correct, count


class OnlineSegmenter:
    """The episode's segmentation network and its growing training set.

    Seeded: the same seed and the same sequence of ``add_and_refine`` calls give identical weights and
    predictions on the CPU. On CUDA, bilinear-resize backward uses atomics, so runs match only closely.
    """

    def __init__(self, preset: PerceptionPreset | str, seed: int, device: str = "auto") -> None:
        self.preset = get_preset(preset) if isinstance(preset, str) else preset
        self.device = resolve_device(self.preset.device if device == "auto" else device)
        self.net = SegNet(self.preset.num_classes, self.preset.widths, self.preset.batch_norm).to(self.device)
        self.reset(seed)

    def reset(self, seed: int) -> None:
        """New episode: re-initialise the weights from ``seed``, empty the training set and momentum."""
        self.seed = int(seed)
        gen = torch.Generator().manual_seed(self.seed)
        self.net.cpu().reset_parameters(gen)
        self.net.to(self.device).train()
        p = self.preset
        self.optimizer = torch.optim.SGD(
            self.net.parameters(), lr=p.lr, momentum=p.momentum, weight_decay=p.weight_decay
        )
        self.rng = np.random.default_rng([self.seed, 0x5E6])
        self._images: list[torch.Tensor] = []
        self._labels: list[torch.Tensor] = []
        self._labelled: list[int] = []
        self.history: list[RefineStats] = []

    @property
    def num_samples(self) -> int:
        return len(self._images)

    @property
    def total_iterations(self) -> int:
        return sum(s.iterations for s in self.history)

    def add(self, image: np.ndarray, labels: np.ndarray) -> None:
        """Store one (uint8 HxWx3 image, uint8 HxW labels with 255 = unknown) pair."""
        image, labels = np.asarray(image), np.asarray(labels)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"image must be uint8 (H, W, 3), got {image.dtype} {image.shape}")
        if labels.shape != image.shape[:2] or labels.dtype != np.uint8:
            raise ValueError(f"labels must be uint8 {image.shape[:2]}, got {labels.dtype} {labels.shape}")
        if self._images and image.shape[:2] != tuple(self._images[0].shape[-2:]):
            raise ValueError(
                f"image size {image.shape[:2]} differs from the set's {tuple(self._images[0].shape[-2:])}"
            )
        bad = (labels != UNKNOWN) & (labels >= self.preset.num_classes)
        if bad.any():
            raise ValueError(
                f"labels must be < {self.preset.num_classes} or {UNKNOWN}, found {int(labels[bad][0])}"
            )
        self._images.append(images_to_tensor(image, self.device)[0])
        self._labels.append(torch.from_numpy(labels.copy()).to(self.device))
        self._labelled.append(int((labels != UNKNOWN).sum()))

    def add_and_refine(self, image: np.ndarray, labels: np.ndarray) -> RefineStats:
        """Add a pair, then run SGD on mini-batches that contain it until a mini-batch's pixel accuracy
        exceeds ``acc_stop`` or ``max_iters`` iterations ran."""
        self.add(image, labels)
        return self.refine()

    def refine(self) -> RefineStats:
        """Refine on the current training set (the latest pair is in every mini-batch).

        Divergence guard: SGD at the paper's lr 0.01 with momentum 0.9 sometimes blows up (measured:
        gradient norms 1-3, then 12, 85, 863, ..., 1e6, inf, and a NaN loss within ~20 iterations), and a
        network with NaN weights predicts one class everywhere for the rest of the episode. When the
        loss is not finite, the weights and the optimizer state go back to what they were when this
        refinement started and the refinement ends (``diverged=True``): the pair stays in the training
        set, and the network keeps what it had learnt before it. A refinement whose loss stays finite
        runs exactly as without the guard (same iterations, same weights)."""
        p, start = self.preset, time.perf_counter()
        if not self._images:
            raise RuntimeError("refine() needs at least one training pair; call add_and_refine first")
        iters, acc, loss_value, diverged = 0, math.nan, math.nan, False
        if sum(self._labelled) > 0:  # otherwise there is nothing to learn from
            h, w = self._images[0].shape[-2:]
            crop = p.crop_for(min(h, w))
            before = self._checkpoint()
            self.net.train()
            while iters < p.max_iters:
                idx = sample_batch_indices(self.rng, self.num_samples, p.batch_size)
                theta = torch.from_numpy(crop_scale_theta(self.rng, len(idx), h, w, crop, p.scale_range))
                imgs = torch.stack([self._images[i] for i in idx])
                labs = torch.stack([self._labels[i] for i in idx])
                x, y = augment(imgs, labs, theta.to(self.device), crop)
                loss, correct, count = labelled_cross_entropy(self.net(x), y)
                iters += 1
                if count == 0:  # the crops caught no labelled pixel: nothing to step on
                    continue
                value = float(loss.detach())  # this mini-batch's loss, before its step
                if not math.isfinite(value):
                    self._restore(before)
                    acc, loss_value, diverged = math.nan, math.nan, True
                    break
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                acc, loss_value = correct / count, value
                if acc > p.acc_stop:
                    break
        stats = RefineStats(iters, acc, loss_value, time.perf_counter() - start, diverged)
        self.history.append(stats)
        return stats

    def _checkpoint(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Copies of the weights and the optimizer state (momentum buffers), for ``_restore``."""
        weights = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        return weights, copy.deepcopy(self.optimizer.state_dict())

    def _restore(self, checkpoint: tuple[dict[str, torch.Tensor], dict]) -> None:
        weights, optimizer = checkpoint
        self.net.load_state_dict(weights)
        self.optimizer.load_state_dict(optimizer)

    def view_outputs(
        self, image: np.ndarray, uncertainty: bool = False, bald_seed: int | None = None
    ) -> ViewOutputs:
        """S_t of one uint8 (H, W, 3) image (the floats of ``predict``) and, from the same forward pass,
        its softmax uncertainty maps and (``bald_seed``: the seed of the test-time dropout masks) its
        BALD map: an ``evl_bench.perception.uncertainty.ViewOutputs``."""
        from evl_bench.perception.uncertainty import view_outputs

        gen = None if bald_seed is None else torch.Generator().manual_seed(int(bald_seed))
        return view_outputs(self.net, image, self.device, uncertainty=uncertainty, bald_generator=gen)

    @torch.no_grad()
    def predict(self, images: np.ndarray, chunk: int = 64) -> np.ndarray:
        """uint8 (N, H, W, 3) or (H, W, 3) -> uint8 class ids (N, H, W) or (H, W)."""
        single = np.asarray(images).ndim == 3
        batch = images_to_tensor(images, "cpu")
        self.net.eval()
        out = [
            self.net(batch[i : i + chunk].to(self.device)).argmax(1).to(torch.uint8).cpu()
            for i in range(0, batch.shape[0], chunk)
        ]
        self.net.train()
        pred = torch.cat(out).numpy()
        return pred[0] if single else pred
