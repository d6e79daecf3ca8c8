"""evl_bench.perception: the paper's segmentation network, its online trainer, optical-flow label
propagation and the segmentation metrics. torch is imported only inside this package, and only when
the network or the trainer is used: agents that need ``unknown_fraction`` do not pay for it."""

import importlib
from typing import Any

from evl_bench.perception.flow import (
    compute_flow,
    dis_flow,
    fb_consistent,
    geometric_flow,
    geometric_flow_pair,
)
from evl_bench.perception.metrics import (
    confusion_matrix,
    mean_iou,
    per_class_iou,
    pixel_accuracy,
    scores,
    top_k_classes,
)
from evl_bench.perception.presets import PRESETS, PerceptionPreset, get_preset
from evl_bench.perception.propagation import propagate, propagate_step, unknown_fraction

_LAZY = {
    "SegNet": "network",
    "images_to_tensor": "network",
    "OnlineSegmenter": "trainer",
    "RefineStats": "trainer",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"evl_bench.perception.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'evl_bench.perception' has no attribute {name!r}")


__all__ = [
    "PRESETS", "OnlineSegmenter", "PerceptionPreset", "RefineStats", "SegNet", "compute_flow",
    "confusion_matrix", "dis_flow", "fb_consistent", "geometric_flow", "geometric_flow_pair",
    "get_preset", "images_to_tensor", "mean_iou", "per_class_iou", "pixel_accuracy", "propagate",
    "propagate_step", "scores", "top_k_classes", "unknown_fraction",
]  # fmt: skip
