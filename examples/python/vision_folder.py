"""A folder of camera frames → the workpiece tag's pose and covariance in each, with kvs.vision.

Point it at your own frames (8-bit grey or colour images a calibrated camera took of an
AprilTag or ArUco marker)::

    python3 examples/python/vision_folder.py --folder my_frames --intrinsics 612 612 319.5 239.5 \\
        --distortion -0.1 0.02 0 0 0 --family apriltag_36h11 --id 0 --size 0.08

Without ``--folder`` it writes rendered frames of a tag swinging past the camera to
``<out>/frames`` first and reads those (they stand in for a user's camera). For each image it
prints the marker's position in the camera frame, its standard deviations from the detection's
covariance, the rotation, whether the planar ambiguity was resolved by the previous frame's
pose, and the detection time; frames without a detection are listed as lost.
``--backend rust`` uses kvs's Rust detector (the one the simulator and ``kvs-vision`` run;
AprilTag families) instead of OpenCV's.
"""

import argparse
import pathlib

import numpy as np

from kvs import vision


def write_rendered(folder: pathlib.Path, camera, marker, n: int):
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    face = cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0]
    for k in range(n):
        phase = 2 * np.pi * k / n
        T = np.eye(4)
        T[:3, :3] = face @ cv2.Rodrigues(np.array([0.3 * np.sin(phase), 0.2, 0.0]))[0]
        T[:3, 3] = [0.12 * np.sin(phase), 0.03, 0.55 + 0.1 * np.cos(phase)]
        img = vision.render(camera, marker, T, noise_std=2.0, seed=k)
        cv2.imwrite(str(folder / f"frame_{k:04d}.png"), img)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--folder", type=pathlib.Path, help="images to read (default: rendered ones)")
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out"))
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"))
    p.add_argument("--size-px", type=int, nargs=2, default=(640, 480), metavar=("W", "H"))
    p.add_argument("--hfov", type=float, default=60.0, help="horizontal field of view (deg) without --intrinsics")
    p.add_argument("--distortion", type=float, nargs=5, default=(0, 0, 0, 0, 0))
    p.add_argument("--family", default="apriltag_36h11")
    p.add_argument("--id", type=int, default=0)
    p.add_argument("--size", type=float, default=0.08, help="edge of the black square (m)")
    p.add_argument("--backend", choices=["opencv", "rust"], default="opencv")
    p.add_argument("--frames", type=int, default=20, help="rendered frames to write without --folder")
    a = p.parse_args()

    import cv2

    w, h = a.size_px
    if a.intrinsics:
        fx, fy, cx, cy = a.intrinsics
        camera = vision.Camera(fx, fy, cx, cy, w, h, tuple(a.distortion))
    else:
        camera = vision.Camera.from_fov(w, h, a.hfov, dist=tuple(a.distortion))
    marker = vision.Marker(family=a.family, id=a.id, size=a.size)
    folder = a.folder
    if folder is None:
        folder = a.out / "frames"
        write_rendered(folder, camera, marker, a.frames)
        print(f"wrote {a.frames} rendered frames to {folder}")
    detect = vision.detect_rust if a.backend == "rust" else vision.detect
    files = sorted(f for f in folder.iterdir() if f.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".pgm"))
    if not files:
        raise SystemExit(f"no images in {folder}")
    previous, lost = None, []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None or img.shape != (camera.height, camera.width):
            raise SystemExit(f"{f}: not a {camera.width}×{camera.height} image")
        found = detect(img, camera, marker, prediction=previous)
        if not found:
            lost.append(f.name)
            continue
        d = found[0]
        previous = d.T
        x, y, z = d.T[:3, 3] * 1e3
        sx, sy, sz = np.sqrt(np.diag(d.position_cov)) * 1e3
        rvec = cv2.Rodrigues(d.T[:3, :3])[0].ravel()
        print(
            f"{f.name}: position [{x:7.1f} {y:7.1f} {z:7.1f}] mm ± [{sx:.2f} {sy:.2f} {sz:.2f}] mm, "
            f"rotation vector [{rvec[0]:+.3f} {rvec[1]:+.3f} {rvec[2]:+.3f}] rad, "
            f"reprojection {d.reprojection_error:.2f} px{' (ambiguous)' if d.ambiguous else ''}, "
            f"{d.processing_time * 1e3:.1f} ms"
        )
    print(f"{len(files) - len(lost)}/{len(files)} frames with the marker; lost: {', '.join(lost) or 'none'}")


if __name__ == "__main__":
    main()
