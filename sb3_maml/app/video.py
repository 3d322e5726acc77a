"""Videos of adaptation: one held-out task's episode before adaptation and after K inner steps, side by side.
With a trained ``model`` (the ``video`` extra and a GL backend)::

    from sb3_maml.app.video import adaptation_video
    video = adaptation_video(model, "door-close", "videos/", steps=1)  # videos/door-close.mp4 and .gif

Each panel is one episode of the task, rendered offscreen (see :mod:`ml10_gym.rendering` for the GL
backend), under a caption with the family, the number of inner steps k, the episode's return, whether it
succeeded and at which step it first did. The adaptation itself runs through the model's public API
(:func:`~sb3_maml.evaluation.adaptation_rollouts`, as in evaluation); each rendered episode then gets an env
of its own, made, run and closed, because several rendering Metaworld envs in one process can corrupt each
other's frames (Metaworld #448). Encoding needs the ``video`` extra (moviepy, which brings imageio-ffmpeg
and its own ffmpeg binary; Pillow for the captions and the gif).
"""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
import torch as th
from stable_baselines3.common.policies import BasePolicy

from ml10_gym import TEST_TASKS, get_task
from ml10_gym.rendering import ensure_gl_backend
from ml10_gym.tasks import GOALS_PER_FAMILY, check_family
from sb3_maml.evaluation import adaptation_rollouts
from sb3_maml.sampling import LocalSampler

logger = logging.getLogger(__name__)

Frame = npt.NDArray[np.uint8]

FPS = 30
CAPTION_HEIGHT = 34
EXTRA = "video"


@dataclass
class Episode:
    """One rendered episode: its frames and what its caption says."""

    family: str
    k: int
    frames: list[Frame] = field(repr=False)
    episode_return: float
    first_success: int | None
    """The step (counted from 1) at which ``info["success"]`` was first 1, or None."""

    @property
    def success(self) -> bool:
        return self.first_success is not None

    def caption(self) -> tuple[str, str]:
        outcome = f"success at step {self.first_success}" if self.success else "no success"
        return f"{self.family}  k={self.k}", f"return {self.episode_return:.0f}  {outcome}"


@dataclass
class AdaptationVideo:
    """What :func:`adaptation_video` wrote."""

    mp4: Path
    gif: Path
    episodes: list[Episode] = field(repr=False)
    n_frames: int

    def summary(self) -> dict[str, Any]:
        return {
            "mp4": str(self.mp4),
            "gif": str(self.gif),
            "frames": self.n_frames,
            "panels": [
                {"family": e.family, "k": e.k, "return": e.episode_return, "first_success": e.first_success}
                for e in self.episodes
            ],
        }


def _encoders() -> tuple[Any, Any]:
    """moviepy's ``ImageSequenceClip`` and Pillow's ``Image``, or an error naming the extra."""
    try:
        from moviepy import ImageSequenceClip  # type: ignore[import-untyped]
        from PIL import Image
    except ImportError as error:
        raise ImportError(
            f"videos need moviepy and Pillow: pip install 'ml10-maml[{EXTRA}]' (missing: {error.name})"
        ) from error
    return ImageSequenceClip, Image


SHADOW_SIZE = 1024
"""The side of MuJoCo's shadow map in the videos' frames, in pixels (the models' own: 4096). Frames of 224 pixels
show no difference, and without a GPU a frame renders about 1.7 times as fast (``ML10MetaEnv(shadow_size=...)``)."""


def render_episode(
    policy: BasePolicy,
    family: str,
    task: Any,
    k: int,
    *,
    seed: int = 0,
    max_episode_steps: int = 150,
    size: int = 224,
    camera_name: str | None = None,
    deterministic: bool = False,
    shadow_size: int | None = SHADOW_SIZE,
) -> Episode:
    """Run ``policy`` for one episode of ``task`` in a fresh env of its own, rendering every step.

    :param policy: an SB3 policy (e.g. ``model.policy`` or ``model.adapted_policy(params)``).
    :param family: the task's ML10 family.
    :param task: an :class:`~ml10_gym.ML10Task` of that family.
    :param k: the inner steps the policy was adapted with (for the caption).
    :param seed: seed of the env's reset and of the policy's action sampling.
    :param max_episode_steps: the episode length.
    :param size: width and height of the rendered frames in pixels.
    :param camera_name: a Metaworld camera, or None for its default view (the ``corner`` cameras render upside down).
    :param deterministic: act with the distribution's mode instead of sampling (evaluation samples).
    :param shadow_size: the side of MuJoCo's shadow map in pixels (:data:`SHADOW_SIZE`; None: the model's own).
    """
    ensure_gl_backend()
    env = gym.make(
        f"ML10-{family}-v0",
        max_episode_steps=max_episode_steps,
        render_mode="rgb_array",
        width=size,
        height=size,
        camera_name=camera_name,
        shadow_size=shadow_size,
    )
    try:
        env.unwrapped.set_task(task)  # type: ignore[attr-defined]
        obs, _ = env.reset(seed=seed)
        th.manual_seed(seed)
        frames = [np.asarray(env.render(), dtype=np.uint8)]
        total, first_success, done, step = 0.0, None, False, 0
        while not done:
            action, _ = policy.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, info = env.step(action)
            step += 1
            total += float(reward)
            if first_success is None and info.get("success", 0.0) > 0:
                first_success = step
            frames.append(np.asarray(env.render(), dtype=np.uint8))
            done = terminated or truncated
    finally:
        env.close()
    return Episode(family, k, frames, total, first_success)


def compose(episodes: list[Episode]) -> list[Frame]:
    """The episodes' frames side by side, each under its caption; a shorter episode holds its last frame."""
    _, image_module = _encoders()
    from PIL import ImageDraw, ImageFont

    font = ImageFont.load_default(size=13)
    width = episodes[0].frames[0].shape[1]
    headers = []
    for episode in episodes:
        header = image_module.new("RGB", (width, CAPTION_HEIGHT), (255, 255, 255))
        draw = ImageDraw.Draw(header)
        top, bottom = episode.caption()
        draw.text((4, 2), top, fill=(0, 0, 0), font=font)
        draw.text((4, 18), bottom, fill=(0, 110, 0) if episode.success else (150, 0, 0), font=font)
        headers.append(np.asarray(header, dtype=np.uint8))
    length = max(len(e.frames) for e in episodes)
    frames = []
    for t in range(length):
        panels = [
            np.vstack([header, e.frames[min(t, len(e.frames) - 1)]])
            for header, e in zip(headers, episodes, strict=True)
        ]
        frames.append(np.hstack(panels))
    return frames


def write_mp4(frames: list[Frame], path: Path, fps: int = FPS) -> Path:
    """Encode ``frames`` (H x W x 3, uint8) as an H.264 mp4 with moviepy's ffmpeg."""
    sequence_clip, _ = _encoders()
    clip = sequence_clip(list(frames), fps=fps)
    try:
        clip.write_videofile(
            str(path), codec="libx264", audio=False, logger=None, ffmpeg_params=["-pix_fmt", "yuv420p"]
        )
    finally:
        clip.close()
    return path


def write_gif(frames: list[Frame], path: Path, fps: int = FPS, every: int = 5, width: int = 360) -> Path:
    """A small gif: every ``every``-th frame, scaled to ``width`` pixels wide, looping."""
    _, image_module = _encoders()
    kept = frames[::every] + ([frames[-1]] if (len(frames) - 1) % every else [])
    height = round(frames[0].shape[0] * width / frames[0].shape[1])
    images = [image_module.fromarray(f).resize((width, height), image_module.Resampling.LANCZOS) for f in kept]
    palette = [im.quantize(colors=48, method=image_module.Quantize.MEDIANCUT) for im in images]
    palette[0].save(
        path, save_all=True, append_images=palette[1:], duration=round(1000 * every / fps), loop=0, optimize=True
    )
    return path


def adaptation_video(
    model: Any,
    family: str,
    out_dir: str | Path,
    *,
    task_index: int = 0,
    steps: int | None = None,
    seed: int = 0,
    max_episode_steps: int = 150,
    size: int = 224,
    gif_width: int = 360,
    benchmark_seed: int = 0,
) -> AdaptationVideo:
    """Adapt ``model`` to one held-out task and write ``<family>.mp4`` and ``<family>.gif`` into ``out_dir``.

    The left panel is the episode before adaptation (k=0), the right one after ``steps`` inner steps; both run
    the same task from the same seed.

    :param model: a :class:`~sb3_maml.MAMLTRPO` trained on ML10 (or anything with its adaptation API).
    :param family: a held-out family (``drawer-open``, ``door-close``, ``shelf-place``, ``sweep-into``,
        ``lever-pull``); a training family works too.
    :param out_dir: where to write the files (created if missing).
    :param task_index: which of the family's 50 goal variations.
    :param steps: inner steps for the right panel (default: the model's ``reported_steps``: its ``num_inner_steps``,
        1 for the multi-task control).
    :param seed: seed of the adaptation rollouts and of the rendered episodes.
    :param max_episode_steps: the episode length of adaptation and of the rendered episodes.
    :param size: each panel's width and height in pixels.
    :param gif_width: the gif's width in pixels.
    :param benchmark_seed: the ``metaworld.ML10`` seed whose goal variations the task is taken from.
    :raises ValueError: for an unknown family, a goal index outside 0-49 or ``steps`` < 1.
    """
    family = check_family(family)
    if not 0 <= task_index < GOALS_PER_FAMILY:
        raise ValueError(f"task_index must be between 0 and {GOALS_PER_FAMILY - 1}, got {task_index}")
    steps = model.reported_steps if steps is None else steps
    if steps < 1:
        raise ValueError(f"steps (inner steps of the adapted panel) must be >= 1, got {steps}")
    _encoders()  # fail before any rollout if the extra is missing
    ensure_gl_backend()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    task = get_task(family, task_index, benchmark_seed)
    # One task, stepped in this process: worker processes would take longer to start than its episodes take, and
    # the rollouts do not depend on where they are collected.
    make_env = functools.partial(gym.make, f"ML10-{family}-v0", max_episode_steps=max_episode_steps)
    with contextlib.closing(LocalSampler(make_env, model.policy)) as sampler:
        _, params = adaptation_rollouts(model, [task], num_inner_steps=steps, seed=seed, sampler=sampler)
    policies = [(0, model.policy), (steps, model.adapted_policy(params, task_index=0))]
    episodes = [
        render_episode(policy, family, task, k, seed=seed, max_episode_steps=max_episode_steps, size=size)
        for k, policy in policies
    ]
    frames = compose(episodes)
    mp4 = write_mp4(frames, out / f"{family}.mp4")
    gif = write_gif(frames, out / f"{family}.gif", width=gif_width)
    for episode in episodes:
        logger.info("%s k=%d: %s", family, episode.k, " ".join(episode.caption()[1:]))
    logger.info("wrote %s and %s (%d frames)", mp4, gif, len(frames))
    return AdaptationVideo(mp4, gif, episodes, len(frames))


def held_out_videos(
    model: Any, out_dir: str | Path, families: Sequence[str] = TEST_TASKS, **kwargs: Any
) -> list[AdaptationVideo]:
    """:func:`adaptation_video` for each of ``families`` (default: the 5 held-out ones), same keyword arguments."""
    return [adaptation_video(model, family, out_dir, **kwargs) for family in families]
