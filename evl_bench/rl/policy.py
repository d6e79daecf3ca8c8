"""The RL agent's base processor (section 3.3 of the paper) as a stable-baselines3 features extractor.

The state is s_t = {I_t, S_t, P_t, F_t}; pose is never an input.

- ``phi_img``: a 4-layer conv net over the depth-wise concatenation of the image I_t, the predicted
  segmentation S_t and the propagated annotation P_t, giving a 512-vector.
- ``phi_res``: a 2-layer conv net over the deep feature map F_t of the image, giving a 512-vector.

Their concatenation (1024 long) is the input of the LSTM with 256 cells, which sb3-contrib's
``RecurrentPPO`` supplies (``lstm_hidden_size=256``); the policy head is its action net, a fully
connected layer followed by a 7-way softmax (a ``Categorical`` over the action logits).

S_t and P_t are class maps (0..39, and 255 = unknown in P_t). They are encoded per pixel either as
the colour of the class (3 channels, as the paper's 3-channel renderings) or one-hot (41 channels);
unknown gets its own code in both (black colour, which no class colour is; its own one-hot channel).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from evl_bench.taxonomy import NUM_CLASSES, palette

EMBED_DIM = 512
LSTM_HIDDEN = 256
ENCODINGS = ("colour", "onehot")


def label_code_table(encoding: str) -> torch.Tensor:
    """A (256, C) lookup table from a label value to its per-pixel code.

    ``colour``: class colour in [0, 1]^3, unknown (and any value outside 0..39) black.
    ``onehot``: 40 class channels + 1 unknown channel.
    """
    if encoding == "colour":
        table = torch.zeros(256, 3)
        table[:NUM_CLASSES] = torch.tensor(palette(), dtype=torch.float32) / 255.0
    elif encoding == "onehot":
        table = torch.zeros(256, NUM_CLASSES + 1)
        table[:NUM_CLASSES, :NUM_CLASSES] = torch.eye(NUM_CLASSES)
        table[NUM_CLASSES:, NUM_CLASSES] = 1.0
    else:
        raise ValueError(f"label encoding must be one of {ENCODINGS}, got {encoding!r}")
    return table


def encode_labels(labels: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """Encode a (B, H, W) map of label values (any dtype, 0..255) as (B, C, H, W) codes."""
    idx = labels.round().long().clamp(0, 255)
    return table[idx].permute(0, 3, 1, 2)


def _channels_first(image: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) from (B, 3, H, W) or (B, H, W, 3) (sb3 transposes uint8 images itself)."""
    return image if image.shape[1] == 3 else image.permute(0, 3, 1, 2)


class PhiImg(nn.Module):
    """4 conv layers over the concatenation (I_t, S_t[, P_t]) -> 512."""

    def __init__(self, in_channels: int, image_hw: tuple[int, int]):
        super().__init__()
        self.convs = nn.Sequential(
            nn.Conv2d(in_channels, 32, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(64, 128, 3, stride=1, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        if min(image_hw) < 16:
            raise ValueError(f"phi_img needs images of at least 16x16 pixels, got {image_hw}")
        with torch.no_grad():
            n = self.convs(torch.zeros(1, in_channels, *image_hw)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, EMBED_DIM), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.convs(x))


class PhiRes(nn.Module):
    """2 conv layers over the deep feature map F_t (C, h, w) -> 512."""

    def __init__(self, feature_shape: tuple[int, int, int]):
        super().__init__()
        c, h, w = feature_shape
        self.convs = nn.Sequential(
            nn.Conv2d(c, 256, 1),
            nn.ReLU(),
            nn.Conv2d(256, 128, 3, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.fc = nn.Sequential(nn.Linear(128 * h * w, EMBED_DIM), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.convs(x))


def policy_observation_keys(use_phi_img: bool, use_phi_res: bool, use_propagated: bool) -> tuple[str, ...]:
    """The observation keys a policy variant reads (pose, depth, collided never)."""
    keys: list[str] = []
    if use_phi_img:
        keys += ["image", "segmentation"] + (["propagated"] if use_propagated else [])
    if use_phi_res:
        keys.append("features")
    if not keys:
        raise ValueError("a policy needs phi_img or phi_res (both are disabled)")
    return tuple(keys)


def _shape(space: gym.Space) -> tuple[int, ...]:
    if space.shape is None:
        raise ValueError(f"observation space {space} has no shape")
    return space.shape


class EVLFeaturesExtractor(BaseFeaturesExtractor):
    """phi_img and phi_res side by side; the output (512 or 1024 long) feeds sb3's LSTM.

    ``use_propagated=False`` drops P_t from phi_img's input (the "no Collect, no P_t" ablation).
    """

    label_table: torch.Tensor  # a buffer (label id -> code), registered when phi_img is used

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        use_phi_img: bool = True,
        use_phi_res: bool = True,
        use_propagated: bool = True,
        label_encoding: str = "colour",
    ):
        keys = policy_observation_keys(use_phi_img, use_phi_res, use_propagated)
        missing = [k for k in keys if k not in observation_space.spaces]
        if missing:
            raise ValueError(f"observation space lacks {missing}; it has {list(observation_space.spaces)}")
        super().__init__(observation_space, EMBED_DIM * (int(use_phi_img) + int(use_phi_res)))
        self.use_propagated = use_propagated
        self.phi_img: PhiImg | None = None
        self.phi_res: PhiRes | None = None
        if use_phi_img:
            table = label_code_table(label_encoding)
            self.register_buffer("label_table", table, persistent=False)
            shape = _shape(observation_space["image"])
            hw = (shape[1], shape[2]) if shape[0] == 3 else (shape[0], shape[1])
            n_maps = 2 if use_propagated else 1
            self.phi_img = PhiImg(3 + n_maps * table.shape[1], hw)
        if use_phi_res:
            c, h, w = _shape(observation_space["features"])
            self.phi_res = PhiRes((c, h, w))

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = []
        if self.phi_img is not None:
            maps = [observations["segmentation"]] + (
                [observations["propagated"]] if self.use_propagated else []
            )
            x = torch.cat(
                [_channels_first(observations["image"])] + [encode_labels(m, self.label_table) for m in maps],
                dim=1,
            )
            parts.append(self.phi_img(x))
        if self.phi_res is not None:
            parts.append(self.phi_res(observations["features"]))
        return torch.cat(parts, dim=1)


def policy_kwargs(
    use_phi_img: bool = True,
    use_phi_res: bool = True,
    use_propagated: bool = True,
    label_encoding: str = "colour",
) -> dict:
    """``policy_kwargs`` for ``RecurrentPPO("MultiInputLstmPolicy", ...)``: the paper's network.

    The actor's head is a single linear layer on the 256-cell LSTM output (``net_arch`` empty)
    followed by the softmax of the categorical distribution; the critic has its own LSTM over the
    shared features (sb3-contrib's default) and a linear value head.
    """
    return dict(
        features_extractor_class=EVLFeaturesExtractor,
        features_extractor_kwargs=dict(
            use_phi_img=use_phi_img,
            use_phi_res=use_phi_res,
            use_propagated=use_propagated,
            label_encoding=label_encoding,
        ),
        lstm_hidden_size=LSTM_HIDDEN,
        n_lstm_layers=1,
        net_arch=dict(pi=[], vf=[]),
        normalize_images=True,
    )


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))


def as_numpy_action(action: np.ndarray | int) -> int:
    """An sb3 action (0-d or 1-element array) as a plain int."""
    return int(np.asarray(action).reshape(-1)[0])


def predict_step(
    policy: Any, observation: dict[str, np.ndarray], state: Any, start: bool, deterministic: bool
) -> tuple[int, Any]:
    """One step of a recurrent sb3 policy along an episode: (action, the LSTM state to pass next)."""
    action, state = policy.predict(
        observation, state=state, episode_start=np.array([start]), deterministic=deterministic
    )
    return as_numpy_action(action), state
