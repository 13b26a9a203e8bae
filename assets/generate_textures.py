"""Generate the highway-scene textures under ``assets/textures/`` (deterministic).

Run from the repository root::

    .venv/bin/python assets/generate_textures.py

Every texture is drawn from NumPy noise with a fixed seed and OpenCV drawing calls, so the
same library versions write byte-identical PNGs. The images are small (at most 512 px a side)
and tile seamlessly: the noise is band-limited periodic noise made in the Fourier domain.

Textures (metres are the ground size one tile covers in the scene, see
:mod:`maup_mj.scene`):

* ``asphalt_road.png`` (256 x 512, width x height): one 12 m long slice of the carriageway;
  image rows run across the road (north at the top), columns along it. Lane geometry comes
  from :class:`maup_mj.traffic.HighwayLayout`, so markings match the lanes vehicles drive in.
* ``grass.png`` (256 x 256): 40 m x 40 m of mown grass.
* ``concrete.png`` (128 x 128): roofs and the base-station pad, 4 m x 4 m.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:  # allow running the script without installing the package
    sys.path.insert(0, str(REPO_ROOT))

from maup_mj.traffic import HighwayLayout  # noqa: E402

TEXTURE_DIR = Path(__file__).resolve().parent / "textures"
SEED = 20240611
ROAD_TILE_LENGTH_M = 12.0
"""Along-road length of one asphalt tile [m]: one 3 m dash plus a 9 m gap (US MUTCD
broken lane line pattern, 10 ft line / 30 ft gap)."""
ROAD_TILE_PX = (256, 512)
"""Asphalt tile size (along, across) [px]."""
GRASS_TILE_PX = 256
CONCRETE_TILE_PX = 128
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 9]


def periodic_noise(
    shape: tuple[int, int], rng: np.random.Generator, cutoff: float, power: float = 1.5
) -> np.ndarray:
    """Tileable noise in [0, 1] with a 1/f^power spectrum, band-limited above ``cutoff``.

    Args:
        shape: (rows, cols) [px].
        rng: Random generator (fixed seed for reproducible textures).
        cutoff: Highest kept spatial frequency, as a fraction of the Nyquist frequency.
        power: Spectral slope; larger values give smoother noise.
    """
    white = rng.standard_normal(shape)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.fftfreq(shape[1])[None, :]
    radius = np.sqrt(fx * fx + fy * fy) / 0.5
    gain = np.where(radius > 0, np.maximum(radius, 1e-3) ** -power, 0.0) * (radius <= cutoff)
    field = np.real(np.fft.ifft2(np.fft.fft2(white) * gain))
    field -= field.min()
    return field / max(field.max(), 1e-12)


def shade(base_rgb: tuple[int, int, int], noise: np.ndarray, spread: float) -> np.ndarray:
    """Colour image (rows, cols, 3) uint8 RGB: ``base_rgb`` modulated by +- ``spread``."""
    factor = 1.0 + spread * (2.0 * noise - 1.0)
    image = np.asarray(base_rgb, dtype=float)[None, None, :] * factor[..., None]
    return np.clip(image, 0, 255).astype(np.uint8)


def road_texture(layout: HighwayLayout, rng: np.random.Generator) -> np.ndarray:
    """Carriageway slice (rows across the road, north up; cols along the road), RGB uint8."""
    along_px, across_px = ROAD_TILE_PX
    width_m = layout.road_width_m
    px_per_m_across = across_px / width_m
    px_per_m_along = along_px / ROAD_TILE_LENGTH_M
    fine = periodic_noise((across_px, along_px), rng, cutoff=1.0, power=0.6)
    coarse = periodic_noise((across_px, along_px), rng, cutoff=0.15, power=1.5)
    image = shade((72, 72, 76), 0.6 * fine + 0.4 * coarse, 0.18)

    def row_of(offset_m: float) -> float:
        """Image row of a lateral offset from the road centre (+ = north, image top)."""
        return (width_m / 2.0 - offset_m) * px_per_m_across

    def band(
        offset_lo_m: float, offset_hi_m: float, rgb: tuple[int, int, int], cols: slice = slice(None)
    ) -> None:
        """Paint the rows between two lateral offsets (at least one pixel) with ``rgb``."""
        top = round(row_of(offset_hi_m))
        bottom = max(round(row_of(offset_lo_m)), top + 1)
        image[top:bottom, cols] = rgb

    half_median = layout.median_width_m / 2.0
    carriage_m = layout.lanes_per_direction * layout.lane_width_m
    # Shoulders are slightly lighter, worn asphalt; the median is a concrete strip.
    for sign in (+1.0, -1.0):
        inner = half_median + carriage_m
        outer = inner + layout.shoulder_width_m
        lo, hi = sorted((sign * inner, sign * outer))
        band(lo, hi, (96, 96, 98))
    concrete = shade((150, 148, 140), coarse, 0.12)
    top, bottom = round(row_of(half_median)), round(row_of(-half_median))
    image[top:bottom] = concrete[top:bottom]

    line = layout.marking_width_m / 2.0
    white, yellow = (235, 235, 230), (230, 190, 40)
    for sign in (+1.0, -1.0):
        # Yellow inner edge line next to the median, white outer edge line (US convention).
        inner_edge = sign * half_median
        outer_edge = sign * (half_median + carriage_m)
        band(*sorted((inner_edge + sign * 0.1, inner_edge + sign * (0.1 + 2 * line))), yellow)
        band(*sorted((outer_edge - sign * (0.1 + 2 * line), outer_edge - sign * 0.1)), white)
        dash_cols = slice(0, round(layout.dash_length_m * px_per_m_along))
        for k in range(1, layout.lanes_per_direction):
            divider = sign * (half_median + k * layout.lane_width_m)
            band(divider - line, divider + line, white, cols=dash_cols)

    grain = periodic_noise((across_px, along_px), rng, cutoff=1.0, power=0.0)
    return np.clip(image.astype(float) * (0.94 + 0.12 * grain[..., None]), 0, 255).astype(np.uint8)


def grass_texture(rng: np.random.Generator) -> np.ndarray:
    """Mown grass, RGB uint8 (GRASS_TILE_PX square)."""
    shape = (GRASS_TILE_PX, GRASS_TILE_PX)
    patches = periodic_noise(shape, rng, cutoff=0.08, power=1.5)
    blades = periodic_noise(shape, rng, cutoff=1.0, power=0.3)
    base = np.array([78, 122, 52], dtype=float)
    dry = np.array([128, 132, 70], dtype=float)
    mix = np.clip(1.2 * (patches - 0.5), 0.0, 0.6)[..., None]
    image = base * (1.0 - mix) + dry * mix
    image *= (0.8 + 0.4 * blades)[..., None]
    return np.clip(image, 0, 255).astype(np.uint8)


def concrete_texture(rng: np.random.Generator) -> np.ndarray:
    """Weathered concrete, RGB uint8 (CONCRETE_TILE_PX square)."""
    shape = (CONCRETE_TILE_PX, CONCRETE_TILE_PX)
    noise = 0.5 * periodic_noise(shape, rng, 0.2, 1.5) + 0.5 * periodic_noise(shape, rng, 1.0, 0.4)
    return shade((168, 165, 158), noise, 0.15)


def generate(out_dir: Path = TEXTURE_DIR, layout: HighwayLayout | None = None) -> list[Path]:
    """Write every texture PNG into ``out_dir``; returns the paths written."""
    layout = layout or HighwayLayout()
    rng = np.random.default_rng(SEED)
    out_dir.mkdir(parents=True, exist_ok=True)
    images = {
        "asphalt_road.png": road_texture(layout, rng),
        "grass.png": grass_texture(rng),
        "concrete.png": concrete_texture(rng),
    }
    written = []
    for name, rgb in images.items():
        path = out_dir / name
        if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), PNG_PARAMS):
            raise OSError(f"could not write texture {path}")
        written.append(path)
    return written


if __name__ == "__main__":
    for written_path in generate():
        print(written_path.relative_to(REPO_ROOT), written_path.stat().st_size, "bytes")
