import numpy as np
import pytest

from evl_bench.perception.metrics import (
    confusion_matrix,
    mean_iou,
    per_class_iou,
    pixel_accuracy,
    scores,
    top_k_classes,
)

GT = np.array([[0, 0, 1], [1, 2, 255]], dtype=np.uint8)
PRED = np.array([[0, 1, 1], [1, 0, 2]], dtype=np.uint8)


def test_confusion_matrix_hand_computed():
    cm = confusion_matrix(PRED, GT, num_classes=3)
    assert cm.dtype == np.int64
    np.testing.assert_array_equal(cm, [[1, 1, 0], [0, 2, 0], [1, 0, 0]])  # rows gt, cols pred


def test_accuracy_and_iou_hand_computed():
    cm = confusion_matrix(PRED, GT, num_classes=4)
    assert pixel_accuracy(cm) == pytest.approx(3 / 5)
    iou = per_class_iou(cm)
    # class 0: tp 1, gt 2, pred 2 -> 1/3; class 1: tp 2, gt 2, pred 3 -> 2/3; class 2: 0; class 3 absent.
    np.testing.assert_allclose(iou[:3], [1 / 3, 2 / 3, 0.0])
    assert np.isnan(iou[3])
    assert mean_iou(cm) == pytest.approx(1 / 3)
    assert mean_iou(cm, classes=[0, 1]) == pytest.approx(0.5)
    assert mean_iou(cm, classes=[1, 3]) == pytest.approx(2 / 3)  # absent class skipped


def test_predicted_but_absent_class_counts_as_false_positive_only():
    gt = np.array([0, 0, 0, 0])
    pred = np.array([0, 0, 0, 5])
    cm = confusion_matrix(pred, gt, num_classes=6)
    assert mean_iou(cm) == pytest.approx(3 / 4)  # only class 0 is in the ground truth


def test_top_k_and_scores():
    counts = np.array([5, 0, 9, 5, 1])
    np.testing.assert_array_equal(top_k_classes(counts, k=3), [2, 0, 3])  # ties: lower id first
    np.testing.assert_array_equal(top_k_classes(counts, k=10), [2, 0, 3, 4])  # empty classes never
    cm = confusion_matrix(PRED, GT, num_classes=3)
    np.testing.assert_array_equal(top_k_classes(cm, k=2), [0, 1])
    s = scores(cm, top_classes=[1])
    assert s == pytest.approx({"miou": 1 / 3, "acc": 3 / 5, "miou_top10": 2 / 3})
    assert scores(cm)["miou_top10"] == pytest.approx(1 / 3)


def test_empty_and_bad_input():
    cm = confusion_matrix(np.zeros(3), np.full(3, 255), num_classes=2)
    assert cm.sum() == 0 and np.isnan(pixel_accuracy(cm)) and np.isnan(mean_iou(cm))
    with pytest.raises(ValueError, match="differ in size"):
        confusion_matrix(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="predicted ids"):
        confusion_matrix(np.array([7]), np.array([0]), num_classes=3)
    with pytest.raises(ValueError, match="ground-truth ids"):
        confusion_matrix(np.array([0]), np.array([9]), num_classes=3)
