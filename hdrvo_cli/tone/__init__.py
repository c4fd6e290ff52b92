"""tone-net: a small network that looks at a 64x48 copy of each frame and predicts a smooth
grid of local tone curves, applied to the full-resolution frame (:mod:`.curve`).

Inference (:mod:`.enhancer`) is NumPy/OpenCV only; training (:mod:`.model`, :mod:`.data`,
:mod:`.train`) uses torch.
"""
