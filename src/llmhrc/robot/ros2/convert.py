"""Between ROS 2 messages and numpy: images, stamps, joint trajectories (imports no ROS itself)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

ENCODINGS = {"rgb8": 3, "bgr8": 3, "32FC1": 1, "16UC1": 1}


class MessageError(ValueError):
    """A message that cannot be read as what it claims to be."""


def stamp_seconds(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def set_stamp(stamp: Any, seconds: float) -> None:
    sec = int(np.floor(seconds))
    stamp.sec = sec
    stamp.nanosec = min(999_999_999, round((seconds - sec) * 1e9))


def image_array(msg: Any) -> np.ndarray:
    """An rgb8/bgr8 image as (H, W, 3) uint8 RGB, a depth image as (H, W) float32 metres.

    Raises:
        MessageError: an unknown encoding, or a size that does not match the data.
    """
    enc = msg.encoding
    if enc not in ENCODINGS:
        raise MessageError(f"image encoding {enc!r} is not one of {', '.join(ENCODINGS)}")
    h, w = int(msg.height), int(msg.width)
    itemsize = {"rgb8": 1, "bgr8": 1, "32FC1": 4, "16UC1": 2}[enc]
    row = w * ENCODINGS[enc] * itemsize
    step = int(msg.step) or row
    data = np.frombuffer(
        bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray, memoryview)) else msg.data, dtype=np.uint8
    )
    if step < row or len(data) < step * h:
        raise MessageError(f"{enc} image {w}x{h}: {len(data)} bytes with step {step} is too short")
    rows = data[: step * h].reshape(h, step)[:, :row]
    if enc in ("rgb8", "bgr8"):
        img = rows.reshape(h, w, 3)
        return np.ascontiguousarray(img[..., ::-1] if enc == "bgr8" else img)
    if enc == "32FC1":
        dt = np.dtype("<f4") if not msg.is_bigendian else np.dtype(">f4")
        return np.ascontiguousarray(rows).view(dt).reshape(h, w).astype(np.float32)
    dt = np.dtype("<u2") if not msg.is_bigendian else np.dtype(">u2")
    return np.ascontiguousarray(rows).view(dt).reshape(h, w).astype(np.float32) / 1000.0


def fill_image(msg: Any, array: np.ndarray) -> None:
    """Fill a ``sensor_msgs/Image`` with an (H, W, 3) uint8 RGB or an (H, W) float32 depth array."""
    a = np.ascontiguousarray(array)
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.is_bigendian = 0
    if a.ndim == 3:
        msg.encoding, msg.step = "rgb8", int(a.shape[1] * 3)
        a = a.astype(np.uint8, copy=False)
    else:
        msg.encoding, msg.step = "32FC1", int(a.shape[1] * 4)
        a = a.astype("<f4", copy=False)
    msg.data = a.tobytes()


def timed_points(path: Sequence[np.ndarray], durations: Sequence[float]) -> list[tuple[float, np.ndarray]]:
    """(time from start, joint values) of each waypoint, reached ``durations[i]`` after the one before."""
    t = 0.0
    out = []
    for q, d in zip(path, durations, strict=True):
        t += float(d)
        out.append((t, np.asarray(q, dtype=float)))
    return out
