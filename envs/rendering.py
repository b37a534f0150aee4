"""Rendering of the tower environments: TinyRenderer frames and the optional matplotlib window."""

from __future__ import annotations

import logging
import os
import sys
from typing import Any

import numpy as np

from towerbench.errors import ConfigError
from towerbench.types import FloatArray
from towerbench.world import World

log = logging.getLogger(__name__)

#: Colour (RGBA) of the goal marker sphere.
GOAL_COLOUR = (0.9, 0.1, 0.1, 1.0)


def check_frame_size(width: Any, height: Any) -> tuple[int, int]:
    """``(width, height)`` as ints, validated (a zero size would divide by zero in the camera's aspect ratio).

    Raises:
        ConfigError: A size that is not a positive integer.
    """
    out = []
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
            raise ConfigError(f"render {name} must be a positive integer (pixels), got {value!r}")
        out.append(int(value))
    return out[0], out[1]


def has_display() -> bool:
    """Whether a window can be opened (an interactive matplotlib backend and, on Linux, a display)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    import matplotlib
    from matplotlib import rcsetup

    backend = str(matplotlib.rcParams["backend"]).lower()
    return backend not in {b.lower() for b in rcsetup.non_interactive_bk}


class FrameRenderer:
    """Frames of the arm in its world with the goal as a red sphere, and the ``human`` window.

    Args:
        world: The environment's world (the marker is added to it on the first frame).
        width: Frame width (pixels).
        height: Frame height (pixels).
    """

    def __init__(self, world: World, width: int, height: int) -> None:
        self.world = world
        self.width, self.height = check_frame_size(width, height)
        self._goal_marker: int | None = None
        self._viewer: Any = None  # None: not opened yet; False: no display; else (figure, image)

    def frame(self, q: FloatArray, tip: FloatArray, goal: FloatArray) -> np.ndarray:
        """An ``(height, width, 3)`` uint8 image of the arm at ``q``, looking between ``tip`` and ``goal``."""
        from towerbench.render import add_marker, camera_image

        c = self.world.client
        if self._goal_marker is None:
            self._goal_marker = add_marker(self.world, goal, GOAL_COLOUR)
        c.resetBasePositionAndOrientation(self._goal_marker, np.asarray(goal).tolist(), [0.0, 0.0, 0.0, 1.0])
        self.world.set_joints(q)
        target = (np.asarray(tip) + np.asarray(goal)) / 2
        return camera_image(self.world, target, distance=1.6, width=self.width, height=self.height)

    def show(self, frame: np.ndarray, fps: float) -> None:
        """Show ``frame`` in the matplotlib window (opened on the first call); without a display, warn once."""
        if self._viewer is None:
            if not has_display():
                # a logged warning, not warnings.warn: env checkers treat any Python warning as a failure
                log.warning(
                    "render_mode='human' found no display; frames are not shown, only kept in "
                    "env.unwrapped.last_frame (use render_mode='rgb_array' to record them)"
                )
                self._viewer = False
            else:
                import matplotlib.pyplot as plt

                plt.ion()
                fig, ax = plt.subplots()
                ax.axis("off")
                self._viewer = (fig, ax.imshow(frame))
        if self._viewer:
            import matplotlib.pyplot as plt

            fig, image = self._viewer
            image.set_data(frame)
            fig.canvas.draw_idle()
            plt.pause(1.0 / fps)

    def close(self) -> None:
        """Close the window, if one was opened (idempotent)."""
        if self._viewer:
            import matplotlib.pyplot as plt

            plt.close(self._viewer[0])
        self._viewer = None
