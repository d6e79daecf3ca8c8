"""Perception presets: the paper's numbers, a CPU preset chosen by measurement, a tiny test preset."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from evl_bench.taxonomy import NUM_CLASSES


@dataclass(frozen=True)
class PerceptionPreset:
    """Every setting of the segmentation network and its online trainer.

    ``image_size`` is the square size the environment renders at. Augmentation: each training sample
    is a random square window of the image, resized to ``crop_fraction * image_size`` pixels; the
    window side is ``crop / scale`` with ``scale ~ U(scale_range)`` (clamped to the image), so
    scale > 1 zooms in and scale < 1 zooms out. Labels are resampled with nearest neighbour.
    """

    name: str
    image_size: int = 127
    widths: tuple[int, int, int] = (64, 128, 256)
    max_iters: int = 1000
    acc_stop: float = 0.95
    batch_size: int = 8
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 1e-5
    crop_fraction: float = 0.875
    scale_range: tuple[float, float] = (0.875, 1.25)
    batch_norm: bool = False
    num_classes: int = NUM_CLASSES
    device: str = "auto"

    def __post_init__(self) -> None:
        checks = [
            (self.image_size >= 8, "image_size must be >= 8"),
            (len(self.widths) == 3 and all(w >= 1 for w in self.widths), "widths must be 3 positive ints"),
            (self.max_iters >= 1, "max_iters must be >= 1"),
            (self.batch_size >= 1, "batch_size must be >= 1"),
            (0.0 < self.crop_fraction <= 1.0, "crop_fraction must be in (0, 1]"),
            (0.0 < self.scale_range[0] <= self.scale_range[1], "scale_range must be 0 < lo <= hi"),
            (self.lr > 0 and self.momentum >= 0 and self.weight_decay >= 0, "lr > 0, momentum/wd >= 0"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"PerceptionPreset {self.name!r}: {msg}")

    def crop_for(self, side: int) -> int:
        """The side of a training crop taken from images whose shorter side is ``side`` pixels."""
        return max(1, round(self.crop_fraction * side))

    @property
    def crop_size(self) -> int:
        """The training crop's side for this preset's own image size."""
        return self.crop_for(self.image_size)

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, PerceptionPreset] = {
    # Section 3.2 of the paper: 127x127 views, 64/128/256 channels, up to 1000 iterations.
    "paper": PerceptionPreset(name="paper"),
    # Chosen by measurement on 2 CPU cores (docs/perception.md, benchmarks/costs/perception.py):
    # same architecture family and stopping rule, 64x64 views, half the channels, cap 200.
    "cpu": PerceptionPreset(name="cpu", image_size=64, widths=(32, 64, 128), max_iters=200),
    # A cheaper reward model for training the RL agent: the cpu preset's network and stopping rule
    # with the refinement capped at 20 iterations. Training only, never a task's; measured to give
    # rewards uncorrelated with the cpu preset's (docs/rl-agent.md, "A cheaper reward model?").
    "rl-train": PerceptionPreset(name="rl-train", image_size=64, widths=(32, 64, 128), max_iters=20),
    # For tests only.
    "tiny": PerceptionPreset(name="tiny", image_size=32, widths=(8, 16, 32), max_iters=20),
    # For tests only: the tiny preset with 48x48 views, which Stable-Baselines3's image CNN (NatureCNN,
    # 36 px at least) takes.
    "tiny-48": PerceptionPreset(name="tiny-48", image_size=48, widths=(8, 16, 32), max_iters=20),
}


def get_preset(name: str) -> PerceptionPreset:
    """Look a preset up by name; raises KeyError listing the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown perception preset {name!r}; valid: {', '.join(sorted(PRESETS))}") from None
