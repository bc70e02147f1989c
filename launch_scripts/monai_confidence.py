#!/usr/bin/env python3
"""Times MONAI's UltrasoundConfidenceMapTransform (scipy spsolve, exact) on .npy images, one thread.

Usage: monai_confidence.py ALPHA BETA GAMMA REPS IN1.npy [IN2.npy ...]
Writes IN*.monai.npy (float64 maps) and prints one tab-separated line per image on stdout:
INPUT  MS_MIN  MS_MEDIAN  MONAI_VERSION.
Called by `sononav bench confidence`; not meant to be run by hand.
"""
import os
import statistics
import sys
import time

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import numpy as np  # noqa: E402
import monai  # noqa: E402
from monai.transforms import UltrasoundConfidenceMapTransform  # noqa: E402


def main() -> None:
    alpha, beta, gamma = (float(x) for x in sys.argv[1:4])
    reps = int(sys.argv[4])
    transform = UltrasoundConfidenceMapTransform(alpha=alpha, beta=beta, gamma=gamma, mode="B", sink_mode="all")
    for path in sys.argv[5:]:
        img = np.load(path).astype(np.float64)[None]
        out = transform(img)  # warm-up, and the map we compare
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            transform(img)
            times.append((time.perf_counter() - t0) * 1e3)
        np.save(path.replace(".npy", ".monai.npy"), np.ascontiguousarray(np.asarray(out, dtype=np.float64).reshape(img.shape[-2:])))
        print(f"{path}\t{min(times)}\t{statistics.median(times)}\t{monai.__version__}", flush=True)


if __name__ == "__main__":
    main()
