"""The network's uncertainty about a view: softmax entropy, max-probability and margin per pixel, and
a Monte-Carlo-dropout mutual information (BALD) map, computed in the forward pass that gives S_t.

``view_outputs`` runs the network once on one image, exactly as ``OnlineSegmenter.predict`` does (the
same input tensor, eval mode, no gradient), so the segmentation it returns is S_t bit for bit; from
the same logits it derives the softmax maps. The network (section 3.2 of the paper) has no dropout
layer, so the BALD map applies test-time dropout (Gal, Islam & Ghahramani 2017) only here: to the
three blocks' feature maps that the 1x1 heads read, ``samples`` times, with a ``torch.Generator``
seeded by the caller. The trained weights, their forward pass and every other random stream are left
as they are: nothing here draws from numpy's or torch's global generators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from evl_bench.perception.network import SegNet, images_to_tensor

#: Channels of the ``uncertainty`` observation, in order.
UNCERTAINTY_CHANNELS = ("entropy", "max_probability", "margin")
#: Test-time dropout of the BALD map: drop probability and number of Monte-Carlo samples.
BALD_DROPOUT = 0.5
BALD_SAMPLES = 8


@dataclass(frozen=True)
class ViewOutputs:
    """What one forward pass gives for one view: S_t (H, W) uint8, and when asked for the softmax maps
    (3, H, W) float32 (``UNCERTAINTY_CHANNELS``) and the BALD map (H, W) float32."""

    segmentation: np.ndarray
    uncertainty: np.ndarray | None = None
    bald: np.ndarray | None = None


def softmax_maps(logits: torch.Tensor) -> torch.Tensor:
    """(N, C, H, W) logits -> (N, 3, H, W): per-pixel entropy of the softmax in nats (0 .. ln C), the
    largest class probability (1/C .. 1) and the margin between the two largest (0 .. 1)."""
    logp = F.log_softmax(logits.float(), dim=1)
    p = logp.exp()
    entropy = -(p * logp).sum(1)
    top2 = p.topk(2, dim=1).values if p.shape[1] > 1 else torch.cat([p, torch.zeros_like(p)], 1)
    return torch.stack([entropy.clamp_min(0.0), top2[:, 0], top2[:, 0] - top2[:, 1]], 1)


def entropy_of(p: torch.Tensor) -> torch.Tensor:
    """Entropy in nats over dim 1 of probabilities ``p`` (0 log 0 = 0)."""
    return -(p * p.clamp_min(1e-30).log()).sum(1)


def mutual_information(probs: torch.Tensor) -> torch.Tensor:
    """BALD's score from (T, N, C, H, W) Monte-Carlo softmax samples: H[mean p] - mean H[p], (N, H, W),
    clipped at 0 (it is >= 0 exactly; rounding can give -1e-7)."""
    return (entropy_of(probs.mean(0)) - entropy_of(probs.flatten(0, 1)).view(probs.shape[:2] + probs.shape[3:]).mean(0)).clamp_min(0.0)  # fmt: skip


def max_entropy(num_classes: int) -> float:
    """The largest per-pixel entropy over ``num_classes`` classes (ln C nats)."""
    return math.log(num_classes)


@torch.no_grad()
def view_outputs(
    net: SegNet,
    image: np.ndarray,
    device: torch.device | str,
    uncertainty: bool = False,
    bald_generator: torch.Generator | None = None,
    samples: int = BALD_SAMPLES,
    dropout: float = BALD_DROPOUT,
) -> ViewOutputs:
    """S_t of the uint8 (H, W, 3) ``image``, with the softmax maps (``uncertainty``) and the BALD map
    (when ``bald_generator`` is given: ``samples`` test-time dropout masks drawn from it)."""
    batch = images_to_tensor(np.asarray(image)[None], "cpu")
    feats: list[torch.Tensor] = []
    hooks = (
        [b.register_forward_hook(lambda _m, _i, out: feats.append(out)) for b in net.blocks]
        if bald_generator is not None
        else []
    )
    was_training = net.training
    net.eval()
    try:
        logits = net(batch.to(device))
    finally:
        for h in hooks:
            h.remove()
        net.train(was_training)
    seg = logits.argmax(1).to(torch.uint8).cpu().numpy()[0]
    maps = softmax_maps(logits).cpu().numpy()[0].astype(np.float32) if uncertainty else None
    bald = None
    if bald_generator is not None:
        bald = mc_dropout_bald(net, feats, tuple(logits.shape[-2:]), bald_generator, samples, dropout)
    return ViewOutputs(seg, maps, bald)


def mc_dropout_bald(
    net: SegNet,
    feats: list[torch.Tensor],
    size: tuple[int, int],
    generator: torch.Generator,
    samples: int,
    dropout: float,
) -> np.ndarray:
    """The BALD map (H, W) float32 from the blocks' feature maps of one image: each sample drops every
    feature of each block with probability ``dropout`` (scaling the rest by 1 / (1 - dropout)) before
    the block's head, and sums the heads' upsampled logits as the network does."""
    if samples < 2 or not 0.0 < dropout < 1.0:
        raise ValueError(f"BALD needs samples >= 2 and 0 < dropout < 1, got {samples}, {dropout}")
    probs = []
    for _ in range(samples):
        out: torch.Tensor | None = None
        for f, head in zip(feats, net.heads, strict=True):
            keep = torch.rand(f.shape, generator=generator).to(f.device) >= dropout
            logits = head(f * keep / (1.0 - dropout))
            pred = F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
            out = pred if out is None else out + pred
        assert out is not None
        probs.append(F.softmax(out.float(), dim=1))
    return mutual_information(torch.stack(probs)).cpu().numpy()[0].astype(np.float32)
