"""Random room scenes as JSON-serializable specs (no Mitsuba needed to make one).

World frame: y up, room floor at y = 0, x in [-W/2, W/2], z in [-D/2, D/2] (metres).
A spec holds ``room``, ``surfaces`` (walls, floor, ceiling, posters), ``objects`` and
``lights``; each light has a unique ``name`` and is rendered as its own layer.
"""

from __future__ import annotations

import numpy as np

from .textures import random_texture

WALLS = {  # name: (normal, up hint)
    "wall_n": ((0, 0, 1), (0, 1, 0)),
    "wall_s": ((0, 0, -1), (0, 1, 0)),
    "wall_w": ((1, 0, 0), (0, 1, 0)),
    "wall_e": ((-1, 0, 0), (0, 1, 0)),
}
CAMERA_MARGIN = 1.3  # the camera stays this far from walls; objects stand inside the margin
DAYLIGHT = (0.85, 0.95, 1.1)
WARM = (1.1, 0.95, 0.75)


def _f(values) -> list[float]:
    return [float(v) for v in values]


def wall_frame(name: str, room: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
    """(centre, normal, up, (half_u, half_v)) of a room surface; u, v along the wall."""
    w, h, d = room
    if name == "floor":
        return np.array([0, 0, 0.0]), np.array([0, 1, 0.0]), np.array([0, 0, -1.0]), (w / 2, d / 2)
    if name == "ceiling":
        return np.array([0, h, 0.0]), np.array([0, -1, 0.0]), np.array([0, 0, 1.0]), (w / 2, d / 2)
    normal, up = (np.array(v, float) for v in WALLS[name])
    centre = np.array([0, h / 2, 0.0]) - normal * np.array([w / 2, 0, d / 2])
    half_u = d / 2 if normal[0] else w / 2
    return centre, normal, up, (half_u, h / 2)


def _surface(rng, split, textured, size_m) -> dict:
    if textured:
        tex = random_texture(rng, split)
        tiles = max(1.0, size_m / rng.uniform(0.8, 3.0))
    else:
        tex = {"kind": "flat", "color": _f([rng.uniform(0.4, 0.8)] * 3)}
        tiles = 1.0
    return {"texture": tex, "tiles": [float(tiles), float(tiles)],
            "albedo": float(rng.uniform(0.4, 0.9))}


def _place_on_wall(rng, room, wall, half, height_range) -> tuple[np.ndarray, ...]:
    """(position, normal, up) of something of half size ``half`` hung on ``wall``."""
    centre, normal, up, (hu, hv) = wall_frame(wall, room)
    u_axis = np.cross(up, normal)
    u = rng.uniform(-hu + half[0] + 0.1, hu - half[0] - 0.1)
    y = rng.uniform(*height_range)
    pos = centre + u_axis * u + up * (y - room[1] / 2) + normal * 0.01
    return pos, normal, up


def random_scene(
    rng: np.random.Generator,
    split: str = "train",
    *,
    textured: bool = True,
    lights: tuple[str, ...] | None = None,
    scene_id: str = "scene",
) -> dict:
    """A random furnished room.

    ``lights`` lists light kinds in order ("ceiling", "window", "bulb", "point"); None draws
    2-5 lights at random. Textures come only from ``split``'s pool (held-out split).
    """
    room = _f([rng.uniform(4.5, 8.0), rng.uniform(2.6, 3.4), rng.uniform(4.5, 9.0)])
    w, h, d = room
    surfaces = {}
    for name in ("floor", "ceiling", *WALLS):
        surfaces[name] = _surface(rng, split, textured, max(wall_frame(name, room)[3]) * 2)
        surfaces[name].update(kind="wall")
    for i in range(int(rng.integers(2, 7)) if textured else 0):
        half = (float(rng.uniform(0.2, 0.6)), float(rng.uniform(0.15, 0.5)))
        wall = str(rng.choice(list(WALLS)))
        pos, normal, up = _place_on_wall(rng, room, wall, half, (1.0, 2.0))
        surfaces[f"poster{i}"] = {
            "kind": "poster", "center": _f(pos), "normal": _f(normal), "up": _f(up),
            "half_size": _f(half), "texture": random_texture(rng, split, photo_share=0.8),
            "tiles": [1.0, 1.0], "albedo": float(rng.uniform(0.5, 0.9)),
        }
    objects = []
    for _ in range(int(rng.integers(4, 11))):
        x, z = _floor_spot(rng, w, d)
        shape = str(rng.choice(["cube", "cube", "sphere"]))
        material = "plastic" if rng.random() < 0.3 else "diffuse"
        tex = random_texture(rng, split) if textured else {
            "kind": "flat", "color": _f([rng.uniform(0.3, 0.8)] * 3)}
        obj = {"shape": shape, "texture": tex, "albedo": float(rng.uniform(0.4, 0.9)),
               "material": material, "tiles": [1.0, 1.0]}
        if shape == "cube":
            half = _f([rng.uniform(0.1, 0.35), rng.uniform(0.1, 0.6), rng.uniform(0.1, 0.35)])
            obj.update(center=_f([x, half[1], z]), half_size=half, yaw=float(rng.uniform(0, 90)))
        else:
            r = float(rng.uniform(0.1, 0.3))
            obj.update(center=_f([x, r, z]), radius=r)
        objects.append(obj)
    if lights is None:
        extra = rng.choice(["ceiling", "window", "bulb", "point"], size=int(rng.integers(1, 5)))
        kinds = ["ceiling", *(str(k) for k in extra)]
    else:
        kinds = list(lights)
    light_specs = [_random_light(rng, room, kind, i) for i, kind in enumerate(kinds)]
    return {"id": scene_id, "split": split, "room": room, "surfaces": surfaces,
            "objects": objects, "lights": light_specs}


def _floor_spot(rng, w: float, d: float) -> tuple[float, float]:
    """(x, z) in the band between a random wall and the camera region."""
    side = rng.integers(4)
    band = rng.uniform(0.35, CAMERA_MARGIN - 0.25)
    along = rng.uniform(-0.5, 0.5)
    if side == 0:
        return along * (w - 1.0), -d / 2 + band
    if side == 1:
        return along * (w - 1.0), d / 2 - band
    if side == 2:
        return -w / 2 + band, along * (d - 1.0)
    return w / 2 - band, along * (d - 1.0)


def _random_light(rng, room, kind, index) -> dict:
    w, h, d = room
    name = f"{kind}{index}"
    if kind == "ceiling":
        half = _f([rng.uniform(0.12, 0.35)] * 2)
        pos = [rng.uniform(-w / 2 + 0.8, w / 2 - 0.8), h - 0.01,
               rng.uniform(-d / 2 + 0.8, d / 2 - 0.8)]
        tint = np.clip(np.array(WARM) * rng.uniform(0.8, 1.1, 3), 0.5, 1.3)
        return {"name": name, "kind": kind, "center": _f(pos), "normal": [0.0, -1.0, 0.0],
                "up": [0.0, 0.0, 1.0], "half_size": half,
                "radiance": _f(tint * rng.uniform(15, 40))}
    if kind == "window":
        half = (float(rng.uniform(0.4, 1.0)), float(rng.uniform(0.35, 0.7)))
        wall = str(rng.choice(list(WALLS)))
        pos, normal, up = _place_on_wall(rng, room, wall, half, (1.2, h - half[1] - 0.2))
        tint = np.array(DAYLIGHT) * rng.uniform(0.9, 1.1, 3)
        return {"name": name, "kind": kind, "wall": wall, "center": _f(pos), "normal": _f(normal),
                "up": _f(up), "half_size": _f(half), "radiance": _f(tint * rng.uniform(60, 250))}
    if kind == "bulb":
        r = float(rng.uniform(0.04, 0.1))
        wall = str(rng.choice(list(WALLS)))
        pos, normal, _ = _place_on_wall(rng, room, wall, (0.3, 0.3), (0.8, 2.0))
        tint = np.array(WARM) * rng.uniform(0.9, 1.1, 3)
        return {"name": name, "kind": kind, "center": _f(pos + normal * 0.4), "radius": r,
                "radiance": _f(tint * rng.uniform(100, 400))}
    if kind == "point":
        pos = [rng.uniform(-w / 3, w / 3), rng.uniform(1.5, h - 0.3), rng.uniform(-d / 3, d / 3)]
        return {"name": name, "kind": kind, "center": _f(pos),
                "intensity": _f(np.array(WARM) * rng.uniform(3, 12))}
    raise ValueError(f"unknown light kind {kind!r}")


def camera_region(room: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the box the camera may move in (inside ``CAMERA_MARGIN``)."""
    w, h, d = room
    m = CAMERA_MARGIN
    low = np.array([-w / 2 + m, 0.9, -d / 2 + m])
    return low, np.array([w / 2 - m, min(1.8, h - 0.5), d / 2 - m])
