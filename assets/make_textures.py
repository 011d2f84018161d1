"""Regenerate the PNG textures in ``assets/textures`` (``python -m dije_gym.assets.make_textures``).

Dense optical flow needs texture: a flat colour gives no flow inside a limb. Each texture is
band-limited noise (a sum of blurred random fields, blobs of 2-16 texels) mapped between two
colours, so that at the head camera's distances a blob spans a few pixels: fine enough to
localise flow, coarse enough not to alias. Fixed seeds keep the files reproducible.
"""

from __future__ import annotations

from importlib import resources

import cv2
import numpy as np

SIZE = 128

# name: (dark RGB colour, light RGB colour, contrast, blob scale). Colours in 0..255; the
# person's textures get larger blobs: it is seen from 1.5-3 m, the robot from 0.2-0.8 m.
TEXTURES = {
    "robot_shell": ((95, 105, 120), (225, 228, 232), 1.0, 1.0),
    "robot_joint": ((40, 42, 48), (120, 125, 135), 1.0, 1.0),
    "skin": ((130, 85, 60), (240, 200, 170), 1.0, 2.0),
    "shirt": ((20, 45, 120), (140, 185, 240), 1.2, 2.5),
    "trousers": ((25, 25, 30), (130, 125, 110), 1.2, 2.5),
    "floor": ((105, 80, 55), (200, 170, 130), 1.0, 1.0),
    "wall": ((140, 140, 130), (245, 243, 233), 1.0, 1.0),
    "chair": ((90, 20, 20), (190, 70, 60), 1.0, 2.0),
}


def _periodic_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur with wrap-around borders (in the Fourier domain), so the texture tiles."""
    freq = np.fft.fftfreq(image.shape[0])
    gain = np.exp(-2 * (np.pi * sigma) ** 2 * (freq[:, None] ** 2 + freq[None, :] ** 2))
    return np.fft.ifft2(np.fft.fft2(image) * gain).real.astype(np.float32)


def band_limited_noise(rng: np.random.Generator, size: int, scale: float = 1.0) -> np.ndarray:
    """Noise in [0, 1] with energy at blob sizes of 2-16 texels times ``scale``, tileable."""
    field = np.zeros((size, size), np.float32)
    for sigma, weight in ((1.0, 0.35), (2.5, 0.35), (6.0, 0.3)):
        layer = _periodic_blur(rng.standard_normal((size, size)), sigma * scale)
        field += weight * layer / (layer.std() + 1e-6)
    field = (field - field.mean()) / (field.std() + 1e-6)
    return np.clip(0.5 + 0.25 * field, 0.0, 1.0)


def make(name: str, seed: int) -> np.ndarray:
    dark, light, contrast, scale = TEXTURES[name]
    noise = band_limited_noise(np.random.default_rng(seed), SIZE, scale)
    t = (0.5 + contrast * (noise - 0.5))[..., None]
    rgb = (1 - t) * np.asarray(dark, np.float32) + t * np.asarray(light, np.float32)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def main() -> None:
    folder = resources.files("dije_gym.assets") / "textures"
    for seed, name in enumerate(TEXTURES):
        path = folder / f"{name}.png"
        cv2.imwrite(str(path), cv2.cvtColor(make(name, seed), cv2.COLOR_RGB2BGR))
        print(path)


if __name__ == "__main__":
    main()
