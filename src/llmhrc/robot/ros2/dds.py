"""The DDS set-up llmhrc runs ROS 2 with, applied before rclpy is first imported.

A 640×480 RGB frame (921,600 bytes) exceeds Fast DDS's default 512 KiB shared-memory segment and
goes over fragmented UDP instead (~14 ms, and most frames lost with best-effort QoS); the profile
shipped here gives shared memory an 8 MiB segment. A profile the user set
(``FASTDDS_DEFAULT_PROFILES_FILE``) is kept.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from importlib import resources
from pathlib import Path

PROFILE = "fastdds_shm.xml"
SWITCH_INTERVAL_S = 0.0005  # the GIL switch interval in a process that talks ROS 2


def prepare_environment() -> None:
    """Point Fast DDS at the shipped profile unless one is set; choose Fast DDS unless one is chosen."""
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if "FASTDDS_DEFAULT_PROFILES_FILE" not in os.environ:
        os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(resources.files(__package__) / PROFILE)


def claim_domain(first: int = 60, last: int = 101) -> tuple[int, Callable[[], None]]:
    """A DDS domain no other llmhrc process on this machine holds (a lock file per domain), and the
    call that gives it back. For a bridge and its client started together (``eval --robot ros2``).

    Raises:
        RuntimeError: every domain from ``first`` to ``last`` is held.
    """
    import fcntl
    import tempfile

    folder = Path(tempfile.gettempdir()) / "llmhrc-dds-domains"
    folder.mkdir(exist_ok=True)
    for domain in range(first, last + 1):
        f = open(folder / f"{domain}.lock", "w")  # noqa: SIM115 - held open until released
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        return domain, f.close
    raise RuntimeError(f"every DDS domain from {first} to {last} is held by another llmhrc process")


def ros_available() -> str | None:
    """None when rclpy and the message packages import; else what is missing and how to install it."""
    try:
        import control_msgs.action  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
    except ImportError as e:
        return (
            f"ROS 2 is not installed in this environment ({e.name or e}); install it with `make ros2` "
            "(the `ros2` extra and the control_msgs interfaces)"
        )
    return None
