"""Type aliases used across towerbench (one place, as in stable-baselines3's ``type_aliases``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
#: A point in the planning space (3-D end-effector position or 6-D joint vector).
State = FloatArray
#: Anytime progress callback: (elapsed seconds, best cost so far) -> None.
ProgressCallback = Callable[[float, float], None]
