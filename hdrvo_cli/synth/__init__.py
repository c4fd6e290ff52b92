"""Physically based synthetic data: Mitsuba 3 scenes, per-light layers, a numpy camera model.

Mitsuba is an optional extra (``pip install 'hdrvo[synth]'``); only ``render`` imports it, and
only when a render is requested. Everything else (camera model, scene randomization,
trajectories, layer combination) is plain numpy.
"""
