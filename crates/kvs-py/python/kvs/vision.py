"""Camera frames of a fiducial and the detector that turns them into measurements.

The chain users of visual servoing build — a marker detector, a planar pose solver, the servo —
with the errors real frames have: depth far less certain than the image position, the two-fold
pose ambiguity of a planar marker, frames lost to motion blur. OpenCV does the imaging and the
detection (``opencv-contrib-python-headless``: its ArUco module reads AprilTag families, and
``solvePnPGeneric`` with ``SOLVEPNP_IPPE_SQUARE`` returns both poses a square admits with their
reprojection errors); this module adds the rendering of a marker from the camera model, the
measurement covariance from the reprojection Jacobian, and the choice between the two poses.

- :func:`render`: the marker at a pose, seen by a :class:`Camera` — the plane's exact projection
  (a homography), lens distortion, motion blur over the exposure, lighting gain, sensor noise;
  deterministic per seed.
- :func:`detect`: the marker's pose in the camera frame from an 8-bit grey frame, both
  solutions of the ambiguity, and each one's covariance.
- :meth:`Detection.observation`: a :class:`kvs.Observation` carrying the covariance, for
  :meth:`kvs.Controller.update` or :meth:`kvs.Vsdc.step`.
"""

from __future__ import annotations

import dataclasses
from typing import List, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "Camera",
    "Marker",
    "Detection",
    "FrameSource",
    "TARGET_MARKER",
    "default_camera",
    "detect",
    "detect_rust",
    "render",
    "render_rust",
    "suite_run",
]


def _cv2():
    try:
        import cv2
    except ImportError as e:  # pragma: no cover - the extra is documented
        raise ImportError(
            "kvs.vision needs OpenCV: pip install opencv-contrib-python-headless"
        ) from e
    return cv2


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera with Brown–Conrady distortion (OpenCV's ``k1, k2, p1, p2, k3``).

    ``fx, fy, cx, cy`` in pixels; ``width, height`` of the frame in pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: Tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @staticmethod
    def from_fov(width: int, height: int, hfov_deg: float, dist=(0.0, 0.0, 0.0, 0.0, 0.0)) -> "Camera":
        """Square pixels, the principal point at the centre, ``hfov_deg`` across the width."""
        if not (width > 0 and height > 0 and 0.0 < hfov_deg < 180.0):
            raise ValueError("from_fov: width, height > 0 and 0 < hfov_deg < 180")
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2.0)
        return Camera(f, f, (width - 1) / 2.0, (height - 1) / 2.0, int(width), int(height), tuple(dist))

    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """The distortion coefficients as OpenCV takes them."""
        return np.asarray(self.dist, dtype=float)


_FAMILIES = {
    "apriltag_36h11": "DICT_APRILTAG_36h11",
    "apriltag_25h9": "DICT_APRILTAG_25h9",
    "aruco_4x4_50": "DICT_4X4_50",
    "aruco_6x6_250": "DICT_6X6_250",
}


@dataclasses.dataclass(frozen=True)
class Marker:
    """A square fiducial: its family (``apriltag_36h11``, ``apriltag_25h9``, ``aruco_4x4_50``,
    ``aruco_6x6_250``), id, and the edge of its black square (m). The marker frame: origin at the
    centre, x right and y up on the printed face, z out of it (towards the camera that reads it)."""

    family: str = "apriltag_36h11"
    id: int = 0
    size: float = 0.08

    def dictionary(self):
        cv2 = _cv2()
        if self.family not in _FAMILIES:
            raise ValueError(f"family: one of {sorted(_FAMILIES)}, got {self.family!r}")
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, _FAMILIES[self.family]))

    def corners(self) -> np.ndarray:
        """The black square's corners in the marker frame (4×3, m), in OpenCV's order (top left,
        top right, bottom right, bottom left as printed)."""
        h = self.size / 2.0
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


#: Quarter turns (numpy's ``rot90``) that take OpenCV's image of an AprilTag family to the
#: AprilTag library's (the reference the published tag images follow), per family: OpenCV 4's
#: ``DICT_APRILTAG_*`` patterns are a half turn off it (opencv/opencv-python#1195, fixed for
#: OpenCV 5 by opencv/opencv#28823), so OpenCV's corner order is too.
_TURNS: dict = {}


def _opencv_turns(marker: Marker) -> int:
    """The quarter turns from OpenCV's image of ``marker``'s family to the reference (0 for
    the ArUco families, whose reference OpenCV is)."""
    if not marker.family.startswith("apriltag"):
        return 0
    if marker.family not in _TURNS:
        from . import _kvs

        cv2 = _cv2()
        ref, _ = _kvs.tag_cells(marker.family.replace("apriltag_", "tag"), 0)
        ref = np.asarray(ref)[1:-1, 1:-1]  # without the quiet zone
        cv = cv2.aruco.generateImageMarker(marker.dictionary(), 0, ref.shape[0])
        turns = [k for k in range(4) if np.array_equal(np.rot90(cv, k), ref)]
        if turns not in ([0], [2]):
            raise RuntimeError(
                f"{marker.family}: this OpenCV's marker image matches the AprilTag reference "
                f"by {turns} quarter turns; kvs.vision handles 0 or 2"
            )
        _TURNS[marker.family] = turns[0]
    return _TURNS[marker.family]


def _texture(marker: Marker, px: int) -> Tuple[np.ndarray, float]:
    """The printed marker with a white quiet zone of one cell: the image and its edge in metres
    per pixel of the texture. AprilTags as the AprilTag library prints them."""
    cv2 = _cv2()
    d = marker.dictionary()
    cells = d.markerSize + 2  # the code and the black border
    img = np.rot90(cv2.aruco.generateImageMarker(d, marker.id, px), _opencv_turns(marker))
    quiet = px // cells
    tex = cv2.copyMakeBorder(np.ascontiguousarray(img), quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT, value=255)
    return tex, marker.size / px


def _check_pose(T, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: expected a finite 4×4 transform, got shape {T.shape}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{name}: the rotation block is not a rotation")
    return T


def _exp(w: np.ndarray) -> np.ndarray:
    cv2 = _cv2()
    return cv2.Rodrigues(np.asarray(w, dtype=float).reshape(3, 1))[0]


def render(
    camera: Camera,
    marker: Marker,
    T_cam_marker,
    *,
    twist: Optional[Sequence[float]] = None,
    exposure: float = 0.0,
    gain: float = 1.0,
    noise_std: float = 2.0,
    background: int = 150,
    seed: Optional[int] = None,
    texture_px: int = 400,
    supersample: int = 3,
) -> np.ndarray:
    """An 8-bit grey frame of ``marker`` at ``T_cam_marker`` (4×4, the marker in the camera frame).

    - The plane's projection is exact: a homography of the printed texture (400 px across the
      marker by default) onto a frame ``supersample``× finer, box-filtered down (each pixel
      integrates its area), then the lens's distortion applied by remapping every frame pixel
      through the undistortion of its coordinates.
    - ``twist`` (``v`` m/s, ``ω`` rad/s of the marker in the camera frame, 6 values) and
      ``exposure`` (s): motion blur, the mean of renders along the motion over the exposure
      (centred on the capture time; one per pixel of image motion, at most 15).
    - ``gain`` scales the brightness (lighting), ``noise_std`` is the sensor's Gaussian noise (grey
      levels), drawn from ``seed``; the background is uniform grey.
    """
    cv2 = _cv2()
    T = _check_pose(T_cam_marker, "T_cam_marker")
    if not (np.isfinite(exposure) and exposure >= 0.0 and gain > 0.0 and noise_std >= 0.0):
        raise ValueError("render: exposure >= 0, gain > 0, noise_std >= 0")
    tex, m_per_px = _texture(marker, texture_px)
    n = tex.shape[0]
    # Texture pixel (u, v) → marker plane (x, y): the black square's corners at ±size/2.
    half = (n - 1) / 2.0
    S = np.array([[m_per_px, 0.0, -half * m_per_px], [0.0, -m_per_px, half * m_per_px], [0.0, 0.0, 1.0]])
    w, h = camera.width, camera.height
    # Supersampled `ss`× and box-filtered down: each pixel integrates its area, as a sensor
    # does (a bilinear lookup of the texture alone would alias the edges by up to half a pixel).
    ss = int(supersample)
    if ss < 1:
        raise ValueError("supersample: >= 1")
    # Pixel centres at integers in both images: u_fine = ss·u + (ss − 1)/2.
    Kss = np.diag([ss, ss, 1.0]) @ camera.K
    Kss[0, 2] += (ss - 1) / 2.0
    Kss[1, 2] += (ss - 1) / 2.0
    tw = np.zeros(6) if twist is None else np.asarray(twist, dtype=float).reshape(6)
    # Sub-frames along the motion: about one per pixel the corners move over the exposure.
    speed = np.linalg.norm(tw[:3]) + np.linalg.norm(tw[3:]) * marker.size
    depth = max(T[2, 3], 1e-3)
    blur_px = camera.fx * speed * exposure / depth
    k = int(np.clip(np.ceil(blur_px), 1, 15)) if exposure > 0 else 1
    acc = np.zeros((h, w), dtype=np.float64)
    for i in range(k):
        dt = (i + 0.5) / k * exposure - 0.5 * exposure if k > 1 else 0.0
        Ti = T.copy()
        Ti[:3, :3] = _exp(tw[3:] * dt) @ T[:3, :3]
        Ti[:3, 3] = T[:3, 3] + tw[:3] * dt
        Hm = Kss @ np.column_stack([Ti[:3, 0], Ti[:3, 1], Ti[:3, 3]]) @ S
        warped = cv2.warpPerspective(
            tex.astype(np.float32),
            Hm,
            (w * ss, h * ss),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-1.0,
        )
        mask = warped < 0
        warped[mask] = background
        if ss > 1:
            warped = cv2.resize(warped, (w, h), interpolation=cv2.INTER_AREA)
        acc += warped
    img = acc / k
    if np.any(camera.D != 0.0):
        # Each distorted pixel shows what the ideal pinhole sees at its undistorted coordinates.
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(
            pts,
            camera.K,
            camera.D,
            R=None,
            P=camera.K,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6),
        ).reshape(h, w, 2)
        img = cv2.remap(img.astype(np.float32), und[..., 0], und[..., 1], cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=float(background))
    rng = np.random.default_rng(seed)
    img = img * gain + rng.normal(0.0, noise_std, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@dataclasses.dataclass
class Detection:
    """One marker found in a frame.

    - ``corners``: the black square's corners in the frame (4×2 px, refined to sub-pixel).
    - ``T``: the chosen pose of the marker in the camera frame (4×4); ``T_alt``: the other
      solution of the planar ambiguity (``None`` if the solver gave one);
      ``reprojection_error`` and ``reprojection_error_alt``: RMS (px).
    - ``position_cov`` (3×3, m²) and ``rotation_cov`` (3×3, rad², a rotation-vector error
      ``R = exp(δ) R̂`` in the camera frame): the chosen pose's covariance, ``σ² (JᵀJ)⁻¹`` from the
      reprojection Jacobian ``J`` of the four corners with ``σ = pixel_std``.
    - ``ambiguous``: the other solution explains the corners too (its RMS error within twice
      ``pixel_std``, or within ``ambiguity_ratio`` of the better one's), so the image alone
      cannot tell them apart; the choice was the prediction's (when one was given) or the
      lower error's.
    - ``processing_time``: seconds spent detecting this frame (all markers).
    """

    id: int
    corners: np.ndarray
    T: np.ndarray
    T_alt: Optional[np.ndarray]
    reprojection_error: float
    reprojection_error_alt: float
    position_cov: np.ndarray
    rotation_cov: np.ndarray
    ambiguous: bool
    processing_time: float

    def observation(self, seq: int, capture_time: float, source: Optional[int] = None):
        """The detection as a :class:`kvs.Observation` (camera frame, with its covariance)."""
        from . import Observation

        return Observation(
            seq,
            capture_time,
            self.T[:3, 3],
            rotation=self.T[:3, :3],
            source=source,
            position_cov=self.position_cov,
        )


def _pose(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _exp(np.asarray(rvec).reshape(3))
    T[:3, 3] = np.asarray(tvec).reshape(3)
    return T


def _covariance(camera: Camera, obj: np.ndarray, rvec, tvec, pixel_std: float):
    """Pose covariance from the corners' reprojection Jacobian: rotation (camera-frame
    rotation vector) and position (3×3 each)."""
    cv2 = _cv2()
    _, jac = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.D)
    J = jac[:, :6]  # ∂(u, v)/∂(rvec, tvec)
    info = J.T @ J
    cov = pixel_std**2 * np.linalg.inv(info + 1e-12 * np.eye(6))
    # rvec perturbation → left rotation error: δ = J_l(r) δr (the rotation vector's left
    # Jacobian), so Σ_δ = J_l Σ_r J_lᵀ.
    r = np.asarray(rvec, dtype=float).reshape(3)
    th = np.linalg.norm(r)
    if th > 1e-9:
        a = r / th
        ax = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        Jl = (np.sin(th) / th) * np.eye(3) + (1 - np.sin(th) / th) * np.outer(a, a) + ((1 - np.cos(th)) / th) * ax
    else:
        Jl = np.eye(3)
    rot = Jl @ cov[:3, :3] @ Jl.T
    pos = cov[3:, 3:]
    return 0.5 * (pos + pos.T), 0.5 * (rot + rot.T)


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def detect(
    image,
    camera: Camera,
    marker: Marker,
    *,
    prediction=None,
    pixel_std: float = 0.3,
    ambiguity_ratio: float = 1.5,
) -> List[Detection]:
    """The poses of ``marker`` (its family and id; its size) in an 8-bit grey ``image``
    (H×W ``uint8``, the camera's size).

    ``prediction`` (4×4, optional): where the estimator expects the marker now (e.g. its
    estimate moved into the camera frame); of the two planar solutions the one whose rotation is
    nearer it is chosen, so a flip of the raw detection does not reach the estimate. Without
    it, the lower reprojection error. ``pixel_std``: the corners' noise (px) the covariance is
    scaled by (0.3 px: sub-pixel refined corners of a sharp frame).
    """
    cv2 = _cv2()
    import time

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 2:
        raise ValueError(f"image: expected an H×W uint8 grey frame, got {img.dtype} of shape {img.shape}")
    if img.shape != (camera.height, camera.width):
        raise ValueError(f"image: shape {img.shape} is not the camera's ({camera.height}, {camera.width})")
    if not (pixel_std > 0 and ambiguity_ratio >= 1.0):
        raise ValueError("detect: pixel_std > 0 and ambiguity_ratio >= 1")
    pred = None if prediction is None else _check_pose(prediction, "prediction")
    t0 = time.perf_counter()
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(marker.dictionary(), params)
    corners, ids, _ = det.detectMarkers(img)
    out: List[Detection] = []
    if ids is None:
        return out
    obj = marker.corners()
    for c, i in zip(corners, ids.ravel()):
        if int(i) != marker.id:
            continue
        # In the reference tag's corner order (OpenCV 4 reads AprilTags a half turn off it).
        c = np.roll(c.reshape(4, 2).astype(np.float64), -(_opencv_turns(marker) // 2) * 2, axis=0)
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            obj, c, camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if n < 1:
            continue
        errs = np.asarray(errs, dtype=float).ravel()
        sols = [(_pose(rvecs[k], tvecs[k]), errs[k], rvecs[k], tvecs[k]) for k in range(n)]
        sols.sort(key=lambda s: s[1])
        # Ambiguous: the other solution explains the corners too — within twice their noise,
        # or within `ambiguity_ratio` of the better one's error.
        ambiguous = len(sols) > 1 and (
            sols[1][1] <= 2.0 * pixel_std or sols[1][1] <= ambiguity_ratio * sols[0][1]
        )
        if pred is not None and len(sols) > 1:
            sols.sort(key=lambda s: _angle(s[0][:3, :3], pred[:3, :3]))
        T, err, rv, tv = sols[0]
        pos_cov, rot_cov = _covariance(camera, obj, rv, tv, pixel_std)
        alt = sols[1] if len(sols) > 1 else None
        out.append(
            Detection(
                id=int(i),
                corners=c,
                T=T,
                T_alt=None if alt is None else alt[0],
                reprojection_error=float(err),
                reprojection_error_alt=float("nan") if alt is None else float(alt[1]),
                position_cov=pos_cov,
                rotation_cov=rot_cov,
                ambiguous=bool(ambiguous),
                processing_time=0.0,
            )
        )
    dt = time.perf_counter() - t0
    for d in out:
        d.processing_time = dt
    return out


def _rust_args(camera: Camera, marker: Marker):
    return (
        [camera.fx, camera.fy, camera.cx, camera.cy],
        tuple(float(d) for d in camera.dist),
        marker.family,
        int(marker.id),
        float(marker.size),
    )


def render_rust(
    camera: Camera,
    marker: Marker,
    T_cam_marker,
    *,
    twist: Optional[Sequence[float]] = None,
    exposure: float = 0.0,
    gain: float = 1.0,
    noise_std: float = 2.0,
    background: int = 150,
    seed: int = 0,
    supersample: int = 3,
) -> np.ndarray:
    """:func:`render`'s frame from kvs's Rust renderer (``kvs_vision::Renderer``, what the
    simulator's ``--vision rendered`` camera draws): the same model — exact homography,
    supersampled (stratified, jittered), distortion, motion blur, gain, noise — about 15× faster,
    without OpenCV. AprilTag families only (``apriltag_36h11``, ``apriltag_25h9``,
    ``apriltag_16h5``); the printed code is the AprilTag library's own."""
    from . import _kvs

    T = _check_pose(T_cam_marker, "T_cam_marker")
    K, D, fam, mid, size = _rust_args(camera, marker)
    tw = [0.0] * 6 if twist is None else [float(x) for x in np.asarray(twist, dtype=float).reshape(6)]
    return _kvs.render_tag(
        K, (camera.width, camera.height), D, fam, mid, size, T, tw,
        float(exposure), float(gain), float(noise_std), int(background), int(supersample), int(seed),
    )


def detect_rust(image, camera: Camera, marker: Marker, *, prediction=None, pixel_std: float = 0.3) -> List[Detection]:
    """:func:`detect` by kvs's Rust detector (``kvs_vision::Detector``: the AprilRobotics
    library's quads, edge-refined corners, both planar poses refined through the lens, the
    covariance from the edge fits): what ``kvs-sim --vision rendered`` and the ``kvs-vision``
    process run. AprilTag families only."""
    from . import _kvs

    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 2:
        raise ValueError(f"image: expected an H×W uint8 grey frame, got {img.dtype} of shape {img.shape}")
    if img.shape != (camera.height, camera.width):
        raise ValueError(f"image: shape {img.shape} is not the camera's ({camera.height}, {camera.width})")
    pred = None if prediction is None else _check_pose(prediction, "prediction")
    K, D, fam, mid, size = _rust_args(camera, marker)
    out = []
    for d in _kvs.detect_tag(np.ascontiguousarray(img), K, D, fam, mid, size, pred, float(pixel_std)):
        out.append(
            Detection(
                id=d["id"],
                corners=np.asarray(d["corners"], dtype=float),
                T=np.asarray(d["T"], dtype=float),
                T_alt=None if d["T_alt"] is None else np.asarray(d["T_alt"], dtype=float),
                reprojection_error=d["reprojection_error"],
                reprojection_error_alt=d["reprojection_error_alt"],
                position_cov=np.asarray(d["position_cov"], dtype=float),
                rotation_cov=np.asarray(d["rotation_cov"], dtype=float),
                ambiguous=d["ambiguous"],
                processing_time=d["processing_time"],
            )
        )
    return out


#: The marker on the suite's workpiece: at the grasp frame's origin, its printed face towards
#: the approaching camera (the grasp frame's −z), so ``T_target_marker`` is a half turn about x.
TARGET_MARKER = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class FrameSource:
    """The frames a camera would take of the workpiece's marker, from the true pose of the
    workpiece at each capture: the marker at the grasp frame (:data:`TARGET_MARKER`), motion
    blur over ``exposure`` from the relative motion since the previous capture, ``noise_std``
    grey levels of sensor noise, deterministic per ``seed``."""

    def __init__(self, camera: Camera, marker: Marker, *, exposure: float = 0.004, noise_std: float = 2.0, seed: int = 0):
        self.camera, self.marker = camera, marker
        self.exposure, self.noise_std, self.seed = float(exposure), float(noise_std), int(seed)
        self._last = None
        self._n = 0

    def frame(self, capture_time: float, T_cam_target) -> np.ndarray:
        """The frame captured at ``capture_time`` with the workpiece at ``T_cam_target`` (4×4)."""
        T_ct = _check_pose(T_cam_target, "T_cam_target")
        twist = None
        if self._last is not None and capture_time > self._last[0]:
            dt = capture_time - self._last[0]
            v = (T_ct[:3, 3] - self._last[1][:3, 3]) / dt
            w = _cv2().Rodrigues(T_ct[:3, :3] @ self._last[1][:3, :3].T)[0].ravel() / dt
            twist = np.concatenate([v, w])
        self._last = (capture_time, T_ct)
        self._n += 1
        return render(
            self.camera,
            self.marker,
            T_ct @ TARGET_MARKER,
            twist=twist,
            exposure=self.exposure,
            noise_std=self.noise_std,
            seed=self.seed * 100_003 + self._n,
        )


def default_camera() -> Camera:
    """640×480 whose height spans 90°: the simulated camera's 35° half-angle cone with 10° to
    spare, so a marker whose centre the simulator calls in view is whole in the frame (106°
    across; an 8 cm tag is 38 px across at 0.5 m)."""
    return Camera.from_fov(640, 480, 2.0 * np.degrees(np.arctan(320.0 / 240.0)))


def suite_run(
    case: str = "nominal",
    law: str = "tailored",
    seed: int = 1,
    *,
    marker: Optional[Marker] = None,
    camera: Optional[Camera] = None,
    exposure: float = 0.004,
    noise_std: float = 2.0,
    pixel_std: float = 0.3,
    duration: Optional[float] = None,
):
    """One run of the robustness suite's ``case`` with the detector in the loop, judged by the
    suite's criteria (:meth:`kvs.sim.Env.suite_record`).

    The simulator's camera gives the true pose of the workpiece at each capture (its own noise
    turned off); the frame of ``marker`` (at the grasp frame, :data:`TARGET_MARKER`) is rendered
    from it with motion blur over ``exposure`` (the relative velocity from the previous
    capture) and detected; the detection — pose, covariance — replaces the measurement the
    controller gets, and a frame without a detection is a lost frame. Of the planar ambiguity's
    two poses the one nearer the previous detection is taken. ``camera``: 640×480 whose height
    spans 90° by default (:func:`default_camera`). The estimator adds its ``camera_pose_std``
    to each detection's covariance (the arm's share of the error). Returns the suite record,
    with ``frames``, ``detected`` and ``ambiguous`` counts added.
    """
    from .env import Env, KvsPolicy

    marker = marker or Marker(size=0.08)
    camera = camera or default_camera()
    env = Env(
        case=case,
        action="torque",
        duration=duration,
        options={"camera": {"position_noise": 0.0, "orientation_noise": 0.0}},
    )
    policy = KvsPolicy(env, law)
    obs, _ = env.reset(seed=seed)
    frames_of = FrameSource(camera, marker, exposure=exposure, noise_std=noise_std, seed=seed)
    chosen = None  # the previous detection's T_cam_marker
    frames = detected = ambiguous = 0
    done = False
    while not done:
        if obs["vision_new"]:
            frames += 1
            T_ct = np.eye(4)
            T_ct[:3, :3] = obs["vision_rotation"]
            T_ct[:3, 3] = obs["vision_position"]
            img = frames_of.frame(float(obs["vision_capture_time"][0]), T_ct)
            dets = detect(img, camera, marker, prediction=chosen, pixel_std=pixel_std)
            obs = dict(obs)
            if dets:
                d = dets[0]
                detected += 1
                ambiguous += d.ambiguous
                chosen = d.T
                T_est = d.T @ TARGET_MARKER.T  # TARGET_MARKER is its own inverse
                obs["vision_position"] = T_est[:3, 3].copy()
                obs["vision_rotation"] = T_est[:3, :3].copy()
                obs["vision_position_cov"] = d.position_cov
            else:
                obs["vision_new"] = 0
        tau = policy(obs)
        obs, _, terminated, truncated, _ = env.step(tau)
        done = terminated or truncated
    rec = env.suite_record(law)
    rec.update(frames=frames, detected=detected, ambiguous=ambiguous)
    return rec
