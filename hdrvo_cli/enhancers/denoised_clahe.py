"""``denoised-clahe``: CLAHE for feature VO on a frame whose noise was first brought down to
a target level, so that local equalization raises the scene's contrast and not its noise.

Measured on the VO benchmark (docs/vo-benchmark.md): CLAHE alone gives ORB-SLAM3 its best
maps on the real rows and loses it in the noisy synthetic rooms, where it turns the render
noise into corners; a fixed-strength pre-filter keeps the rooms and loses the dark real rows,
whose texture is near their noise. Filtering each frame down to one noise level keeps both
on the benchmark; in held-out rooms it still loses ORB-SLAM3 after a light switch more
often than tone-net-feature, which stays the recommendation for feature VO.
"""

from __future__ import annotations

import numpy as np

from ..errors import HdrvoError
from ..tone.denoise import target_denoise
from .classical import Clahe, gray_frame

NOISE_TARGET = 3.0 / 255.0  # the noise (std, [0, 1] units) a frame keeps before CLAHE
CLIP_LIMIT = 2.0
TILES = (8, 6)  # columns x rows: near-square tiles on 4:3 and 752x480 frames


class DenoisedClahe(Clahe):
    """``(H, W)`` float32 [0, 1] -> ``(H, W)`` float32 [0, 1] (256 levels): the frame
    filtered by :func:`tone.denoise.target_denoise` to ``noise_target`` (a noise standard
    deviation in [0, 1] units, > 0; a frame no noisier passes unchanged), then OpenCV CLAHE
    at ``clip_limit`` and ``tiles`` (see :class:`classical.Clahe`). No state: each frame on
    its own."""

    name = "denoised-clahe"

    def __init__(self, noise_target: float = NOISE_TARGET, clip_limit: float = CLIP_LIMIT,
                 tiles: int | tuple[int, int] = TILES) -> None:
        if not noise_target > 0:
            raise HdrvoError(f"denoised-clahe noise target must be > 0, got {noise_target}")
        super().__init__(clip_limit, tiles)
        self.noise_target = float(noise_target)

    def settings(self) -> dict[str, float | str]:
        return {"noise_target": self.noise_target, "clip_limit": self.clip_limit,
                "tiles": f"{self.tiles[0]}x{self.tiles[1]}"}

    def __call__(self, image: np.ndarray, noise: float | None = None) -> np.ndarray:
        """``noise``: the frame's :func:`tone.denoise.frame_noise`, where the caller has it."""
        return super().__call__(target_denoise(gray_frame(image), self.noise_target, noise))
