"""Procedural UAV tracking sequences with exact ground truth, by day and by night.

Each scene is a top-down street seen from a UAV: ground built from the CC0
photographs scikit-image ships (grass, gravel, brick: tiled, scaled, tinted),
roads with markings, sidewalks, a side street with a zebra crossing, buildings,
trees and bridges (occluders), street lamps, and agents of three kinds (cars,
people, bikes) moving along the road with speed changes, stops, lane changes and
road crossings. One agent is the target; the others are distractors of the same
kind (often the same colour). The UAV camera follows the target with lag, drifts,
changes altitude (scale variation), yaws (aspect change), jitters and sometimes
jerks (fast motion). Sizes are in 10 cm world units; the camera flies lower for
people and bikes so targets are 15-60 px at 640x360.

The scene is rendered twice from the same albedo image, so the GT is identical:

* day: sunlight with baked shadows (trees, buildings, bridges, lamp poles) and the
  agents' drop shadows, plus sky light filling the shadows;
* night: ambient sky glow at 0.6-2 % of daylight, street lamps as point sources
  (cos^5 pools: inverse square, incidence and a cut-off luminaire), sodium, LED or
  mixed, on both sides, one side or none, 5-30 % of them dead; vehicle headlight beams on the road and head/tail lights
  (emissive, with lens bloom); one fixed exposure per sequence chosen so frame 1
  has a mean of 10-28 grey levels (real night UAV footage: ~10-30); motion blur
  from camera motion during the longer exposure; shot noise (the Gaussian
  approximation of Poisson photon counts: variance proportional to the signal)
  and read noise, the chroma part at half resolution (blotchy, as demosaicing
  makes it); a white-balance cast, a black pedestal, sRGB gamma, and stronger JPEG
  compression (quality 72 against 92 by day).

GT is the target's visible axis-aligned extent (after occluders) in 0-based pixel
coordinates, with sub-pixel edges; fully hidden frames (fewer than 4 visible
pixels, or under 3 % of the unoccluded silhouette) are NaN rows.

Same seed, same bytes: every random draw comes from a numpy Generator seeded per
sequence (frame noise from a per-frame generator), the OpenCV operations used are
deterministic, JPEG quality is fixed, nothing depends on time, threads or the
number of worker processes (with the same numpy/OpenCV versions).

Left out: perspective (oblique) views, weather, moving shadows of clouds, object
motion blur (only camera motion blurs), rolling shutter.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist

import cv2
import numpy as np

from ..errors import TdaError
from .attributes import box_luminance, compute_attributes

GENERATOR_VERSION = 1
DOMAINS = ("day", "night")
JPEG_QUALITY = {"day": 92, "night": 72}
KINDS = ("car", "person", "bike")
MAX_FRAMES = 1000  # the world canvas grows with the path; keep it bounded
SIZE_RANGE = (64, 1920)
_BASE_AREA = 640 * 360  # sizes below are tuned for 640x360; other sizes scale

# ----------------------------------------------------------------------------- colour / LUTs

_SRGB2LIN = ((np.arange(256, dtype=np.float64) / 255.0) ** 2.2).astype(np.float32)


def _lin(rgb) -> np.ndarray:
    return (np.asarray(rgb, np.float32) / 255.0) ** 2.2


def _to_srgb(lin: np.ndarray, black: float = 0.0) -> np.ndarray:
    """Linear float32 -> sRGB-ish uint8 (gamma 2.2, rounded, saturated), plus a pedestal."""
    v = np.maximum(lin, np.float32(1e-7), out=lin if lin.dtype == np.float32 else None)  # (pow is slow at 0)
    return cv2.convertScaleAbs(cv2.pow(v, 1 / 2.2), alpha=255.0, beta=black)


# ----------------------------------------------------------------------------- random fields


def _smooth1d(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    """Unit-variance smooth random signal (white noise through a Gaussian)."""
    sigma = max(float(sigma), 0.5)
    r = int(3 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= np.sqrt((k ** 2).sum())  # unit output variance
    return np.convolve(rng.standard_normal(n + 2 * r), k, "valid")


def _smooth2d(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    """Unit-std smooth random field with correlation length ~cell pixels."""
    h, w = shape
    cell = max(float(cell), 2.0)
    gh, gw = int(np.ceil(h / cell)) + 3, int(np.ceil(w / cell)) + 3
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    # cubic to 1/8 size, then linear: smooth enough, and 3x cheaper than cubic all the way
    mid = cv2.resize(g, (max(gw, int(gw * cell / 8)), max(gh, int(gh * cell / 8))), interpolation=cv2.INTER_CUBIC)
    f = cv2.resize(mid, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_LINEAR)
    f = f[int(cell): int(cell) + h, int(cell): int(cell) + w]
    mean, std = cv2.meanStdDev(f)
    return cv2.addWeighted(f, 1.0 / (float(std[0, 0]) + 1e-6), f, 0.0, -float(mean[0, 0]) / (float(std[0, 0]) + 1e-6))


# standard normal quantiles at 256 levels: Gaussian noise from random bytes, ~8x
# faster than Generator.standard_normal and plenty for sensor noise
_GAUSS256 = np.array([NormalDist().inv_cdf((i + 0.5) / 256) for i in range(256)], np.float32)


def _gauss(rng: np.random.Generator, shape, scale: float = 1.0) -> np.ndarray:
    raw = np.frombuffer(rng.bytes(int(np.prod(shape))), np.uint8).reshape(shape)
    lut = _GAUSS256 * np.float32(scale)
    if raw.ndim == 3 and raw.shape[2] == 3:
        return cv2.LUT(raw, lut)
    return cv2.LUT(raw.reshape(shape[0], -1), lut).reshape(shape)


@functools.lru_cache(maxsize=None)
def _photo(name: str) -> np.ndarray:
    """A scikit-image sample photograph (CC0/public domain) as a zero-mean, unit-std
    grey texture with its slow shading removed, so it tiles as a material."""
    spec = importlib.util.find_spec("skimage")
    if spec is None or not spec.submodule_search_locations:
        raise TdaError("synthetic data needs scikit-image for its ground photographs: "
                       "pip install scikit-image")
    path = Path(list(spec.submodule_search_locations)[0]) / "data" / f"{name}.png"
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise TdaError(f"cannot read scikit-image sample {path}")
    t = image.astype(np.float32)
    t -= cv2.GaussianBlur(t, (0, 0), 24)
    return (t - t.mean()) / (t.std() + 1e-6)


@functools.lru_cache(maxsize=64)
def _photo_scaled(name: str, scale: float, transpose: bool) -> np.ndarray:
    t = _photo(name).T if transpose else _photo(name)
    return cv2.resize(np.ascontiguousarray(t), None, fx=scale, fy=scale,
                      interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)


def _tiled(rng: np.random.Generator, name: str, shape: tuple[int, int], scale: float) -> np.ndarray:
    """Photo texture scaled and mirror-tiled (seamless: reflect padding) to ``shape``
    from a random offset; two scales are mixed to hide the period."""
    h, w = shape
    parts = []
    for sc in (scale, scale * 1.93):
        t = _photo_scaled(name, round(float(sc), 2), bool(rng.random() < 0.5))
        bh, bw = 2 * t.shape[0], 2 * t.shape[1]  # the mirrored period
        oy, ox = int(rng.integers(bh)), int(rng.integers(bw))
        big = cv2.copyMakeBorder(t, 0, max(0, oy + h - t.shape[0]), 0, max(0, ox + w - t.shape[1]),
                                 cv2.BORDER_REFLECT)
        parts.append(big[oy:oy + h, ox:ox + w])
    return cv2.addWeighted(parts[0], 0.8, parts[1], 0.6, 0.0)


def _material(rng, name, shape, scale, rgb, contrast, variation=8.0, cell=120.0):
    """sRGB float image of a photo material: base colour x texture + slow tint."""
    tex = _tiled(rng, name, shape, scale)
    slow = _smooth2d(rng, shape, cell)
    # per channel: base*(1 + contrast*tex) + variation*slow, as single-channel passes
    mod = cv2.addWeighted(tex, contrast, slow, 0.0, 1.0)
    return cv2.merge([cv2.addWeighted(mod, float(b), slow, float(variation), 0.0) for b in rgb])


def _blend(dst: np.ndarray, mask: np.ndarray, src, strength: float = 1.0):
    """dst = dst*(1-a) + src*a inside the mask's bounding box (a = mask/255)."""
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0 or h == 0:
        return
    a = mask[y:y + h, x:x + w].astype(np.float32) * np.float32(strength / 255.0)
    region = dst[y:y + h, x:x + w]
    if isinstance(src, np.ndarray) and src.ndim == 3:
        s = np.ascontiguousarray(src[y:y + h, x:x + w], np.float32)
    else:
        s = np.empty_like(region)
        s[:] = np.asarray(src, np.float32)
    region[:] = cv2.blendLinear(s, np.ascontiguousarray(region), a, 1.0 - a)


def _over(dst: np.ndarray, rgb: np.ndarray, a: np.ndarray):
    """Straight-alpha 'over' of (rgb, a) onto an RGBA float array, in place."""
    da = dst[..., 3]
    na = a + da * (1 - a)
    w = np.where(na > 0, a / np.maximum(na, 1e-6), 0)[..., None]
    dst[..., :3] += (rgb - dst[..., :3]) * w
    dst[..., 3] = na


# ----------------------------------------------------------------------------- geometry


def _rot(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2x3 affine a∘b."""
    out = np.empty((2, 3))
    out[:, :2] = a[:, :2] @ b[:, :2]
    out[:, 2] = a[:, :2] @ b[:, 2] + a[:, 2]
    return out


def _apply(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ m[:, :2].T + m[:, 2]


_SHIFT = 4  # cv2 drawing with 1/16-pixel precision


def _ipts(pts) -> np.ndarray:
    return np.round(np.asarray(pts, np.float64) * (1 << _SHIFT)).astype(np.int32)


def _polyline(mask, pts, thickness, value=255):
    cv2.polylines(mask, [_ipts(pts)], False, value, max(1, int(round(thickness))),
                  cv2.LINE_AA, _SHIFT)


def _fill(mask, pts, value=255):
    cv2.fillPoly(mask, [_ipts(pts)], value, cv2.LINE_AA, _SHIFT)


@dataclass
class _Road:
    """A smooth centreline sampled every ``ds`` pixels, with offsets along normals."""

    pts: np.ndarray  # (n, 2)
    tan: np.ndarray
    nrm: np.ndarray  # right-hand normal in image coordinates (y down)
    ds: float

    @property
    def length(self) -> float:
        return self.ds * (len(self.pts) - 1)

    def _interp(self, arr, s):
        i = np.clip(np.asarray(s, np.float64) / self.ds, 0, len(arr) - 1.000001)
        i0 = np.floor(i).astype(int)
        f = (i - i0)[..., None]
        return arr[i0] * (1 - f) + arr[i0 + 1] * f

    def at(self, s, d=0.0) -> np.ndarray:
        d = np.asarray(d, np.float64)[..., None]
        return self._interp(self.pts, s) + d * self._interp(self.nrm, s)

    def tangent(self, s) -> np.ndarray:
        return self._interp(self.tan, s)

    def offset_curve(self, s0, s1, d, step=None) -> np.ndarray:
        step = step or self.ds * 2
        s = np.arange(s0, s1, step)
        return self.at(s, d)

    def shift(self, delta):
        self.pts = self.pts - delta


def _make_road(rng, length, k, turn_at) -> _Road:
    ds = 2.0 * k
    n = int(length / ds) + 2
    curv = _smooth1d(rng, n, 250 * k / ds) / (1100 * k)  # rad per pixel of road
    if rng.random() < 0.55:  # one real bend of 35-90 degrees where the target drives
        angle = np.deg2rad(rng.uniform(35, 90)) * rng.choice([-1, 1])
        width = rng.uniform(120, 300) * k / ds
        i = np.arange(n)
        bump = np.exp(-0.5 * ((i - turn_at / ds) / width) ** 2)
        curv += angle * bump / bump.sum() / ds
    heading = rng.uniform(0, 2 * np.pi) + np.cumsum(curv) * ds
    tan = np.stack([np.cos(heading), np.sin(heading)], 1)
    pts = np.concatenate([[[0.0, 0.0]], np.cumsum(tan[:-1] * ds, 0)])
    nrm = np.stack([-tan[:, 1], tan[:, 0]], 1)
    return _Road(pts, tan, nrm, ds)


# ----------------------------------------------------------------------------- sprites


@dataclass
class _Sprite:
    """A top-down object image, +x forward, in sprite pixels (``ss`` per canvas px)."""

    rgba: np.ndarray  # (h, w, 4) float32: premultiplied linear RGB, alpha
    ss: float
    emissive: np.ndarray | None = None  # (h, w, 3) linear radiance of lamps (night)
    beam: np.ndarray | None = None  # (hb, wb) ground irradiance ahead (night)
    beam_ss: float = 0.25
    beam_origin: tuple[float, float] = (0.0, 0.0)  # local coords (canvas px) of beam pixel 0,0

    @property
    def centre(self) -> tuple[float, float]:
        h, w = self.rgba.shape[:2]
        return (w - 1) / 2.0, (h - 1) / 2.0


class _Painter:
    """Draws parts of a sprite in local canvas-pixel coordinates (+x forward)."""

    def __init__(self, rng, half_len, half_wid, ss):
        self.ss = ss
        self.w = int(np.ceil(2 * half_len * ss)) + 4
        self.h = int(np.ceil(2 * half_wid * ss)) + 4
        self.c = np.array([(self.w - 1) / 2.0, (self.h - 1) / 2.0])
        self.rgb = np.zeros((self.h, self.w, 3), np.float32)
        self.a = np.zeros((self.h, self.w), np.float32)
        self.emis = np.zeros((self.h, self.w, 3), np.float32)
        ys, xs = np.mgrid[0:self.h, 0:self.w].astype(np.float32)
        self.x = (xs - self.c[0]) / ss  # local coordinates of each sprite pixel
        self.y = (ys - self.c[1]) / ss
        t = _tiled(rng, "gravel", (self.h, self.w), 0.5)
        self.grain = t / (t.std() + 1e-6)

    def px(self, pts):
        return self.c + np.asarray(pts, np.float64) * self.ss

    def mask(self):
        return np.zeros((self.h, self.w), np.uint8)

    def poly(self, pts):
        m = self.mask()
        _fill(m, self.px(pts))
        return m

    def ellipse(self, cx, cy, rx, ry, angle=0.0):
        m = self.mask()
        c = self.px([cx, cy])
        cv2.ellipse(m, tuple(int(v) for v in _ipts(c)),
                    (max(1, int(round(rx * self.ss * 16))), max(1, int(round(ry * self.ss * 16)))),
                    np.rad2deg(angle), 0, 360, 255, -1, cv2.LINE_AA, _SHIFT)
        return m

    def rounded_rect(self, x0, x1, y0, y1, r):
        m = self.mask()
        a, b = self.px([x0, y0]), self.px([x1, y1])
        rr = r * self.ss
        cv2.rectangle(m, tuple(int(v) for v in _ipts([a[0] + rr, a[1]])),
                      tuple(int(v) for v in _ipts([b[0] - rr, b[1]])), 255, -1, cv2.LINE_AA, _SHIFT)
        cv2.rectangle(m, tuple(int(v) for v in _ipts([a[0], a[1] + rr])),
                      tuple(int(v) for v in _ipts([b[0], b[1] - rr])), 255, -1, cv2.LINE_AA, _SHIFT)
        for cx, cy in ((a[0] + rr, a[1] + rr), (b[0] - rr, a[1] + rr), (a[0] + rr, b[1] - rr), (b[0] - rr, b[1] - rr)):
            cv2.circle(m, tuple(int(v) for v in _ipts([cx, cy])), int(round(rr * 16)), 255, -1, cv2.LINE_AA, _SHIFT)
        return m

    def line(self, p0, p1, width):
        m = self.mask()
        _polyline(m, self.px([p0, p1]), width * self.ss)
        return m

    def paint(self, m, rgb, shade=None, grain=0.05):
        """Composite a part: colour x shading x photo grain, 'over' what is there."""
        a = m.astype(np.float32) / 255.0
        col = _lin(rgb)[None, None, :] * (1.0 + grain * self.grain)[..., None]
        if shade is not None:
            col = col * shade[..., None]
        self.rgb = self.rgb * (1 - a[..., None]) + col * a[..., None]
        self.a = self.a * (1 - a) + a

    def glow(self, m, radiance):
        self.emis += (m.astype(np.float32) / 255.0)[..., None] * np.asarray(radiance, np.float32)

    def sprite(self) -> _Sprite:
        rgba = np.dstack([self.rgb, self.a]).astype(np.float32)
        rgba = cv2.GaussianBlur(rgba, (0, 0), 0.5)  # anti-alias before warping down
        emis = cv2.GaussianBlur(self.emis, (0, 0), 0.7) if self.emis.any() else None
        return _Sprite(rgba, self.ss, emis)


CAR_COLOURS = [(225, 225, 222), (172, 174, 178), (112, 114, 118), (32, 32, 35), (165, 32, 30),
               (40, 62, 135), (30, 36, 72), (42, 84, 52), (192, 178, 142), (215, 178, 45)]
CLOTH_COLOURS = [(35, 35, 40), (200, 200, 205), (150, 30, 35), (40, 70, 140), (70, 90, 50),
                 (210, 170, 60), (110, 70, 40), (120, 120, 125), (180, 90, 120), (40, 110, 120)]
HAIR_COLOURS = [(22, 16, 12), (55, 38, 24), (115, 85, 50), (150, 150, 150), (190, 160, 110)]


def _jitter_colour(rng, rgb, amount=12, chroma=0.35):
    """Colour variation: mostly brightness, a little hue (grey stays grey)."""
    shift = rng.normal(0, amount) + rng.normal(0, amount * chroma, 3)
    return np.clip(np.asarray(rgb, np.float64) + shift, 5, 250)


def _car_sprite(rng, k, colour, style="sedan") -> tuple[_Sprite, float, float]:
    if style == "bus":
        L, B = rng.uniform(100, 120) * k, rng.uniform(24, 26) * k
    elif style == "van":
        L, B = rng.uniform(46, 54) * k, rng.uniform(19, 21) * k
    else:
        L, B = rng.uniform(40, 48) * k, rng.uniform(17.5, 19.5) * k
    ss = 2.0
    p = _Painter(rng, L / 2 + k, B / 2 + k, ss)
    x, y = p.x / (L / 2), p.y / (B / 2)  # normalised local coordinates
    body_shade = (0.78 + 0.28 * np.cos(np.clip(y, -1, 1) * np.pi / 2)) * (1 - 0.06 * x)
    tyre = (24, 24, 26)
    for ax in (-0.3, 0.3):
        for side in (-1, 1):
            yc = side * (B / 2 - 0.06 * B)
            p.paint(p.poly([[ax * L - 0.08 * L, yc - 0.08 * B], [ax * L + 0.08 * L, yc - 0.08 * B],
                            [ax * L + 0.08 * L, yc + 0.08 * B], [ax * L - 0.08 * L, yc + 0.08 * B]]), tyre)
    p.paint(p.rounded_rect(-L / 2, L / 2, -B / 2 + 0.04 * B, B / 2 - 0.04 * B, 0.22 * B), colour, body_shade)
    glass = (28, 36, 46)
    glass_shade = 0.8 + 0.5 * np.clip(0.5 - np.abs(y + 0.3), 0, 1)  # sky reflection streak
    roof = np.clip(np.asarray(colour, np.float64) * 1.06 + 6, 0, 255)
    if style == "bus":
        p.paint(p.rounded_rect(-0.47 * L, 0.45 * L, -0.42 * B, 0.42 * B, 0.1 * B), roof, body_shade)
        p.paint(p.poly([[0.45 * L, -0.42 * B], [0.5 * L - 0.01 * L, -0.38 * B],
                        [0.5 * L - 0.01 * L, 0.38 * B], [0.45 * L, 0.42 * B]]), glass, glass_shade)
        for xc in rng.uniform(-0.35, 0.3, 2):  # roof air-conditioning units
            p.paint(p.rounded_rect(xc * L, xc * L + 0.12 * L, -0.25 * B, 0.25 * B, 0.03 * B), (150, 152, 155))
    else:
        if style == "van":
            ws, we, rb = 0.30, 0.42, -0.47
        else:
            ws, we, rb = 0.06, 0.24, -0.22
        p.paint(p.poly([[ws * L, -0.43 * B], [we * L, -0.36 * B], [we * L, 0.36 * B], [ws * L, 0.43 * B]]),
                glass, glass_shade)
        # side windows, then the roof over them
        p.paint(p.poly([[rb * L, -0.45 * B], [ws * L, -0.45 * B], [ws * L, 0.45 * B], [rb * L, 0.45 * B]]), glass)
        p.paint(p.rounded_rect(rb * L + 0.01 * L, ws * L - 0.01 * L, -0.37 * B, 0.37 * B, 0.08 * B),
                roof, body_shade * (1 + 0.15 * np.exp(-((y - 0.0) / 0.25) ** 2)))
        if style == "sedan":
            p.paint(p.poly([[-0.35 * L, -0.35 * B], [-0.22 * L, -0.42 * B], [-0.22 * L, 0.42 * B],
                            [-0.35 * L, 0.35 * B]]), glass, glass_shade)
    head, tail = (236, 236, 218), (175, 25, 22)
    for side in (-1, 1):
        m = p.ellipse(0.475 * L, side * 0.31 * B, 0.03 * L, 0.09 * B)
        p.paint(m, head, grain=0.0)
        # seen from above the lamp lenses are at a grazing angle: bright, not blinding
        p.glow(m, _lin((255, 240, 205)) * rng.uniform(0.6, 1.5))
        m = p.ellipse(-0.48 * L, side * 0.32 * B, 0.022 * L, 0.10 * B)
        p.paint(m, tail, grain=0.0)
        p.glow(m, np.array([1.0, 0.05, 0.03]) * rng.uniform(0.15, 0.4))
    sprite = p.sprite()
    # headlight beam on the road ahead: angular Gaussian x inverse-square falloff
    reach, spread = 6.0 * L, 2.6 * L
    bss = 0.25
    bw, bh = int(reach * bss) + 1, int(2 * spread * bss) + 1
    bx = np.arange(bw) / bss + 0.0
    by = np.arange(bh) / bss - spread
    X, Y = np.meshgrid(bx, by)
    r = np.hypot(X, Y) + 1e-3
    phi = np.arctan2(Y, X)
    beam = np.exp(-(phi / 0.38) ** 2) / (1 + (r / (1.4 * L)) ** 2) * (1 - np.exp(-r / (0.25 * L)))
    sprite.beam = (beam * rng.uniform(0.35, 0.7)).astype(np.float32)
    sprite.beam_ss = bss
    sprite.beam_origin = (L / 2, -spread)
    return sprite, L, B


def _person_sprites(rng, k, shirt, phases=8, bike=False) -> list[_Sprite]:
    trousers = _jitter_colour(rng, CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))], 10)
    hair = HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))]
    skin = _jitter_colour(rng, (205, 160, 125), 25)
    bag = rng.random() < 0.3
    sw = rng.uniform(2.6, 3.1) * k  # half shoulder width
    out = []
    for i in range(phases):
        ph = 2 * np.pi * i / phases
        p = _Painter(rng, 3.6 * k, sw + 0.8 * k, 2.0)
        stride = 1.7 * k * np.sin(ph)
        for side in (-1, 1):  # legs swing in opposition, under the torso
            xl = side * stride
            p.paint(p.ellipse(xl, side * 1.0 * k, 1.5 * k, 0.75 * k), trousers)
            p.paint(p.ellipse(xl + np.sign(xl + 1e-6) * 1.2 * k, side * 1.0 * k, 0.55 * k, 0.5 * k), (30, 28, 26))
        for side in (-1, 1):
            xa = -side * 0.8 * stride
            p.paint(p.ellipse(xa, side * (sw - 0.3 * k), 1.1 * k, 0.6 * k), shirt)
            p.paint(p.ellipse(xa + np.sign(xa + 1e-6) * 1.0 * k, side * (sw - 0.3 * k), 0.45 * k, 0.45 * k), skin)
        shade = 0.75 + 0.35 * np.exp(-(p.y / (1.6 * sw)) ** 2 - (p.x / (2.5 * k)) ** 2)
        p.paint(p.ellipse(0, 0, 1.55 * k, sw), shirt, shade)
        if bag:
            p.paint(p.rounded_rect(-1.9 * k, -0.7 * k, -1.5 * k, 1.5 * k, 0.3 * k), (45, 45, 50))
        p.paint(p.ellipse(0.15 * k, 0, 1.15 * k, 1.05 * k), hair,
                0.8 + 0.4 * np.exp(-((p.x - 0.3 * k) ** 2 + (p.y + 0.3 * k) ** 2) / (0.8 * k) ** 2))
        out.append(p.sprite())
    return out


def _bike_sprite(rng, k, shirt) -> _Sprite:
    p = _Painter(rng, 9.2 * k, 3.3 * k, 2.0)
    frame = CAR_COLOURS[rng.integers(len(CAR_COLOURS))]
    for xc in (-5.6 * k, 5.6 * k):
        p.paint(p.ellipse(xc, 0, 3.4 * k, 0.55 * k), (20, 20, 22))
    p.paint(p.line([-5.6 * k, 0], [5.0 * k, 0], 0.7 * k), frame)
    p.paint(p.line([4.2 * k, -2.6 * k], [4.2 * k, 2.6 * k], 0.55 * k), (60, 60, 62))
    skin = _jitter_colour(rng, (205, 160, 125), 25)
    for side in (-1, 1):
        p.paint(p.line([0.2 * k, side * 2.2 * k], [4.0 * k, side * 2.4 * k], 0.8 * k), shirt)
        p.paint(p.ellipse(4.1 * k, side * 2.4 * k, 0.45 * k, 0.45 * k), skin)
    shade = 0.75 + 0.35 * np.exp(-(p.y / (4 * k)) ** 2 - ((p.x + 0.5 * k) / (2.5 * k)) ** 2)
    p.paint(p.ellipse(-0.6 * k, 0, 1.7 * k, 2.6 * k), shirt, shade)
    p.paint(p.ellipse(0.6 * k, 0, 1.15 * k, 1.05 * k), HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))])
    if rng.random() < 0.7:  # front lamp and rear reflector
        m = p.ellipse(5.3 * k, 0, 0.5 * k, 0.5 * k)
        p.paint(m, (220, 220, 210), grain=0)
        p.glow(m, _lin((255, 245, 230)) * 0.8)
        p.glow(p.ellipse(-6.2 * k, 0, 0.4 * k, 0.4 * k), np.array([1.0, 0.05, 0.03]) * 0.4)
    sprite = p.sprite()
    if rng.random() < 0.6:
        reach, spread, bss = 25 * k, 10 * k, 0.5
        bw, bh = int(reach * bss) + 1, int(2 * spread * bss) + 1
        X, Y = np.meshgrid(np.arange(bw) / bss, np.arange(bh) / bss - spread)
        r = np.hypot(X, Y) + 1e-3
        beam = np.exp(-(np.arctan2(Y, X) / 0.45) ** 2) / (1 + (r / (8 * k)) ** 2) * (1 - np.exp(-r / (2 * k)))
        sprite.beam, sprite.beam_ss, sprite.beam_origin = (beam * 0.25).astype(np.float32), bss, (5.5 * k, -spread)
    return sprite


# ----------------------------------------------------------------------------- agents / dynamics


@dataclass
class _Agent:
    kind: str
    sprites: list[_Sprite]
    pos: np.ndarray  # (T, 2) canvas px
    heading: np.ndarray  # (T,)
    phase: np.ndarray  # (T,) sprite index
    height: float  # for the sun shadow offset (canvas px)
    lights: bool = True


def _speed_profile(rng, T, v0, p_stop, p_burst, moving_start=True) -> np.ndarray:
    """Piecewise target speeds (cruise / stop / burst) through a first-order lag,
    i.e. bounded acceleration."""
    target = np.empty(T)
    t = 0
    while t < T:
        r = rng.random()
        if r < p_stop and t > 12:
            v, seg = 0.0, int(rng.integers(10, 40))
        elif r < p_stop + p_burst:
            v, seg = v0 * rng.uniform(1.6, 2.3), int(rng.integers(10, 30))
        else:
            v, seg = v0 * rng.uniform(0.6, 1.3), int(rng.integers(20, 70))
        target[t:t + seg] = v
        t += seg
    out = np.empty(T)
    cur = target[0] if moving_start else 0.0
    for i in range(T):
        cur += (target[i] - cur) * 0.08
        out[i] = cur
    return out


def _headings(pos: np.ndarray, initial: float) -> np.ndarray:
    d = np.gradient(pos, axis=0) if len(pos) > 1 else np.zeros_like(pos)
    speed = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    out = np.empty(len(pos))
    last = initial
    for i in range(len(pos)):
        if speed[i] > 0.05:
            last = ang[i]
        out[i] = last
    return out


def _smoothstep(x):
    x = np.clip(x, 0, 1)
    return x * x * (3 - 2 * x)


# ----------------------------------------------------------------------------- the scene


@dataclass
class Frame:
    """One rendered frame: BGR uint8 images per domain and the GT box."""

    images: dict[str, np.ndarray]
    box: np.ndarray  # (4,) x, y, w, h; NaN when the target is hidden
    mask: np.ndarray | None = None  # visible target alpha inside ``mask_origin``..
    mask_origin: tuple[int, int] = (0, 0)
    centre: tuple[float, float] = (0.0, 0.0)  # projected target centre (GT pixel coords)


@dataclass
class _Lamp:
    head: np.ndarray  # canvas px
    on: bool
    colour: np.ndarray
    power: float  # irradiance under the lamp relative to daylight


class Scene:
    """One procedural sequence: layout, trajectories and camera are fixed at
    construction (from ``seed``); :meth:`render` draws any frame on demand."""

    def __init__(self, seed: int, frames: int = 150, size: tuple[int, int] = (640, 360)):
        _check(1, frames, "both", size, seed)
        W, H = int(size[0]), int(size[1])
        self.seed, self.T, self.size = int(seed), int(frames), (W, H)
        rng = np.random.default_rng(self.seed)
        u = float(np.sqrt(W * H / _BASE_AREA))
        self.kind = str(rng.choice(KINDS, p=[0.5, 0.3, 0.2]))
        # canvas px per world unit (1 unit = 10 cm): people are filmed from lower
        k = u * {"car": 1.15, "person": 4.2, "bike": 3.0}[self.kind] * rng.uniform(0.85, 1.2)
        self.k = k
        T = self.T
        lw = 30 * k  # lane width
        lanes = 2 if self.kind == "bike" else int(rng.choice([1, 2], p=[0.4, 0.6]))
        parking = self.kind != "bike" and rng.random() < 0.4
        half = lanes * lw + (0.8 * lw if parking else 0.0)
        sw = rng.uniform(18, 30) * k * (1.6 if self.kind == "person" else 1.0)
        self.half, self.sw, self.lw, self.lanes, self.parking = half, sw, lw, lanes, parking

        # --- target motion along the road (arc length s, lateral offset d)
        v0 = {"car": rng.uniform(2.0, 4.0), "person": rng.uniform(0.45, 0.65),
              "bike": rng.uniform(1.1, 1.8)}[self.kind] * k
        p_stop = {"car": 0.12, "person": 0.18, "bike": 0.08}[self.kind]
        v = _speed_profile(rng, T, v0, p_stop, 0.12)
        travel = float(v.sum())
        margin = 2500 * u
        road = _make_road(rng, 2 * margin + travel, k, turn_at=margin + travel * rng.uniform(0.2, 0.8))
        s_t = margin + np.concatenate([[0.0], np.cumsum(v[:-1])])
        side = 1.0
        if self.kind == "car":
            lane = int(rng.integers(lanes))
            d_t = np.full(T, (lane + 0.5) * lw)
            free = [i for i in range(lanes) if i != lane]
            if free and rng.random() < 0.35:  # a lane change
                tc, dur = rng.uniform(0.2, 0.7) * T, rng.uniform(35, 60)
                d_t += (free[0] - lane) * lw * _smoothstep((np.arange(T) - tc) / dur)
                lane_busy = {lane, free[0]}
            else:
                lane_busy = {lane}
        elif self.kind == "bike":
            d_t = np.full(T, lanes * lw - 0.22 * lw)
            lane_busy = {lanes - 1}
        else:
            side = float(rng.choice([-1, 1]))
            d_walk = side * (half + sw * rng.uniform(0.35, 0.65))
            d_t = d_walk + 2.0 * k * _smooth1d(rng, T, 25)
            if rng.random() < 0.3:  # crosses the road, slowing along it meanwhile
                dur = 2 * d_walk * side / v0
                tc = rng.uniform(0.15, 0.6) * T
                ramp = _smoothstep((np.arange(T) - tc) / dur)
                d_t = d_t * (1 - 2 * ramp)
                crossing = (ramp > 0) & (ramp < 1)
                v = np.where(crossing, v * 0.25, v)
                s_t = margin + np.concatenate([[0.0], np.cumsum(v[:-1])])
            lane_busy = set()
        target_pos = road.at(s_t, d_t)

        # --- the UAV camera: follows with lag, drifts, changes altitude, yaws, jerks
        alt = np.exp(0.12 * _smooth1d(rng, T, 40))
        if rng.random() < 0.45:  # climb or descend: scale variation
            f = 2.0 ** (rng.choice([-1, 1]) * rng.uniform(0.7, 1.15))
            t0, dur = rng.uniform(0.1, 0.6) * T, rng.uniform(40, 90)
            alt *= f ** _smoothstep((np.arange(T) - t0) / dur)
        alt = np.clip(alt, 0.5, 2.2)
        theta = rng.uniform(0, 2 * np.pi) + 0.06 * _smooth1d(rng, T, 50)
        if rng.random() < 0.3:  # a yaw turn
            ang = np.deg2rad(rng.uniform(30, 100)) * rng.choice([-1, 1])
            t0, dur = rng.uniform(0.1, 0.6) * T, rng.uniform(50, 100)
            theta += ang * _smoothstep((np.arange(T) - t0) / dur)
        centre = np.empty((T, 2))
        c = target_pos[0].copy()
        for t in range(T):
            c += (target_pos[t] - c) * 0.15
            centre[t] = c
        drift = np.stack([_smooth1d(rng, T, 60) * 0.08 * W, _smooth1d(rng, T, 60) * 0.08 * H], 1)
        drift -= drift[0] * rng.uniform(0.3, 1.0)  # start near, not always at, the centre
        shake = np.stack([_smooth1d(rng, T, 1.2), _smooth1d(rng, T, 1.2)], 1) * 0.8 * u
        if rng.random() < 0.4:  # gusts: a fast jerk then a slow recovery (fast motion)
            for tj in rng.integers(5, max(6, T - 5), size=int(rng.integers(1, 3))):
                D = rng.uniform(46, 80) * u * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a) * 0.6])
                tt = np.arange(T) - tj
                g = np.where(tt < 0, 0.0, np.where(tt < 2, (tt + 1) / 2.0, np.exp(-(tt - 1) / 10.0)))
                shake += D * g[:, None]
        img_c = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
        mats = np.empty((T, 2, 3))
        lo, hi = 0.12, 0.88
        for t in range(T):
            A = alt[t] * _rot(theta[t])
            e = img_c + drift[t] + shake[t]
            p_img = A @ (target_pos[t] - centre[t]) + e
            # keep the target inside the central 76 % (the UAV pilot keeps it there)
            want = np.clip(p_img, [lo * W, lo * H], [hi * W, hi * H])
            centre[t] += np.linalg.solve(A, p_img - want)
            mats[t, :, :2] = A
            mats[t, :, 2] = e - A @ centre[t]

        # --- the canvas covers every view (plus a margin for shadows and sprites)
        corners = np.array([[0, 0], [W, 0], [0, H], [W, H]], np.float64)
        views = []
        for t in range(T):
            Ai = np.linalg.inv(mats[t, :, :2])
            views.append((corners - mats[t, :, 2]) @ Ai.T)
        views = np.concatenate(views)
        pad = 60 * k
        origin = np.floor(views.min(0) - pad)
        extent = np.ceil(views.max(0) + pad) - origin
        cw, ch = int(extent[0]), int(extent[1])
        if cw * ch > 80e6:
            raise TdaError(f"scene {seed}: world canvas {cw}x{ch} too large; use fewer --frames or a smaller --size")
        self.canvas_size = (cw, ch)
        road.shift(origin)
        target_pos = target_pos - origin
        mats[:, :, 2] += mats[:, :, :2] @ origin
        self.mats, self.alt, self.road = mats, alt, road
        self.rng = rng

        # --- agents: the target and distractors of the same kind
        self.agents: list[_Agent] = []
        tgt = self._make_agent(self.kind, road, s_t, d_t, colour=None, moving=True)
        self.target = tgt
        self._add_distractors(road, s_t, v, d_t, lane_busy, side, travel)

        # --- static world: ground, markings, buildings, trees, bridges, lamps
        self._build_world(road, s_t, target_pos)
        self._calibrate_night()

    # ------------------------------------------------------------------ agents

    def _make_agent(self, kind, road, s, d, colour=None, moving=True, reverse=False, style=None):
        rng, k, T = self.rng, self.k, self.T
        s = np.broadcast_to(np.asarray(s, np.float64), (T,))
        d = np.broadcast_to(np.asarray(d, np.float64), (T,))
        pos = road.at(s, d)
        tan = road.tangent(s[0])
        h0 = np.arctan2(tan[1], tan[0]) + (np.pi if reverse else 0.0)
        heading = _headings(pos, h0)
        if kind == "car":
            style = style or str(rng.choice(["sedan", "van", "bus"], p=[0.72, 0.22, 0.06]))
            colour = colour if colour is not None else CAR_COLOURS[rng.integers(len(CAR_COLOURS))]
            sprite, _, _ = _car_sprite(rng, k, _jitter_colour(rng, colour, 6), style)
            sprites, phase, height = [sprite], np.zeros(T, int), 15 * k
        elif kind == "person":
            colour = colour if colour is not None else CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
            sprites = _person_sprites(rng, k, _jitter_colour(rng, colour, 10))
            dist = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(pos, axis=0).T))])
            phase = (np.floor(dist / (1.1 * k) + rng.integers(8)) % 8).astype(int)  # stride ~1.1 m per cycle
            height = 17 * k
        else:
            colour = colour if colour is not None else CLOTH_COLOURS[rng.integers(len(CLOTH_COLOURS))]
            sprites, phase, height = [_bike_sprite(rng, k, _jitter_colour(rng, colour, 10))], np.zeros(T, int), 15 * k
        agent = _Agent(kind, sprites, pos, heading, phase, height, lights=moving or rng.random() < 0.1)
        agent.colour = colour  # type: ignore[attr-defined]
        return agent

    def _add_distractors(self, road, s_t, v, d_t, lane_busy, side, travel):
        rng, k, T, lw, half, sw = self.rng, self.k, self.T, self.lw, self.half, self.sw
        lanes = self.lanes
        view = max(self.size) / self.alt.min()  # canvas px across the widest view
        s_lo, s_hi = s_t[0] - view, s_t[-1] + view
        same = getattr(self.target, "colour")

        def colour():  # similar-looking distractors are the point
            return same if rng.random() < 0.3 else None

        def free_profile(v0, p_stop=0.08):
            vv = _speed_profile(rng, T, v0 * rng.uniform(0.7, 1.3), p_stop, 0.05)
            return np.concatenate([[0.0], np.cumsum(vv[:-1])])

        if self.kind in ("car", "bike"):
            n = int(rng.integers(3, 8)) if self.kind == "car" else int(rng.integers(1, 4))
            for _ in range(n):
                r = rng.random()
                if self.kind == "car" and r < 0.3 and len(lane_busy) == 1:
                    # same lane, following or leading with the target's motion
                    gap = rng.uniform(1.6, 3.0) * 45 * k * rng.choice([-1, 1])
                    a = self._make_agent("car", road, s_t + gap, d_t, colour())
                elif r < 0.65:  # oncoming traffic
                    ln = int(rng.integers(lanes))
                    s0 = rng.uniform(s_t[0], s_hi)
                    a = self._make_agent("car", road, s0 - free_profile(3.0 * k), -(ln + 0.5) * lw,
                                         colour(), reverse=True)
                else:
                    # a free lane; bike scenes keep the outer lane for the bikes
                    free = [i for i in range(lanes)
                            if i not in lane_busy and not (self.kind == "bike" and i == lanes - 1)]
                    if not free:
                        continue
                    s0 = rng.uniform(s_lo, s_t[-1])
                    a = self._make_agent("car", road, s0 + free_profile(3.0 * k), (free[0] + 0.5) * lw, colour())
                self.agents.append(a)
            if self.parking:
                for sgn in (-1, 1):
                    s = s_lo + rng.uniform(0, 60 * k)
                    while s < s_hi:
                        if rng.random() < 0.55:
                            a = self._make_agent("car", road, s, sgn * (lanes * lw + 0.4 * lw), colour(),
                                                 moving=False, reverse=sgn < 0 and rng.random() < 0.8)
                            self.agents.append(a)
                        s += rng.uniform(55, 90) * k
        if self.kind == "bike":
            for _ in range(int(rng.integers(1, 4))):
                rev = rng.random() < 0.5
                s0 = rng.uniform(s_lo, s_hi)
                prof = free_profile(1.4 * k)
                d = (lanes * lw - 0.22 * lw) * (-1 if rev else 1)
                if not rev:  # same direction: stay clear of the target along s
                    s0 = s_t[0] + rng.choice([-1, 1]) * rng.uniform(40, 120) * k
                    prof = s_t - s_t[0]
                self.agents.append(self._make_agent("bike", road, s0 - prof if rev else s0 + prof, d,
                                                    colour(), reverse=rev))
        if self.kind in ("person", "bike"):
            if self.kind == "person" and rng.random() < 0.4:
                # someone walking with the target, side by side or just behind
                if rng.random() < 0.6:
                    s, dd = s_t, d_t + rng.choice([-1, 1]) * rng.uniform(7, 12) * k
                else:
                    s, dd = s_t - rng.uniform(9, 14) * k, d_t + rng.uniform(-3, 3) * k
                self.agents.append(self._make_agent("person", road, s, dd, colour()))
            n = int(rng.integers(3, 9)) if self.kind == "person" else int(rng.integers(2, 5))
            for _ in range(n):
                sd = rng.choice([-1, 1])
                d = sd * (half + sw * rng.uniform(0.2, 0.8))
                rev = rng.random() < 0.5
                s0 = rng.uniform(s_lo, s_hi)
                prof = free_profile(0.55 * k, 0.15)
                s = s0 - prof if rev else s0 + prof
                self.agents.append(self._make_agent("person", road, s, d + 2 * k * _smooth1d(rng, T, 25),
                                                    colour(), reverse=rev))
            for _ in range(int(rng.integers(0, 3))):  # some traffic on the road too
                s0 = rng.uniform(s_lo, s_hi)
                self.agents.append(self._make_agent("car", road, s0 - free_profile(3 * k), -0.5 * lw,
                                                    None, reverse=True))

    # ------------------------------------------------------------------ world

    def _build_world(self, road: _Road, s_t, target_pos):
        rng, k, T = self.rng, self.k, self.T
        cw, ch = self.canvas_size
        shape = (ch, cw)
        half, sw, lw = self.half, self.sw, self.lw
        # ground: grass, bare soil (coarse gravel photo, brown), gravel patches; the
        # photos are shrunk to plausible grain sizes for 10 cm world units
        ground = _material(rng, "grass", shape, 0.3 * k, _jitter_colour(rng, (82, 108, 55), 10), 0.30, 10, 150 * k)
        soil = _material(rng, "gravel", shape, 0.6 * k, _jitter_colour(rng, (128, 110, 84), 10), 0.22, 8)
        m = np.clip((_smooth2d(rng, shape, 220 * k) - rng.uniform(0.0, 1.2)) * 2.0, 0, 1)
        ground += (soil - ground) * m[..., None]
        del soil
        grav = _material(rng, "gravel", shape, 0.3 * k, _jitter_colour(rng, (132, 128, 120), 8), 0.28, 6)
        m = np.clip((_smooth2d(rng, shape, 160 * k) - rng.uniform(0.8, 1.8)) * 2.0, 0, 1)
        ground += (grav - ground) * m[..., None]
        del grav

        s0, s1 = 0.0, road.length
        centre = road.offset_curve(s0, s1, 0.0)
        side_roads = []
        if rng.random() < 0.5:  # a side street joining where the target passes
            sj = float(np.interp(rng.uniform(0.25, 0.9), np.linspace(0, 1, T), s_t))
            p, t = road.at(sj), road.tangent(sj)
            nrm = np.array([-t[1], t[0]]) * rng.choice([-1, 1])
            far = 3000 * k
            side_roads.append((p - nrm * (far if rng.random() < 0.5 else 0.0), p + nrm * far, sj))
        # sidewalk (pavers from the brick photo), curb, asphalt
        walk = np.zeros(shape, np.uint8)
        _polyline(walk, centre, 2 * (half + sw))
        for a, b, _ in side_roads:
            _polyline(walk, [a, b], 2 * (lw + sw))
        pav = _material(rng, "brick", shape, 0.12 * k, _jitter_colour(rng, (158, 152, 142), 10), 0.22, 6)
        _blend(ground, walk, pav)
        del pav
        curb = np.zeros(shape, np.uint8)
        _polyline(curb, centre, 2 * half + 3 * k)
        for a, b, _ in side_roads:
            _polyline(curb, [a, b], 2 * lw + 3 * k)
        _blend(ground, curb, np.array([190, 188, 182], np.float32))
        asphalt_mask = np.zeros(shape, np.uint8)
        _polyline(asphalt_mask, centre, 2 * half)
        for a, b, _ in side_roads:
            _polyline(asphalt_mask, [a, b], 2 * lw)
        asphalt = _material(rng, "gravel", shape, 0.1 * k, _jitter_colour(rng, (84, 84, 86), 6), 0.2, 7, 90 * k)
        _blend(ground, asphalt_mask, asphalt)
        del asphalt
        # markings, worn in places
        marks = np.zeros(shape, np.uint8)
        dash, gap = 30 * k, 45 * k
        lanes = self.lanes

        def dashed(d):
            s = s0
            while s < s1:
                _polyline(marks, road.offset_curve(s, min(s + dash, s1), d, step=4 * k), 1.5 * k)
                s += dash + gap

        if lanes == 2:
            dashed(lw)
            dashed(-lw)
        yellow = np.zeros(shape, np.uint8)
        for d in (-1.2 * k, 1.2 * k):
            _polyline(yellow, road.offset_curve(s0, s1, d, step=4 * k), 1.2 * k)
        for d in (-(lanes * lw - 2 * k), lanes * lw - 2 * k):
            _polyline(marks, road.offset_curve(s0, s1, d, step=4 * k), 1.2 * k)
        for a, b, sj in side_roads:  # zebra crossing next to the junction
            t = road.tangent(sj)
            for d in np.arange(-half + 3 * k, half - 3 * k, 6 * k):
                p0 = road.at(sj - lw - 12 * k, d)
                _polyline(marks, [p0, p0 + t * 14 * k], 3.5 * k)
        wear = np.clip(0.75 + 0.35 * _smooth2d(rng, shape, 25 * k), 0.2, 1.0)
        marks = (marks * wear).astype(np.uint8)
        _blend(ground, marks, np.array([228, 228, 220], np.float32), 0.9)
        _blend(ground, (yellow * wear).astype(np.uint8), np.array([215, 180, 60], np.float32), 0.9)

        # day shading (255 = sun) and the occluder layer (trees, bridges)
        shade = np.full(shape, 255, np.uint8)
        occ = np.zeros(shape + (4,), np.float32)  # straight RGB (sRGB floats), alpha
        self.sun = _rot(rng.uniform(0, 2 * np.pi)) @ np.array([1.0, 0.0]) * rng.uniform(0.3, 0.8)
        self.sky = rng.uniform(0.25, 0.4)  # skylight fills the shadows

        dist_road = cv2.distanceTransform((walk == 0).astype(np.uint8), cv2.DIST_L2, 5)

        # buildings: flat or pitched roofs well off the road
        roofs = [(128, 62, 50), (92, 92, 98), (150, 140, 122), (70, 72, 76), (160, 160, 165)]
        n_try = int(cw * ch / (160 * k) ** 2) + 4
        taken = np.zeros(shape, np.uint8)
        for _ in range(n_try):
            bw_, bh_ = rng.uniform(80, 220) * k, rng.uniform(60, 150) * k
            cx, cy = rng.uniform(0, cw), rng.uniform(0, ch)
            r = 0.5 * np.hypot(bw_, bh_)
            if dist_road[int(min(cy, ch - 1)), int(min(cx, cw - 1))] < r + 8 * k:
                continue
            a = rng.uniform(0, np.pi) if rng.random() < 0.3 else np.arctan2(*road.tangent(
                float(np.argmin(np.sum((centre - [cx, cy]) ** 2, 1))) * road.ds * 2)[::-1])
            R = _rot(a)
            poly = np.array([[-bw_, -bh_], [bw_, -bh_], [bw_, bh_], [-bw_, bh_]]) / 2 @ R.T + [cx, cy]
            x0, y0 = np.floor(poly.min(0) - 2).astype(int)
            x1, y1 = np.ceil(poly.max(0) + 2).astype(int)
            if x0 < 0 or y0 < 0 or x1 >= cw or y1 >= ch or taken[y0:y1, x0:x1].any():
                continue
            taken[y0:y1, x0:x1] = 1
            bm = np.zeros((y1 - y0, x1 - x0), np.uint8)
            _fill(bm, poly - (x0, y0))
            h_b = rng.uniform(60, 220) * k
            # shadow: the roof swept along the sun, drawn in a window around both
            sp = np.concatenate([poly, poly + self.sun * h_b])
            wx0, wy0 = np.maximum(np.floor(sp.min(0)).astype(int) - 2, 0)
            wx1, wy1 = np.minimum(np.ceil(sp.max(0)).astype(int) + 2, (cw, ch))
            sh = np.zeros((wy1 - wy0, wx1 - wx0), np.uint8)
            for f in np.linspace(0, 1, 8):
                _fill(sh, poly + self.sun * h_b * f - (wx0, wy0))
            np.minimum(shade[wy0:wy1, wx0:wx1], 255 - sh, out=shade[wy0:wy1, wx0:wx1])
            colour = _jitter_colour(rng, roofs[rng.integers(len(roofs))], 8)
            sub = (slice(y0, y1), slice(x0, x1))
            rt = _material(rng, str(rng.choice(["brick", "gravel"])), (y1 - y0, x1 - x0),
                           0.15 * k, colour, 0.2, 5)
            if rng.random() < 0.5:  # pitched: the two halves lit differently
                yy, xx = np.mgrid[y0:y1, x0:x1]
                across = (xx - cx) * -np.sin(a) + (yy - cy) * np.cos(a)
                facing = np.sign(-np.sin(a) * self.sun[0] + np.cos(a) * self.sun[1])
                rt *= np.where(across * facing > 0, 0.78, 1.08)[..., None]
                rt *= (1 - 0.35 * np.exp(-(across / (1.2 * k)) ** 2))[..., None]  # ridge
            edge = cv2.morphologyEx(bm, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
            rt = rt * (1 - 0.35 * edge[..., None] / 255.0)
            _blend(ground[sub], bm, rt)

        # trees: canopies along the sidewalks and in the grass; some overhang the road
        canopy_cols = [(52, 78, 38), (66, 92, 44), (40, 62, 34), (78, 98, 52)]
        trees = []
        for sgn in (-1, 1):
            s = rng.uniform(0, 80 * k)
            gap_ = rng.uniform(50, 120) * k
            while s < s1:
                if rng.random() < 0.6:
                    trees.append((road.at(s, sgn * (half + sw + rng.uniform(-4, 14) * k)), rng.uniform(12, 26) * k))
                s += gap_ * rng.uniform(0.7, 1.3)
        for _ in range(int(cw * ch / (200 * k) ** 2)):
            p = np.array([rng.uniform(0, cw), rng.uniform(0, ch)])
            if dist_road[int(p[1]), int(p[0])] > 30 * k and not taken[int(p[1]), int(p[0])]:
                trees.append((p, rng.uniform(12, 30) * k))
        # keep the target's first frames clear
        first = target_pos[: min(T, 8)]
        tsize = 30 * k
        trees = [(p, r) for p, r in trees if np.min(np.hypot(*(first - p).T)) > r + tsize]
        if rng.random() < 0.5:  # a canopy right over the target's path: occlusion
            for _ in range(int(rng.integers(1, 3))):
                tt = int(rng.uniform(0.3, 0.85) * T)
                p = target_pos[tt] + rng.normal(0, 4 * k, 2)
                if np.min(np.hypot(*(first - p).T)) > 40 * k + tsize:
                    trees.append((p, rng.uniform(16, 32) * k * (1.4 if self.kind == "car" else 1.0)))
        for p, r in trees:
            if -2 * r < p[0] < cw + 2 * r and -2 * r < p[1] < ch + 2 * r:
                self._tree(rng, occ, shade, p, r, canopy_cols)
        # a bridge over the road where the target passes (cars and bikes)
        if self.kind != "person" and rng.random() < 0.3:
            tt = rng.uniform(0.35, 0.85) * T
            sb = float(np.interp(tt, np.arange(T), s_t))
            p, t = road.at(sb), road.tangent(sb)
            if np.min(np.hypot(*(first - p).T)) > 120 * k:
                nrm = np.array([-t[1], t[0]])
                wid, lng = rng.uniform(25, 45) * k, half + sw + 400 * k
                poly = np.array([p - nrm * lng - t * wid / 2, p + nrm * lng - t * wid / 2,
                                 p + nrm * lng + t * wid / 2, p - nrm * lng + t * wid / 2])
                bm = np.zeros(shape, np.uint8)
                _fill(bm, poly)
                conc = _material(rng, "gravel", shape, 0.3 * k, _jitter_colour(rng, (150, 150, 146), 6), 0.2, 5)
                rails = np.zeros(shape, np.uint8)
                for e in (-1, 1):
                    off = e * t * (wid / 2 - 1.5 * k)
                    _polyline(rails, [p - nrm * lng + off, p + nrm * lng + off], 2 * k)
                conc = conc * (1 - 0.45 * rails[..., None] / 255.0)
                x, y, w, h = cv2.boundingRect(bm)
                sub = (slice(y, y + h), slice(x, x + w))
                _over(occ[sub], conc[sub], bm[sub].astype(np.float32) / 255.0)
                sh = np.zeros(shape, np.uint8)
                _fill(sh, poly + self.sun * 70 * k)
                shade = np.minimum(shade, 255 - sh)

        # street lamps: pole shadow by day, light pools by night. Lit on both sides,
        # on one side only, or not at all (a dim suburban road: ambient + headlights)
        self.lamps: list[_Lamp] = []
        spacing = rng.uniform(110, 200) * k
        stagger = rng.random() < 0.5
        style = rng.random()
        sides = [(-1, 1), (int(rng.choice([-1, 1])),), ()][int(rng.choice(3, p=[0.6, 0.3, 0.1]))]
        dead = rng.uniform(0.05, 0.3)  # fraction of lamps out of order
        sodium, led = np.array([1.0, 0.56, 0.2]), np.array([0.85, 0.93, 1.0])
        arms, heads, poles = (np.zeros(shape, np.uint8) for _ in range(3))
        for sgn in sides:
            s = rng.uniform(0, spacing) + (spacing / 2 if stagger and sgn > 0 else 0)
            while s < s1:
                base = road.at(s, sgn * (half + 3 * k))
                head = road.at(s, sgn * (half - 10 * k))
                on = rng.random() > dead
                col = sodium if style < 0.5 else led if style < 0.8 else (sodium if rng.random() < 0.5 else led)
                power = rng.uniform(0.25, 0.8)
                s += spacing
                if not (-200 * k < head[0] < cw + 200 * k and -200 * k < head[1] < ch + 200 * k):
                    continue
                self.lamps.append(_Lamp(head, on, col, power))
                t = road.tangent(s - spacing)
                _polyline(arms, [base, head], 1.2 * k)
                _polyline(heads, [head - t * 2.5 * k, head + t * 2.5 * k], 2.2 * k)
                _polyline(poles, [base, base + self.sun * 80 * k], 1.2 * k)
        _blend(ground, arms, np.array([70, 70, 72], np.float32))
        _blend(ground, heads, np.array([95, 95, 98], np.float32))
        shade = np.minimum(shade, 255 - (poles * 0.8).astype(np.uint8))
        shade = cv2.GaussianBlur(shade, (0, 0), max(0.8, 1.2 * k))  # penumbra
        # albedo (sRGB) and day shading in one 4-channel image: one warp per frame
        self.ground = np.dstack([np.clip(ground, 0, 255).astype(np.uint8), shade])
        occ_a = occ[..., 3]
        self.occ = np.dstack([np.clip(occ[..., :3], 0, 255), occ_a * 255]).astype(np.uint8)

        # night irradiance (relative to daylight) at 1/4 resolution: smooth anyway
        q = 4
        irr = np.zeros((ch // q + 1, cw // q + 1, 3), np.float32)
        lamp_h = rng.uniform(28, 45) * k  # lamp height (canvas px): the pool radius
        for lamp in self.lamps:
            if lamp.on:
                self._pool(irr, lamp.head / q, lamp_h / q, lamp.colour * lamp.power)
        for _ in range(int(rng.integers(0, 4))):  # shop fronts / entrance lights
            p = np.array([rng.uniform(0, cw), rng.uniform(0, ch)])
            self._pool(irr, p / q, rng.uniform(30, 60) * k / q, led * rng.uniform(0.1, 0.4))
        self.irr = irr
        self.irr_q = q
        self.night_style = "sodium" if style < 0.5 else "led" if style < 0.8 else "mixed"

    def _pool(self, irr, c, h, colour):
        """Street lamp at height h over ground point c. Irradiance = intensity x cos(incidence)
        / distance^2 = cos^3, times a cut-off luminaire's cos^2 beam: E0 cos^5 =
        E0 / (1 + r^2/h^2)^2.5, less its value at the 4h window edge (no seam)."""
        r = 4 * h
        x0, x1 = int(max(0, c[0] - r)), int(min(irr.shape[1], c[0] + r + 1))
        y0, y1 = int(max(0, c[1] - r)), int(min(irr.shape[0], c[1] + r + 1))
        if x1 <= x0 or y1 <= y0:
            return
        yy, xx = np.mgrid[y0:y1, x0:x1]
        tail = 1.0 / 17.0 ** 2.5
        e = np.maximum(1.0 / (1 + ((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / h ** 2) ** 2.5 - tail, 0) / (1 - tail)
        irr[y0:y1, x0:x1] += e[..., None].astype(np.float32) * np.asarray(colour, np.float32)

    def _tree(self, rng, occ, shade, p, r, cols):
        ch, cw = shade.shape
        n = int(np.ceil(1.5 * r)) + 2
        x0, y0 = int(p[0]) - n, int(p[1]) - n
        size = 2 * n + 1
        m = np.zeros((size, size), np.uint8)
        for _ in range(int(rng.integers(3, 7))):
            c = np.array([n, n]) + rng.normal(0, 0.35 * r, 2)
            cv2.circle(m, tuple(int(v) for v in _ipts(c)), int(rng.uniform(0.45, 0.7) * r * 16), 255, -1,
                       cv2.LINE_AA, _SHIFT)
        leaves = _tiled(rng, "grass", (size, size), 0.35 * self.k)
        soft = cv2.GaussianBlur(m.astype(np.float32) / 255.0, (0, 0), 0.12 * r) + 0.12 * leaves
        alpha = np.clip((soft - 0.45) * 5, 0, 1)
        yy, xx = np.mgrid[0:size, 0:size]
        dome = np.clip(1 - ((xx - n) ** 2 + (yy - n) ** 2) / (1.2 * r) ** 2, 0, 1)
        toward_sun = -((xx - n) * self.sun[0] + (yy - n) * self.sun[1]) / (r * np.linalg.norm(self.sun) + 1e-6)
        light = 0.6 + 0.35 * dome + 0.25 * np.clip(toward_sun, -1, 1)
        col = _jitter_colour(rng, cols[rng.integers(len(cols))], 8)
        rgb = col * light[..., None] * (1 + 0.4 * leaves[..., None])
        # clip to the canvas
        ox0, oy0 = max(0, x0), max(0, y0)
        ox1, oy1 = min(cw, x0 + size), min(ch, y0 + size)
        if ox1 <= ox0 or oy1 <= oy0:
            return
        sl = (slice(oy0 - y0, oy1 - y0), slice(ox0 - x0, ox1 - x0))
        _over(occ[oy0:oy1, ox0:ox1], rgb[sl], alpha[sl])
        # its shadow on the ground, offset by the tree height along the sun
        off = self.sun * rng.uniform(50, 90) * self.k
        M = np.float32([[1, 0, x0 + off[0]], [0, 1, y0 + off[1]]])
        sx0, sy0 = int(max(0, x0 + off[0])), int(max(0, y0 + off[1]))
        sx1, sy1 = int(min(cw, x0 + off[0] + size)), int(min(ch, y0 + off[1] + size))
        if sx1 > sx0 and sy1 > sy0:
            M[0, 2] -= sx0
            M[1, 2] -= sy0
            sa = cv2.warpAffine(alpha.astype(np.float32), M, (sx1 - sx0, sy1 - sy0))
            region = shade[sy0:sy1, sx0:sx1]
            np.minimum(region, (255 * (1 - 0.88 * sa)).astype(np.uint8), out=region)

    # ------------------------------------------------------------------ night camera

    def _calibrate_night(self):
        """Per-scene night camera: one fixed exposure chosen from frame 1 so its mean
        lands at 10-28 grey levels (what real night UAV footage shows)."""
        rng = self.rng
        self.ambient = rng.uniform(0.006, 0.02) * (np.array([1.0, 0.78, 0.58]) if rng.random() < 0.6
                                                   else np.array([0.62, 0.76, 1.0]))
        self.irr += self.ambient.astype(np.float32)  # sky glow everywhere
        self.shot = 1.0 / rng.uniform(1000, 3000)  # linear output units per photo-electron
        self.read = rng.uniform(0.0004, 0.001)
        self.cast = np.array([1 + rng.uniform(-0.05, 0.15), 1.0, 1 + rng.uniform(-0.15, 0.05)], np.float32)
        self.black = rng.uniform(1.0, 3.0)
        self.exposure_frac = rng.uniform(0.4, 0.9)
        self.day_exposure = rng.uniform(0.85, 1.1)
        want = rng.uniform(10, 28)
        self.gain = 1.0
        lin = self._layers(0, night=True)["night"]
        small = cv2.resize(lin, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA) * self.cast
        lo, hi = -6.0, 6.0  # bisection on log gain
        for _ in range(30):
            mid = (lo + hi) / 2
            m = _to_srgb(small * np.float32(np.exp(mid)), self.black).mean()
            lo, hi = (mid, hi) if m < want else (lo, mid)
        self.gain = float(np.exp((lo + hi) / 2))

    # ------------------------------------------------------------------ rendering

    def _warp_sprite(self, M, sprite, img, dst_shape, extra=None):
        """Warp a sprite (or its beam) by canvas→image M; returns (patch, x0, y0)."""
        H, W = dst_shape
        h, w = img.shape[:2]
        corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], np.float64) - 0.5
        pts = _apply(M, corners)
        x0, y0 = np.floor(pts.min(0)).astype(int) - 1
        x1, y1 = np.ceil(pts.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
        if x1 <= x0 or y1 <= y0:
            return None, 0, 0
        Mr = M.copy()
        Mr[:, 2] -= (x0, y0)
        patch = cv2.warpAffine(img, Mr, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return patch, x0, y0

    def _agent_affine(self, t, agent):
        sprite = agent.sprites[agent.phase[t]]
        R = _rot(agent.heading[t])
        c = np.array(sprite.centre)
        A = np.empty((2, 3))
        A[:, :2] = R / sprite.ss
        A[:, 2] = agent.pos[t] - R @ c / sprite.ss
        return sprite, R, _compose(self.mats[t], A)

    def _layers(self, t: int, night: bool = True) -> dict:
        """Linear-light day and night radiance of frame t, and the target's mask.

        Written for speed: every full-frame float operation costs ~0.5 ms, so
        colour-neutral terms stay single-channel and work is done in place."""
        W, H = self.size
        M = self.mats[t]
        ground = cv2.warpAffine(self.ground, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        albedo = cv2.LUT(cv2.cvtColor(ground, cv2.COLOR_RGBA2RGB), _SRGB2LIN)
        env = ground[..., 3].astype(np.float32)
        env *= 1 / 255.0
        shade = env.copy()
        if night:
            Mq = M.copy()
            Mq[:, :2] *= self.irr_q
            irr = cv2.warpAffine(self.irr, Mq, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            emis = np.zeros((H, W, 3), np.float32)
            beams = np.zeros((H, W), np.float32)
            lit = False
        visible = []
        margin = 150 * self.k * self.alt[t]
        for agent in self.agents + [self.target]:  # the target is drawn last
            p = _apply(M, agent.pos[t][None])[0]
            if not (-margin < p[0] < W + margin and -margin < p[1] < H + margin):
                continue
            sprite, R, Ms = self._agent_affine(t, agent)
            patch, x0, y0 = self._warp_sprite(Ms, sprite, sprite.rgba, (H, W))
            if patch is None:
                continue
            visible.append((agent, sprite, R, Ms, patch, x0, y0))
            # drop shadow: the silhouette shifted along the sun (day only; whole pixels,
            # it is soft anyway)
            dx, dy = np.round(M[:, :2] @ (self.sun * agent.height)).astype(int)
            ph, pw = patch.shape[:2]
            sx0, sy0 = max(x0 + dx, 0), max(y0 + dy, 0)
            sx1, sy1 = min(x0 + dx + pw, W), min(y0 + dy + ph, H)
            if sx1 > sx0 and sy1 > sy0:
                sa = patch[sy0 - y0 - dy:sy1 - y0 - dy, sx0 - x0 - dx:sx1 - x0 - dx, 3]
                shade[sy0:sy1, sx0:sx1] *= 1 - 0.7 * sa
        tmask = None
        for agent, sprite, R, Ms, patch, x0, y0 in visible:
            sl = (slice(y0, y0 + patch.shape[0]), slice(x0, x0 + patch.shape[1]))
            a = patch[..., 3:4]
            albedo[sl] = albedo[sl] * (1 - a) + patch[..., :3]
            shade[sl] = shade[sl] * (1 - a[..., 0]) + env[sl] * a[..., 0]  # not its own shadow
            if agent is self.target:
                tmask = (patch[..., 3].copy(), x0, y0)
            if night and agent.lights:
                if sprite.emissive is not None:
                    e, ex, ey = self._warp_sprite(Ms, sprite, sprite.emissive, (H, W))
                    if e is not None:
                        emis[ey:ey + e.shape[0], ex:ex + e.shape[1]] += e
                        lit = True
                if sprite.beam is not None:
                    B = np.empty((2, 3))
                    B[:, :2] = R / sprite.beam_ss
                    B[:, 2] = agent.pos[t] + R @ np.array(sprite.beam_origin)
                    b, bx, by = self._warp_sprite(_compose(M, B), sprite, sprite.beam, (H, W))
                    if b is not None:
                        beams[by:by + b.shape[0], bx:bx + b.shape[1]] += b
        # occluders (tree canopies, bridges) over everything at ground level,
        # composited only in the 32x32 tiles they touch
        occ = cv2.warpAffine(self.occ, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        oa_full = occ[..., 3]
        tile = 32
        th, tw = -(-H // tile), -(-W // tile)
        padded = np.zeros((th * tile, tw * tile), np.uint8)
        padded[:H, :W] = oa_full
        busy = padded.reshape(th, tile, tw, tile).max(axis=(1, 3)) > 0
        for i in np.flatnonzero(busy.any(1)):
            row = np.concatenate([[False], busy[i], [False]])
            starts = np.flatnonzero(row[1:] & ~row[:-1])
            stops = np.flatnonzero(~row[1:] & row[:-1])
            for j0, j1 in zip(starts, stops):
                sl = (slice(i * tile, min(H, (i + 1) * tile)), slice(j0 * tile, min(W, j1 * tile)))
                oa = oa_full[sl].astype(np.float32) * (1 / 255.0)
                albedo[sl] += (cv2.LUT(np.ascontiguousarray(occ[sl][..., :3]), _SRGB2LIN) - albedo[sl]) * oa[..., None]
                shade[sl] += (1.0 - shade[sl]) * oa  # canopy tops are in the sun
        out = {"mask": None}
        if tmask is not None:
            tm, x0, y0 = tmask
            oa_t = oa_full[y0:y0 + tm.shape[0], x0:x0 + tm.shape[1]].astype(np.float32) / 255.0
            out["mask"] = (tm * (1 - oa_t), x0, y0)
            out["unoccluded"] = int((tm > 0.5).sum())
        # sun plus sky light (the sky is all the shadows get)
        shade *= self.day_exposure / (1 + self.sky)
        shade += self.sky * self.day_exposure / (1 + self.sky)
        out["day"] = cv2.multiply(albedo, cv2.cvtColor(shade, cv2.COLOR_GRAY2RGB))  # (numpy broadcasting is 3x slower)
        if night:
            if self.lamps:
                heads = _apply(M, np.array([lp.head for lp in self.lamps]))
                rad = max(1.0, 1.6 * self.k * self.alt[t])
                for lp, q in zip(self.lamps, heads):
                    if lp.on and -10 < q[0] < W + 10 and -10 < q[1] < H + 10:
                        col = tuple(float(c) for c in 0.6 + 3.0 * lp.colour)
                        cv2.circle(emis, tuple(int(v) for v in _ipts(q)), int(rad * 16), col, -1,
                                   cv2.LINE_8, _SHIFT)
                        lit = True
            irr += cv2.cvtColor(beams, cv2.COLOR_GRAY2RGB)  # headlights: near-white
            nl = np.multiply(irr, albedo, out=irr)
            if lit:  # lights are point-like: add them with a glow (lens bloom)
                small = cv2.resize(emis, (max(1, W // 4), max(1, H // 4)), interpolation=cv2.INTER_AREA)
                bloom = cv2.GaussianBlur(small, (0, 0), 1.5 * max(1.0, self.k * self.alt[t] / 2))
                emis += cv2.resize(bloom, (W, H), interpolation=cv2.INTER_LINEAR)
                nl += emis
            out["night"] = nl
        return out

    def _box(self, mask) -> tuple[np.ndarray, tuple]:
        nan = np.full(4, np.nan)
        if mask is None:
            return nan, None
        vis, x0, y0 = mask
        full = int((vis > 0.5).sum())
        if full < 4:
            return nan, None
        cols, rows = vis.max(0), vis.max(1)

        def edges(profile):
            idx = np.flatnonzero(profile >= 0.5)
            i, j = idx[0], idx[-1]
            lo = float(i) if i == 0 else (i - 0.5) + (0.5 - profile[i - 1]) / (profile[i] - profile[i - 1])
            hi = float(j + 1) if j == len(profile) - 1 else \
                (j + 0.5) + (profile[j] - 0.5) / (profile[j] - profile[j + 1])
            return lo, hi

        xa, xb = edges(cols)
        ya, yb = edges(rows)
        return np.array([x0 + xa, y0 + ya, xb - xa, yb - ya]), vis

    def render(self, t: int, domains=DOMAINS) -> Frame:
        """Frame ``t`` (0-based) in the given domains."""
        if not 0 <= t < self.T:
            raise IndexError(t)
        layers = self._layers(t, night="night" in domains)
        box, _ = self._box(layers["mask"])
        if layers["mask"] is not None:
            unocc = layers["unoccluded"]
            if np.isfinite(box[0]) and (layers["mask"][0] > 0.5).sum() < 0.03 * unocc:
                box = np.full(4, np.nan)
        images = {}
        if "day" in domains:
            images["day"] = cv2.cvtColor(_to_srgb(layers["day"]), cv2.COLOR_RGB2BGR)
        if "night" in domains:
            images["night"] = self._night_camera(t, layers["night"])
        c = _apply(self.mats[t], self.target.pos[t][None])[0] + 0.5
        m = layers["mask"]
        return Frame(images, box, None if m is None else m[0], (0, 0) if m is None else (m[1], m[2]),
                     (float(c[0]), float(c[1])))

    def _night_camera(self, t, lin) -> np.ndarray:
        W, H = self.size
        rng = np.random.default_rng([self.seed, t, 7])
        # motion blur: the image moves during the long night exposure
        if t > 0:
            c = np.array([(W - 1) / 2.0, (H - 1) / 2.0])
            world = np.linalg.solve(self.mats[t][:, :2], c - self.mats[t][:, 2])
            d = (c - _apply(self.mats[t - 1], world[None])[0]) * self.exposure_frac
            n = float(np.hypot(*d))
            if n > 1.0:
                size = int(np.ceil(n)) | 1
                ker = np.zeros((size, size), np.uint8)
                h = (size - 1) / 2
                _polyline(ker, [[h - d[0] / 2, h - d[1] / 2], [h + d[0] / 2, h + d[1] / 2]], 1)
                ker = ker.astype(np.float32) / float(ker.sum())
                lin = cv2.filter2D(lin, -1, ker, borderType=cv2.BORDER_REFLECT)
        v = np.multiply(lin, np.float32(self.gain) * self.cast, out=lin if lin.flags.writeable else None)
        # shot noise (Gaussian approximation of Poisson counts: variance ∝ signal) plus
        # read noise; the chroma part at half resolution, blotchy like demosaiced noise
        sigma = v * np.float32(self.shot)
        sigma += np.float32(self.read ** 2)
        cv2.sqrt(sigma, sigma)
        z = cv2.resize(_gauss(rng, ((H + 1) // 2, (W + 1) // 2, 3), 0.9), (W, H), interpolation=cv2.INTER_LINEAR)
        z += cv2.cvtColor(_gauss(rng, (H, W), 0.75), cv2.COLOR_GRAY2RGB)
        sigma *= z
        v += sigma
        return cv2.cvtColor(_to_srgb(v, self.black), cv2.COLOR_RGB2BGR)


# ----------------------------------------------------------------------------- public API


def scene_seed(seed: int, index: int) -> int:
    """The seed of sequence ``index`` in a benchmark generated with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, np.uint64)[0] >> 1)


def encode_jpeg(image: np.ndarray, domain: str) -> bytes:
    """The JPEG bytes a benchmark holds for a rendered frame of ``domain``."""
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY[domain]])
    if not ok:  # pragma: no cover
        raise TdaError("JPEG encoding failed")
    return buf.tobytes()


def render_scene(seed: int, frames: int = 150, size: tuple[int, int] = (640, 360), jpeg: bool = False):
    """Render one scene in memory: ``(day_frames, night_frames, gt)``.

    Frames are BGR uint8; with ``jpeg=True`` they went through the benchmark's JPEG
    compression (night's is stronger), as a tracker reading the files would see them.
    ``gt`` is (frames, 4) float64 x, y, w, h, NaN rows where the target is hidden.
    For training code that wants a scene's frames one at a time, use :class:`Scene`.
    """
    _check(1, frames, "both", size, seed)
    scene = Scene(seed, frames, size)
    out = {d: [] for d in DOMAINS}
    gt = np.empty((frames, 4))
    for t in range(frames):
        f = scene.render(t)
        for d in DOMAINS:
            img = f.images[d]
            if jpeg:
                img = cv2.imdecode(np.frombuffer(encode_jpeg(img, d), np.uint8), cv2.IMREAD_COLOR)
            out[d].append(img)
        gt[t] = f.box
    return out["day"], out["night"], gt


def _check(sequences, frames, domain, size, seed):
    if isinstance(sequences, bool) or not isinstance(sequences, (int, np.integer)) or not 1 <= sequences <= 100000:
        raise TdaError(f"--sequences must be an integer from 1 to 100000, got {sequences!r}")
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or not 2 <= frames <= MAX_FRAMES:
        raise TdaError(f"--frames must be an integer from 2 to {MAX_FRAMES}, got {frames!r}")
    if domain not in ("day", "night", "both"):
        raise TdaError(f"--domain must be day, night or both, got {domain!r}")
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise TdaError(f"--size must be WIDTHxHEIGHT, got {size!r}") from None
    lo, hi = SIZE_RANGE
    if not (lo <= w <= hi and lo <= h <= hi):
        raise TdaError(f"--size {w}x{h}: width and height must be {lo} to {hi} pixels")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
        raise TdaError(f"--seed must be a non-negative integer, got {seed!r}")


def _write_json(path: Path, data) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def _render_sequence(job) -> tuple[str, dict]:
    """Render and write one sequence into every benchmark folder (worker entry)."""
    name, seed, frames, size, roots = job
    scene = Scene(seed, frames, size)
    domains = tuple(roots)
    tmps = {}
    for dom, root in roots.items():
        tmp = Path(root) / "data_seq" / f".{name}.partial"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        tmps[dom] = tmp
    gt = np.empty((frames, 4))
    lum = {dom: np.empty(frames) for dom in domains}
    for t in range(frames):
        f = scene.render(t, domains)
        gt[t] = f.box
        for dom in domains:
            img = f.images[dom]
            (tmps[dom] / f"{t + 1:06d}.jpg").write_bytes(encode_jpeg(img, dom))
            lum[dom][t] = box_luminance(img, f.box) if np.isfinite(f.box[0]) else np.nan
    lines = "".join("NaN,NaN,NaN,NaN\n" if not np.isfinite(b[0]) else
                    f"{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f}\n" for b in gt)
    attrs = {}
    for dom, root in roots.items():
        final = Path(root) / "data_seq" / name
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmps[dom], final)
        anno = Path(root) / "anno"
        anno.mkdir(exist_ok=True)
        tmp = anno / f".{name}.txt.partial"
        tmp.write_text(lines)
        os.replace(tmp, anno / f"{name}.txt")  # the anno file last: the sequence is complete
        attrs[dom] = compute_attributes(gt, luminance=lum[dom])
    return name, {"kind": scene.kind, "attributes": attrs}


def _worker_init():
    cv2.setNumThreads(1)


def synthesize(out, sequences: int = 8, frames: int = 150, domain: str = "both",
               size: tuple[int, int] = (640, 360), seed: int = 0, workers: int = 0,
               overwrite: bool = False, progress=None) -> list[Path]:
    """Write a synthetic benchmark (or a day and a night one) under ``out``.

    Returns the benchmark folders: ``[out]`` for one domain, ``[out/day, out/night]``
    for ``both``. A killed run leaves no ``meta.json`` (written last); running the
    same command again resumes, keeping the sequences already finished. ``workers``
    processes render sequences in parallel (0: one per CPU core, at most one per
    sequence); the bytes written don't depend on it.
    """
    _check(sequences, frames, domain, size, seed)
    size = (int(size[0]), int(size[1]))
    out = Path(out)
    domains = DOMAINS if domain == "both" else (domain,)
    roots = {d: (out / d if domain == "both" else out) for d in domains}
    options = {"sequences": int(sequences), "frames": int(frames), "domain": domain,
               "size": list(size), "seed": int(seed), "generator_version": GENERATOR_VERSION}
    progress_file = out / ".synth-progress.json"

    if out.exists() and not out.is_dir():
        raise TdaError(f"output {out} exists and is not a folder")
    state = {"options": options, "done": {}}
    if progress_file.is_file():
        try:
            previous = json.loads(progress_file.read_text())
        except (OSError, ValueError):
            previous = {}
        if previous.get("options") == options and not overwrite:
            state = previous  # resume
    elif out.is_dir() and any(out.iterdir()) and not overwrite:
        metas = [r / "meta.json" for r in roots.values()]
        if all(m.is_file() for m in metas):
            try:
                same = all(json.loads(m.read_text()).get("options") == options for m in metas)
            except (OSError, ValueError):
                same = False
            if same:
                return list(roots.values())  # already generated with these options
        raise TdaError(f"output folder {out} is not empty (use --overwrite to replace it)")
    if overwrite and out.is_dir():
        # remove only what a synthetic benchmark consists of, never unrelated files
        for root in {out} | {out / d for d in DOMAINS}:
            for part in ("data_seq", "anno"):
                if (root / part).is_dir():
                    shutil.rmtree(root / part)
            for f in ("attributes.json", "meta.json"):
                (root / f).unlink(missing_ok=True)
        progress_file.unlink(missing_ok=True)
        state = {"options": options, "done": {}}
    for root in roots.values():
        (root / "data_seq").mkdir(parents=True, exist_ok=True)
        (root / "anno").mkdir(exist_ok=True)
        (root / "meta.json").unlink(missing_ok=True)
    _write_json(progress_file, state)

    names = [f"seq{i + 1:03d}" for i in range(sequences)]
    jobs = []
    for i, name in enumerate(names):
        complete = name in state["done"] and all(
            (r / "data_seq" / name).is_dir() and (r / "anno" / f"{name}.txt").is_file() for r in roots.values())
        if not complete:
            state["done"].pop(name, None)
            jobs.append((name, scene_seed(seed, i), frames, size, {d: str(r) for d, r in roots.items()}))

    def record(result):
        name, info = result
        state["done"][name] = info
        _write_json(progress_file, state)
        if progress:
            progress(name, info)

    n_workers = min(workers or os.cpu_count() or 1, len(jobs))
    if n_workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            record(_render_sequence(job))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init) as pool:
            for result in pool.map(_render_sequence, jobs):
                record(result)

    from .. import __version__

    for dom, root in roots.items():
        attrs = {n: state["done"][n]["attributes"][dom] for n in names}
        _write_json(root / "attributes.json", attrs)
    for dom, root in roots.items():  # meta.json last: the benchmark is complete
        meta = {"generator": "tdatrack.data.synth", "generator_version": GENERATOR_VERSION,
                "tdatrack_version": __version__, "domain": dom, "options": options,
                "jpeg_quality": JPEG_QUALITY[dom], "sequences": names,
                "kinds": {n: state["done"][n]["kind"] for n in names},
                "textures": "scikit-image sample photographs grass, gravel, brick (CC0)"}
        _write_json(root / "meta.json", meta)
    progress_file.unlink(missing_ok=True)
    return list(roots.values())
