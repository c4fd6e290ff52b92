"""Enhancers: named per-frame image transforms created by one factory.

Every enhancer maps one grayscale frame ``(H, W)`` float32 in [0, 1] to an enhanced frame of
the same shape and range, one frame at a time. Recurrent enhancers keep state between calls
and forget it on :meth:`Enhancer.reset`.

>>> from hdrvo_cli.enhancers import create_enhancer
>>> clahe = create_enhancer("clahe", clip_limit=3.0, tiles=8)
>>> out = clahe(frame)          # (H, W) float32 in [0, 1]
"""

from .registry import Enhancer, available_enhancers, create_enhancer, register_enhancer

__all__ = ["Enhancer", "available_enhancers", "create_enhancer", "register_enhancer"]
