"""Mitsuba 3 rendering of per-light linear radiance layers (the only module importing mitsuba).

One scene is loaded once; for each pose and each light, every other emitter is switched off
(radiance and sampling weight 0) and the view is rendered. Layers add up to the all-lights
image, so any lighting setup is a weighted sum of layers and needs no re-render.
"""

from __future__ import annotations

import functools
import logging
import math
import subprocess
import sys
import time

import numpy as np

from ..errors import HdrvoError
from .scene import wall_frame
from .textures import make_texture, srgb_to_linear

log = logging.getLogger("hdrvo")
_FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])  # OpenCV camera (x right, y down) -> Mitsuba (x left, y up)


_LLVM_FIX = "apt-get install libllvm19 (or set DRJIT_LIBLLVM_PATH)"
# runs in a child: a libLLVM that cannot compile Mitsuba's kernels aborts the interpreter
_LLVM_PROBE = """
import drjit, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
print(".".join(map(str, drjit.detail.llvm_version())), flush=True)
mi.render(mi.load_dict({"type": "scene", "integrator": {"type": "path"}, "sensor": {
    "type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}}}))
"""


@functools.cache
def llvm_problem() -> str | None:
    """None when Mitsuba's LLVM variants render here, else why not (one line naming the fix).

    Probed once per process by rendering 4x4 pixels in a subprocess, where a crash is a "no".
    """
    try:
        probe = subprocess.run([sys.executable, "-c", _LLVM_PROBE], capture_output=True,
                               text=True, timeout=300)
    except subprocess.TimeoutExpired:
        return f"Mitsuba's LLVM backend hangs on a 4x4 test render; {_LLVM_FIX}"
    if probe.returncode == 0:
        return None
    version = probe.stdout.strip()
    if not version:
        return f"Mitsuba's LLVM backend finds no usable libLLVM on this machine; {_LLVM_FIX}"
    how = "crashes" if probe.returncode < 0 else "fails"  # killed by a signal (abort) or not
    return f"Mitsuba's LLVM backend {how} with libLLVM {version} on this machine; {_LLVM_FIX}"


@functools.cache
def _usable_variant(variant: str, available: tuple[str, ...]) -> str:
    """``variant``, or for an llvm_* one where LLVM cannot render its scalar twin (warned once)."""
    problem = llvm_problem() if variant.startswith("llvm_") else None
    if problem is None:
        return variant
    twin = variant.replace("llvm_ad_", "scalar_")
    fallback = twin if twin in available else "scalar_rgb"
    log.warning("%s; rendering with %s instead (2-3x slower)", problem, fallback)
    return fallback


def require_mitsuba(variant: str):
    """Import mitsuba and set ``variant``; a clear HdrvoError when it is missing or broken.

    An llvm_* variant falls back to a scalar one where the LLVM backend cannot render (see
    ``llvm_problem``); ``mi.variant()`` names the variant actually set.
    """
    try:
        import mitsuba as mi
    except Exception as exc:  # ImportError, or a missing libLLVM raising at import
        raise HdrvoError(
            f"hdrvo synth needs Mitsuba 3 (pip install 'hdrvo[synth]'): {exc}".splitlines()[0]
        ) from exc
    usable = _usable_variant(variant, tuple(mi.variants()))
    try:
        mi.set_variant(usable)
    except Exception as exc:
        raise HdrvoError(
            f"Mitsuba variant {usable!r} is unavailable (have {mi.variants()})"
        ) from exc
    return mi


def _rect(mi, centre, normal, up, half) -> object:
    centre = np.asarray(centre, float)
    to_world = mi.ScalarTransform4f().look_at(
        origin=centre.tolist(), target=(centre + np.asarray(normal, float)).tolist(),
        up=list(up),
    )
    return to_world @ mi.ScalarTransform4f().scale([float(half[0]), float(half[1]), 1.0])


class LayerRenderer:
    """Renders per-light layers of one scene spec (see ``scene.random_scene``).

    Layers are ``(H, W, 3)`` float32 (rgb variants) or ``(H, W)`` (mono variants), linear
    radiance in the scene's units, >= 0. ``sampler`` is a Mitsuba sampler plugin
    ("independent", or "multijitter" for less noise at low spp).
    """

    def __init__(
        self,
        spec: dict,
        *,
        width: int,
        height: int,
        fov: float = 75.0,
        spp: int = 16,
        variant: str = "llvm_ad_rgb",
        integrator: str = "path",
        max_depth: int = 3,
        sampler: str = "independent",
    ) -> None:
        self.mi = require_mitsuba(variant)
        self.spec, self.width, self.height, self.fov, self.spp = spec, width, height, fov, spp
        self.variant, self.sampler = self.mi.variant(), sampler  # the variant actually set
        self.mono = "mono" in variant  # kept by a fallback variant: grey inputs, luminance film
        self.lights = [light["name"] for light in spec["lights"]]
        integ = {"type": integrator}
        if integrator == "path":
            integ["max_depth"] = max_depth
        t0 = time.perf_counter()
        self.scene = self.mi.load_dict(self._scene_dict(integ))
        self.load_seconds = time.perf_counter() - t0
        self.params = self.mi.traverse(self.scene)
        self._emitters = {}
        for light in spec["lights"]:
            point = light["kind"] == "point"
            prefix = f"{light['name']}." if point else f"{light['name']}.emitter."
            value_key = prefix + ("intensity.value" if point else "radiance.value")
            weight_key = prefix + "sampling_weight"
            value = self.params[value_key]
            self._emitters[light["name"]] = (value_key, weight_key, type(value)(value),
                                              float(self.params[weight_key]))
        self._enabled: tuple[str, ...] | None = None

    @property
    def fx(self) -> float:
        """Focal length in pixels (fov is horizontal)."""
        return (self.width / 2) / math.tan(math.radians(self.fov) / 2)

    def intrinsics(self) -> tuple[float, float, float, float]:
        """Pinhole (fx, fy, cx, cy) in pixels, OpenCV convention (pixel centres at integers)."""
        return self.fx, self.fx, self.width / 2 - 0.5, self.height / 2 - 0.5

    def _texture(self, surface: dict, cache: dict) -> dict:
        key = repr(surface["texture"]), surface["albedo"]
        if key not in cache:
            # Mitsuba bitmaps put row 0 at v = 0 (bottom): flip so photos stand upright
            lin = srgb_to_linear(make_texture(surface["texture"])[::-1]) * surface["albedo"]
            if self.mono:
                lin = lin.mean(axis=2, keepdims=True)
            cache[key] = self.mi.Bitmap(np.ascontiguousarray(lin, dtype=np.float32))
        su, sv = surface["tiles"]
        return {"type": "bitmap", "bitmap": cache[key], "raw": True, "filter_type": "bilinear",
                "to_uv": self.mi.ScalarTransform3f().scale([float(su), float(sv)])}

    def _scene_dict(self, integrator: dict) -> dict:
        mi, spec, cache = self.mi, self.spec, {}
        scene = {"type": "scene", "integrator": integrator}
        for name, surf in spec["surfaces"].items():
            if surf["kind"] == "wall":
                centre, normal, up, half = wall_frame(name, spec["room"])
            else:
                centre, normal, up = surf["center"], surf["normal"], surf["up"]
                half = surf["half_size"]
            scene[name] = {"type": "rectangle", "to_world": _rect(mi, centre, normal, up, half),
                           "bsdf": {"type": "diffuse", "reflectance": self._texture(surf, cache)}}
        for i, obj in enumerate(spec["objects"]):
            tex = self._texture(obj, cache)
            bsdf = ({"type": "plastic", "diffuse_reflectance": tex}
                    if obj["material"] == "plastic" else {"type": "diffuse", "reflectance": tex})
            if obj["shape"] == "sphere":
                scene[f"object{i}"] = {"type": "sphere", "center": obj["center"],
                                       "radius": obj["radius"], "bsdf": bsdf}
            else:
                to_world = (mi.ScalarTransform4f().translate(obj["center"])
                            @ mi.ScalarTransform4f().rotate([0, 1, 0], obj["yaw"])
                            @ mi.ScalarTransform4f().scale(obj["half_size"]))
                scene[f"object{i}"] = {"type": "cube", "to_world": to_world, "bsdf": bsdf}
        black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
        for light in spec["lights"]:
            if light["kind"] == "point":
                scene[light["name"]] = {"type": "point", "position": light["center"],
                                        "intensity": self._color(light["intensity"])}
                continue
            emitter = {"type": "area", "radiance": self._color(light["radiance"])}
            if light["kind"] == "bulb":
                shape = {"type": "sphere", "center": light["center"], "radius": light["radius"]}
            else:
                shape = {"type": "rectangle", "to_world": _rect(
                    mi, light["center"], light["normal"], light["up"], light["half_size"])}
            scene[light["name"]] = {**shape, "emitter": emitter, "bsdf": black}
        return scene

    def _color(self, rgb) -> dict:
        if self.mono:
            return {"type": "rgb", "value": float(np.mean(rgb))}
        return {"type": "rgb", "value": [float(v) for v in rgb]}

    def _enable(self, names: tuple[str, ...]) -> None:
        if names == self._enabled:
            return
        for name, (value_key, weight_key, value, weight) in self._emitters.items():
            on = name in names
            self.params[value_key] = value if on else type(value)(0.0)
            self.params[weight_key] = weight if on else 0.0
        self.params.update()
        self._enabled = names

    def _sensor(self, pose: np.ndarray):
        to_world = self.mi.ScalarTransform4f(np.asarray(pose, float) @ _FLIP)
        return self.mi.load_dict({
            "type": "perspective", "fov": self.fov, "fov_axis": "x", "to_world": to_world,
            "film": {"type": "hdrfilm", "width": self.width, "height": self.height,
                     "rfilter": {"type": "box"},
                     "pixel_format": "luminance" if self.mono else "rgb"},
            "sampler": {"type": self.sampler, "sample_count": self.spp},
        })

    def render(self, pose: np.ndarray, lights: tuple[str, ...], seed: int = 0) -> np.ndarray:
        """Linear radiance of the view at camera-to-world ``pose`` (OpenCV axes) lit by
        ``lights`` only; ``(H, W, 3)`` or ``(H, W)`` float32 >= 0."""
        unknown = set(lights) - set(self.lights)
        if unknown:
            raise HdrvoError(f"scene {self.spec['id']} has no light(s) {sorted(unknown)}")
        self._enable(tuple(lights))
        image = np.array(self.mi.render(self.scene, sensor=self._sensor(pose), seed=seed),
                         dtype=np.float32)
        if self.mono and image.ndim == 3:
            image = image[:, :, 0]
        return np.nan_to_num(np.maximum(image, 0.0), nan=0.0, posinf=0.0)

    def render_layers(self, pose: np.ndarray, seed: int = 0,
                      lights: list[str] | None = None) -> dict[str, np.ndarray]:
        """One layer per light (all lights by default) for ``pose``; see ``render``."""
        return {name: self.render(pose, (name,), seed=(seed * 1009 + i) % 2**32)
                for i, name in enumerate(lights or self.lights)}


def combine_layers(layers: dict[str, np.ndarray], weights: dict[str, float | list]) -> np.ndarray:
    """Weighted sum of per-light layers: sum_j w_j L_j; lights missing from ``weights`` are off.

    A weight is a scalar or an RGB triple (colour tint); layers ``(H, W[, 3])`` float32.
    """
    out = None
    for name, weight in weights.items():
        if name not in layers:
            raise HdrvoError(f"no layer for light {name!r}")
        w = np.asarray(weight, np.float32)
        layer = layers[name]
        if w.ndim == 1 and layer.ndim == 2:
            w = np.float32(w.mean())
        term = layer * w
        out = term if out is None else out + term
    if out is None:
        out = np.zeros_like(next(iter(layers.values())))
    return out.astype(np.float32)
