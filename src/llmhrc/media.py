"""Pictures and videos for people: depth colouring, side-by-side images, MP4/GIF writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# a perceptually ordered ramp (dark blue → teal → yellow), interpolated
_RAMP = np.array(
    [[48, 18, 59], [65, 69, 171], [42, 128, 228], [26, 187, 187], [110, 222, 97], [236, 215, 53], [250, 250, 200]],
    float,
)


def colorize_depth(depth: np.ndarray, near: float = 0.3, far: float = 3.0) -> np.ndarray:
    """(H, W) metres → (H, W, 3) uint8; invalid (0 or beyond far) is black."""
    t = np.clip((depth - near) / (far - near), 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(t.astype(int), len(_RAMP) - 2)
    f = (t - i)[..., None]
    rgb = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    rgb[(depth <= 0) | (depth > far)] = 0
    return rgb.astype(np.uint8)


def side_by_side(*images: np.ndarray) -> np.ndarray:
    return np.concatenate(images, axis=1)


def save_image(path: str | Path, image: np.ndarray) -> Path:
    import imageio.v3 as iio

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(p, image)
    return p


def save_video(path: str | Path, frames: list[np.ndarray], fps: float = 10.0) -> Path:
    """Write frames as MP4 (H.264 via imageio-ffmpeg) or GIF, by the file's suffix."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("no frames to write: did the run render any?")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix.lower() == ".gif":
        imageio.mimsave(p, frames, duration=1.0 / fps, loop=0)
    else:
        with imageio.get_writer(p, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for f in frames:
                w.append_data(f)
    return p
