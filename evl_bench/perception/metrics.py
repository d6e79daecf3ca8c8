"""Segmentation metrics from a confusion matrix accumulated over a set of views."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evl_bench.taxonomy import NUM_CLASSES, UNKNOWN


def confusion_matrix(
    pred: np.ndarray, gt: np.ndarray, num_classes: int = NUM_CLASSES, ignore: int = UNKNOWN
) -> np.ndarray:
    """int64 (C, C) counts, rows = ground truth, columns = prediction; pixels with gt == ignore skip.

    A prediction outside 0..C-1 on a labelled pixel is an error (raises)."""
    pred, gt = np.asarray(pred).ravel(), np.asarray(gt).ravel()
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt differ in size: {np.asarray(pred).shape} vs {np.asarray(gt).shape}")
    keep = gt != ignore
    p, g = pred[keep].astype(np.int64), gt[keep].astype(np.int64)
    if g.size and (g.min() < 0 or g.max() >= num_classes):
        raise ValueError(f"ground-truth ids must be in 0..{num_classes - 1} or {ignore}")
    if p.size and (p.min() < 0 or p.max() >= num_classes):
        raise ValueError(f"predicted ids must be in 0..{num_classes - 1}")
    return np.bincount(g * num_classes + p, minlength=num_classes * num_classes).reshape(
        num_classes, num_classes
    )


def pixel_accuracy(cm: np.ndarray) -> float:
    """Correct pixels / labelled pixels (nan for an empty matrix)."""
    total = cm.sum()
    return float(np.trace(cm) / total) if total else float("nan")


def per_class_iou(cm: np.ndarray) -> np.ndarray:
    """IoU = TP / (TP + FP + FN) per class; nan for classes absent from the ground truth."""
    tp = np.diag(cm).astype(np.float64)
    gt_count = cm.sum(axis=1)
    union = gt_count + cm.sum(axis=0) - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = tp / union
    iou[gt_count == 0] = np.nan
    return iou


def mean_iou(cm: np.ndarray, classes: Sequence[int] | np.ndarray | None = None) -> float:
    """Mean IoU over the classes present in the ground truth, or over ``classes`` (absent ones skip)."""
    iou = per_class_iou(cm)
    if classes is not None:
        iou = iou[np.asarray(classes, dtype=np.int64)]
    iou = iou[~np.isnan(iou)]
    return float(iou.mean()) if iou.size else float("nan")


def top_k_classes(cm_or_gt_counts: np.ndarray, k: int = 10) -> np.ndarray:
    """The (at most) k classes with the most ground-truth pixels, largest first (ties: lower id).

    Accepts a (C, C) confusion matrix or a (C,) vector of ground-truth pixel counts; classes with
    no pixel are never returned."""
    arr = np.asarray(cm_or_gt_counts)
    counts = arr.sum(axis=1) if arr.ndim == 2 else arr
    order = np.argsort(-counts, kind="stable")
    return order[counts[order] > 0][:k]


def scores(cm: np.ndarray, top_classes: Sequence[int] | np.ndarray | None = None) -> dict[str, float]:
    """``miou``, ``acc`` and ``miou_top10`` (over ``top_classes``, default the 10 largest in ``cm``)."""
    top = top_k_classes(cm, 10) if top_classes is None else top_classes
    return {"miou": mean_iou(cm), "acc": pixel_accuracy(cm), "miou_top10": mean_iou(cm, top)}
