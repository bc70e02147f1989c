#!/usr/bin/env python3
"""SSIM by scikit-image, the independent reference for sim_probe::ssim (DESIGN.md §3).

usage: ssim_reference.py W H A.raw B.raw [C.raw D.raw ...]
Each .raw is W*H unsigned bytes, row-major. Prints one SSIM per pair, full precision.
Settings: Gaussian window (sigma 1.5, truncate 3.5 -> 11x11), K1 0.01, K2 0.03, data range 255,
population covariance: Wang et al. 2004 as skimage documents it.
"""
import sys

import numpy as np
from skimage.metrics import structural_similarity

w, h = int(sys.argv[1]), int(sys.argv[2])
files = sys.argv[3:]
if len(files) % 2:
    sys.exit("files come in pairs")
for a, b in zip(files[::2], files[1::2]):
    x = np.fromfile(a, dtype=np.uint8).reshape(h, w)
    y = np.fromfile(b, dtype=np.uint8).reshape(h, w)
    s = structural_similarity(x, y, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                              data_range=255, K1=0.01, K2=0.03)
    print(repr(float(s)))
