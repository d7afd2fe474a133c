"""CIEDE2000 against the published test pairs (Sharma, Wu, Dalal 2005, table 1) and sRGB -> Lab."""

import numpy as np
import pytest

from pvfx_mcp.imaging.colour_difference import ciede2000, srgb_to_lab

PAIRS = [  # L1 a1 b1, L2 a2 b2, dE00
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
    ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
    ((50.0, -1.3802, -84.2814), (50.0, 0.0, -82.7485), 1.0000),
    ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ((50.0, 2.49, -0.001), (50.0, -2.49, 0.0009), 7.1792),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((50.0, 2.5, 0.0), (56.0, -27.0, -3.0), 31.9030),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
    ((22.7233, 20.0904, -46.6940), (23.0331, 14.9730, -42.5619), 2.0373),
    ((90.8027, -2.0831, 1.4410), (91.1528, -1.6435, 0.0447), 1.4441),
    ((2.0776, 0.0795, -1.1350), (0.9033, -0.0636, -0.5514), 0.9082),
]


def test_published_pairs():
    a = np.array([p[0] for p in PAIRS])
    b = np.array([p[1] for p in PAIRS])
    want = np.array([p[2] for p in PAIRS])
    np.testing.assert_allclose(ciede2000(a, b), want, atol=1e-4)
    np.testing.assert_allclose(ciede2000(b, a), want, atol=1e-4)  # symmetric


def test_srgb_to_lab():
    lab = srgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(lab[0], [100, 0, 0], atol=0.02)
    np.testing.assert_allclose(lab[1], [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(lab[2], [53.24, 80.09, 67.20], atol=0.05)
    assert srgb_to_lab(np.array([[255, 255, 255]], np.uint8))[0, 0] == pytest.approx(100, abs=0.02)
