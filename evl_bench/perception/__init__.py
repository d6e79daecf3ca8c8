"""evl_bench.perception: the paper's segmentation network, its online trainer, optical-flow label
propagation and the segmentation metrics. torch is imported only inside this package."""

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
from evl_bench.perception.network import SegNet, images_to_tensor
from evl_bench.perception.presets import PRESETS, PerceptionPreset, get_preset
from evl_bench.perception.propagation import propagate, propagate_step, unknown_fraction
from evl_bench.perception.trainer import OnlineSegmenter, RefineStats

__all__ = [
    "PRESETS", "OnlineSegmenter", "PerceptionPreset", "RefineStats", "SegNet", "compute_flow",
    "confusion_matrix", "dis_flow", "fb_consistent", "geometric_flow", "geometric_flow_pair",
    "get_preset", "images_to_tensor", "mean_iou", "per_class_iou", "pixel_accuracy", "propagate",
    "propagate_step", "scores", "top_k_classes", "unknown_fraction",
]  # fmt: skip
