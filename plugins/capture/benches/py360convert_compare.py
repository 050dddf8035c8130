"""ERP 1920x960 -> four 512x512 90-degree views (bilinear), timed with py360convert 1.0.4
(`e2p`, its sampler cached after the first call) and with precomputed maps + OpenCV
`cv2.remap` (CV_16SC2 fixed-point maps), to run side by side with
`cargo bench -p panofleet-capture --bench render` (issue 5; docs/capture.md).

Run it from a throwaway venv outside the repository:
    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install py360convert==1.0.4 opencv-python-headless numpy
    /tmp/venv/bin/python plugins/capture/benches/py360convert_compare.py [ERP.png] [--threads N]
"""

import sys
import time

import cv2
import numpy as np
import py360convert
from py360convert import utils


def median_min(fn, reps):
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append((time.perf_counter() - t0) * 1e3)
    t.sort()
    return t[len(t) // 2], t[0]


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    threads = 2
    if "--threads" in sys.argv:
        threads = int(sys.argv[sys.argv.index("--threads") + 1])
    cv2.setNumThreads(threads)
    if args:
        erp = cv2.cvtColor(cv2.imread(args[0], cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    else:
        erp = np.random.default_rng(0).integers(0, 256, (960, 1920, 3), dtype=np.uint8)
    h, w = erp.shape[:2]
    yaws = [0, 90, 180, -90]

    def py360():
        return [py360convert.e2p(erp, 90, u, 0, (512, 512), mode="bilinear") for u in yaws]

    # The same coordinates py360convert computes, turned into OpenCV fixed-point maps once.
    maps = []
    for u in yaws:
        xyz = utils.xyzpers(np.deg2rad(90), np.deg2rad(90), -np.deg2rad(u), 0.0, (512, 512), 0.0)
        uu, vv = utils.xyz2uv(xyz)
        cx, cy = utils.uv2coor(uu, vv, h, w)
        m1, m2 = cv2.convertMaps(cx.astype(np.float32), cy.astype(np.float32), cv2.CV_16SC2)
        maps.append((m1, m2))

    def remap():
        return [cv2.remap(erp, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP) for m1, m2 in maps]

    reps = 30
    a = median_min(py360, reps)
    b = median_min(remap, reps * 4)
    print(f"py360convert {py360convert.__version__} e2p x4 (cv2 threads {threads}): {a[0]:7.3f} / {a[1]:7.3f} ms per ERP")
    print(f"precomputed maps + cv2.remap x4 (OpenCV {cv2.__version__}, {threads} threads): {b[0]:7.3f} / {b[1]:7.3f} ms per ERP")


if __name__ == "__main__":
    main()
