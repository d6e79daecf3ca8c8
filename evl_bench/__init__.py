"""evl-bench: a benchmark for embodied visual active learning."""

__version__ = "0.1.0"
