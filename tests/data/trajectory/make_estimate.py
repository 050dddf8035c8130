# Made study-loop-estimated.tum from study-loop-true.tum (run here, in a venv with numpy and
# scipy; not part of the test run): the true loop seen through a similarity (scale 0.6, a
# rotation, a shift), with a random-walk drift of 4 mm a step in position and 1.5 mrad in yaw,
# 2 mrad of orientation noise, ±3 ms of time jitter and every seventh pose dropped.
import numpy as np, sys
from scipy.spatial.transform import Rotation as R
gt = np.loadtxt('study-loop-true.tum')
rng = np.random.default_rng(42)
n = len(gt)
scale = 0.6
rot = R.from_euler('zyx', [0.9, -0.15, 0.25])
shift = np.array([3.0, -1.0, 0.4])
drift = np.cumsum(rng.normal(0, 0.004, (n, 3)), axis=0)   # ~4 mm a step random walk
yaw_drift = np.cumsum(rng.normal(0, 0.0015, n))            # rad
out = []
for k, row in enumerate(gt):
    if k % 7 == 3:
        continue
    t = row[0] + rng.uniform(-0.003, 0.003)
    p = row[1:4] + drift[k]
    q = R.from_quat(row[4:8])
    q = R.from_rotvec([0, 0, yaw_drift[k]]) * q * R.from_rotvec(rng.normal(0, 0.002, 3))
    p2 = scale * rot.apply(p) + shift
    q2 = rot * q
    qq = q2.as_quat()
    out.append([t, *p2, *qq])
np.savetxt('study-loop-estimated.tum', np.array(out), fmt='%.9f')
