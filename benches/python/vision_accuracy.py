"""The detector against the rendering's ground truth: `python3 benches/python/vision_accuracy.py`.

For random marker poses (0.35–0.8 m, tilts to 0.5 rad) in a 640×480, 60° camera, with and without
lens distortion: the position error per camera axis (lateral x, y; depth z), the rotation
error, the position NEES against the detector's covariance, detections lost; then the planar
ambiguity (a 5 cm marker 0.8 m away, tilted 0.15 rad): how often the lower reprojection error
picks the mirror pose, and the worst error when the prediction chooses. Render and detect
times: median and worst. Seeds 1000+: not those of tests/python/test_vision.py.
"""

import sys
import time

import numpy as np

try:
    import cv2
    from kvs import vision
except ImportError as e:  # pragma: no cover
    sys.exit(f"needs kvs and opencv-contrib-python-headless: {e}")


def angle(a, b):
    return np.degrees(np.arccos(np.clip((np.trace(a[:3, :3] @ b[:3, :3].T) - 1) / 2, -1, 1)))


def main(n=200):
    facing = cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0]
    marker = vision.Marker(size=0.08)
    for name, dist in [("no distortion", (0, 0, 0, 0, 0)), ("k1 -0.12, k2 0.03", (-0.12, 0.03, 0.0005, -0.0004, 0.0))]:
        cam = vision.Camera.from_fov(640, 480, 60.0, dist=dist)
        rng = np.random.default_rng(1000)
        err, rot, nees, lost, tr, td = [], [], [], 0, [], []
        for k in range(n):
            T = np.eye(4)
            T[:3, :3] = facing @ cv2.Rodrigues(rng.uniform(-0.5, 0.5, 3) * [1, 1, 0.3])[0]
            T[:3, 3] = [rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), rng.uniform(0.35, 0.8)]
            t0 = time.perf_counter()
            img = vision.render(cam, marker, T, seed=1000 + k)
            t1 = time.perf_counter()
            d = vision.detect(img, cam, marker, prediction=T)
            td.append(time.perf_counter() - t1)
            tr.append(t1 - t0)
            if not d:
                lost += 1
                continue
            e = d[0].T[:3, 3] - T[:3, 3]
            err.append(e)
            rot.append(angle(d[0].T, T))
            nees.append(e @ np.linalg.solve(d[0].position_cov, e))
        err = np.abs(np.array(err)) * 1e3
        print(f"{name}: {n} frames, {lost} lost")
        for ax, label in enumerate(["x (lateral)", "y (lateral)", "z (depth)"]):
            print(f"  {label}: RMS {np.sqrt(np.mean(err[:, ax] ** 2)):.2f} mm, p95 {np.percentile(err[:, ax], 95):.2f} mm, worst {err[:, ax].max():.2f} mm")
        print(f"  rotation: RMS {np.sqrt(np.mean(np.square(rot))):.2f}°, worst {max(rot):.2f}°")
        print(f"  position NEES (3 dof): mean {np.mean(nees):.2f}, p95 {np.percentile(nees, 95):.2f} (χ² 95 %: 7.81)")
        print(f"  render median {np.median(tr) * 1e3:.1f} ms (worst {max(tr) * 1e3:.1f}), detect median {np.median(td) * 1e3:.2f} ms (worst {max(td) * 1e3:.1f})")
    cam = vision.Camera.from_fov(640, 480, 60.0)
    small = vision.Marker(size=0.05)
    T = np.eye(4)
    T[:3, :3] = facing @ cv2.Rodrigues(np.array([0.15, 0.0, 0.0]))[0]
    T[:3, 3] = [0.0, 0.0, 0.8]
    flips, amb, worst = 0, 0, 0.0
    for k in range(n):
        img = vision.render(cam, small, T, seed=2000 + k, noise_std=4.0)
        raw = vision.detect(img, cam, small)
        if not raw:
            continue
        flips += angle(raw[0].T, T) > 5.0
        amb += raw[0].ambiguous
        worst = max(worst, angle(vision.detect(img, cam, small, prediction=T)[0].T, T))
    print(f"ambiguity (5 cm at 0.8 m, 0.15 rad): raw choice the mirror pose on {flips}/{n}, flagged ambiguous {amb}/{n}; with the prediction worst {worst:.1f}°")


if __name__ == "__main__":
    main()
