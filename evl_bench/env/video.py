"""Videos of episodes from ``render()`` frames, with the encoders the locked environment has:
OpenCV's ``VideoWriter`` for MP4 (MPEG-4 part 2, ``mp4v``) and pillow's GIF writer.

Gymnasium's own ``RecordVideo`` needs moviepy, which the lock cannot hold (it pins an older pillow);
``RecordVideo`` here is a drop-in for it on this package's envs:

    from evl_bench.env.video import RecordVideo
    env = RecordVideo(gymnasium.make("evl/TinyFixedSteps-v0", render_mode="rgb_array"), "videos")
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

#: The video formats ``write_video`` writes, by file suffix.
VIDEO_FORMATS = ("mp4", "gif")


def capped_cubic_video_schedule(episode: int) -> bool:
    """Gymnasium's default episode trigger (its module imports moviepy): the cubes 0, 1, 8, 27, ...
    below 1000, then every 1000th episode."""
    if episode < 1000:
        return round(episode ** (1 / 3)) ** 3 == episode
    return episode % 1000 == 0


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write uint8 RGB frames (all of one size) as a video: ``.mp4`` with OpenCV (MPEG-4 part 2, plays
    in VLC / mpv / most players, not in web browsers) or ``.gif`` with pillow (plays everywhere).
    ValueError with the fix for an unknown suffix, no frames, or frames that are not RGB uint8."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in VIDEO_FORMATS:
        raise ValueError(f"cannot write {path.name!r}: name the video .mp4 or .gif")
    if not frames:
        raise ValueError(f"no frames to write to {path.name!r}: render with render_mode='rgb_array'")
    shape = np.shape(frames[0])
    for i, f in enumerate(frames):
        if np.shape(f) != shape or len(shape) != 3 or shape[2] != 3 or np.asarray(f).dtype != np.uint8:
            raise ValueError(
                f"frame {i} is {np.asarray(f).dtype} {np.shape(f)}: every frame must be uint8 (H, W, 3) of one size"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
        return path
    import cv2

    height, width = shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), float(fps), (width, height))
    if not writer.isOpened():
        raise RuntimeError(
            f"OpenCV cannot write {path}: check the folder is writable, or name the video .gif"
        )
    try:
        for f in frames:
            writer.write(np.ascontiguousarray(np.asarray(f)[:, :, ::-1]))  # OpenCV takes BGR
    finally:
        writer.release()
    return path


class RecordVideo(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Gymnasium's ``RecordVideo`` without moviepy: records the ``render()`` frames of the episodes
    that ``episode_trigger(episode_index)`` selects (by default Gymnasium's: episodes 0, 1, 8, 27, ...,
    then every 1000th) and writes each, when it ends or at the next ``reset`` / ``close``, as
    ``<video_folder>/<name_prefix>-episode-<index>.<video_format>`` (see ``write_video``). The env
    must be made with ``render_mode="rgb_array"``; ``fps`` defaults to its ``render_fps``.
    ``paths`` lists the videos written."""

    def __init__(
        self,
        env: gym.Env,
        video_folder: str | Path,
        episode_trigger: Callable[[int], bool] | None = None,
        name_prefix: str = "rl-video",
        fps: float | None = None,
        video_format: str = "mp4",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, video_folder=str(video_folder), episode_trigger=episode_trigger, name_prefix=name_prefix,
            fps=fps, video_format=video_format,
        )  # fmt: skip
        gym.Wrapper.__init__(self, env)
        if env.render_mode != "rgb_array":
            raise ValueError(
                f"RecordVideo records rgb_array frames, but the env's render_mode is {env.render_mode!r}: "
                "make it with render_mode='rgb_array'"
            )
        if video_format not in VIDEO_FORMATS:
            raise ValueError(f"video_format must be one of {list(VIDEO_FORMATS)}, got {video_format!r}")
        self.video_folder = Path(video_folder)
        self.episode_trigger = episode_trigger or capped_cubic_video_schedule
        self.name_prefix, self.video_format = name_prefix, video_format
        self.fps = float(fps if fps is not None else env.metadata.get("render_fps", 4))
        self.episode_id = -1
        self.recording = False
        self.frames: list[np.ndarray] = []
        self.paths: list[Path] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._write()  # an episode stopped before its end
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode_id += 1
        self.recording = bool(self.episode_trigger(self.episode_id))
        if self.recording:
            self._capture()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.recording:
            self._capture()
            if terminated or truncated:
                self._write()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._write()
        super().close()

    def _capture(self) -> None:
        frame = self.env.render()
        if frame is not None:
            self.frames.append(np.asarray(frame).copy())

    def _write(self) -> None:
        if self.recording and self.frames:
            name = f"{self.name_prefix}-episode-{self.episode_id}.{self.video_format}"
            self.paths.append(write_video(self.frames, self.video_folder / name, self.fps))
        self.recording, self.frames = False, []
