import numpy as np
import pytest


def photo_like(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Noise with a 1/f spectrum over smooth gradients: compresses like a
    photograph (much worse than flat test patterns), so byte budgets are real."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    f = np.sqrt(fx**2 + fy**2)
    f[0, 0] = 1.0
    chans = []
    for _ in range(3):
        spec = (rng.normal(size=(h, w)) + 1j * rng.normal(size=(h, w))) / f
        n = np.real(np.fft.ifft2(spec))
        chans.append((n - n.mean()) / n.std())
    noise = np.stack(chans, axis=-1)
    yy, xx = np.mgrid[0:h, 0:w]
    grad = np.stack([xx / w, yy / h, 1 - xx / w], axis=-1)
    img = 255 * (0.55 * grad + 0.2 + 0.12 * noise) + rng.normal(0, 6, size=(h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="session")
def photo():
    return photo_like(1100, 1800)
