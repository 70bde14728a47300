"""kvs.vision: rendered frames of a marker, the detector's pose and covariance against the
rendering's ground truth, the planar ambiguity kept from the estimate, motion blur, bad input."""

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
import kvs  # noqa: E402
from kvs import vision  # noqa: E402

CAM = vision.Camera.from_fov(640, 480, 60.0)
FACING = cv2.Rodrigues(np.array([np.pi, 0.0, 0.0]))[0]  # the marker's face towards the camera


def pose(tilt, t):
    T = np.eye(4)
    T[:3, :3] = FACING @ cv2.Rodrigues(np.asarray(tilt, dtype=float))[0]
    T[:3, 3] = t
    return T


def angle(a, b):
    return np.degrees(np.arccos(np.clip((np.trace(a[:3, :3] @ b[:3, :3].T) - 1) / 2, -1, 1)))


def random_poses(n, seed):
    rng = np.random.default_rng(seed)
    for k in range(n):
        tilt = rng.uniform(-0.5, 0.5, 3) * [1, 1, 0.3]
        t = [rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), rng.uniform(0.35, 0.8)]
        yield k, pose(tilt, t)


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), (-0.12, 0.03, 0.0005, -0.0004, 0.0)])
def test_pose_and_covariance_against_the_rendered_truth(dist):
    cam = vision.Camera.from_fov(640, 480, 60.0, dist=dist)
    marker = vision.Marker(size=0.08)
    err, rot, nees = [], [], []
    for k, T in random_poses(24, 7):
        d = vision.detect(vision.render(cam, marker, T, seed=k), cam, marker, prediction=T)
        assert len(d) == 1, f"pose {k}: not detected"
        d = d[0]
        e = d.T[:3, 3] - T[:3, 3]
        err.append(e)
        rot.append(angle(d.T, T))
        nees.append(e @ np.linalg.solve(d.position_cov, e))
        assert np.all(np.linalg.eigvalsh(d.position_cov) > 0)
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    # Lateral to a fraction of a millimetre, depth several times worse (the measured figures
    # for 24 poses at 0.35–0.8 m: 0.2 / 0.1 / 2.7 mm, 0.5°).
    assert rms[0] < 1e-3 and rms[1] < 1e-3, rms
    assert rms[2] < 6e-3 and rms[2] > 3 * max(rms[0], rms[1]), rms
    assert np.sqrt(np.mean(np.square(rot))) < 1.5
    # The covariance is not over-confident: the position NEES (3 dof) averages at most its
    # expectation (with 0.3 px per corner it is cautious: about 1.1 for these frames).
    assert 0.3 < np.mean(nees) < 3.5, np.mean(nees)


def test_the_planar_ambiguity_flips_raw_detections_but_not_the_predicted_choice():
    # A 5 cm marker 0.8 m away, tilted 0.15 rad: the mirror pose explains its corners about as
    # well, and the lower reprojection error picks the wrong one on most frames.
    marker = vision.Marker(size=0.05)
    T = pose([0.15, 0.0, 0.0], [0.0, 0.0, 0.8])
    flips, worst, ambiguous = 0, 0.0, 0
    for seed in range(24):
        img = vision.render(CAM, marker, T, seed=seed, noise_std=4.0)
        raw = vision.detect(img, CAM, marker)[0]
        chosen = vision.detect(img, CAM, marker, prediction=T)[0]
        assert raw.T_alt is not None and np.isfinite(raw.reprojection_error_alt)
        flips += angle(raw.T, T) > 5.0
        ambiguous += raw.ambiguous
        worst = max(worst, angle(chosen.T, T))
        # The two solutions are the same pair either way.
        assert min(angle(chosen.T, raw.T), angle(chosen.T, raw.T_alt)) < 1e-3
    assert flips >= 6, flips
    assert ambiguous >= 12, ambiguous
    assert worst < 8.0, worst


def test_motion_blur_loses_the_fast_frames():
    marker = vision.Marker(size=0.08)
    T = pose([0.1, 0.0, 0.0], [0.0, 0.0, 0.5])
    slow = vision.render(CAM, marker, T, twist=[0.05, 0, 0, 0, 0, 0], exposure=0.01, seed=1)
    fast = vision.render(CAM, marker, T, twist=[2.0, 0, 0, 0, 0, 0], exposure=0.01, seed=1)
    assert len(vision.detect(slow, CAM, marker)) == 1
    assert vision.detect(fast, CAM, marker) == []
    # Deterministic per seed, different across seeds.
    assert np.array_equal(slow, vision.render(CAM, marker, T, twist=[0.05, 0, 0, 0, 0, 0], exposure=0.01, seed=1))
    assert not np.array_equal(slow, vision.render(CAM, marker, T, twist=[0.05, 0, 0, 0, 0, 0], exposure=0.01, seed=2))


def test_a_detection_becomes_an_observation_with_its_covariance():
    marker = vision.Marker(size=0.08, id=5)
    T = pose([0.2, -0.1, 0.0], [0.03, 0.0, 0.6])
    img = vision.render(CAM, marker, T, seed=3)
    assert vision.detect(img, CAM, vision.Marker(size=0.08, id=4)) == []  # another id
    d = vision.detect(img, CAM, marker)[0]
    assert d.processing_time > 0
    o = d.observation(seq=1, capture_time=0.5)
    np.testing.assert_allclose(o.position, d.T[:3, 3])
    np.testing.assert_allclose(o.position_cov, d.position_cov)


def test_bad_input_is_refused_naming_it():
    marker = vision.Marker()
    T = pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.5])
    img = vision.render(CAM, marker, T, seed=0)
    with pytest.raises(ValueError, match="image"):
        vision.detect(img.astype(np.float32), CAM, marker)
    with pytest.raises(ValueError, match="image"):
        vision.detect(img[:100], CAM, marker)
    bad = T.copy()
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="T_cam_marker"):
        vision.render(CAM, marker, bad)
    with pytest.raises(ValueError, match="prediction"):
        vision.detect(img, CAM, marker, prediction=np.eye(3))
    with pytest.raises(ValueError, match="family"):
        vision.detect(img, CAM, vision.Marker(family="qr"))


def test_the_suite_task_with_the_detector_in_the_loop():
    # Rendered frames of the workpiece's tag, detected, fused with their covariance: the
    # suite's nominal case, judged by its criteria (one seed outside the tuning range here;
    # 12 seeds per law in docs/vision.md).
    rec = vision.suite_run("nominal", "tailored", 1001)
    assert rec["ok"], rec["failed"]
    assert rec["detected"] >= 0.95 * rec["frames"], (rec["detected"], rec["frames"])
    assert rec["steady_rms_mm"] < 3.0


def test_the_env_can_give_camera_frames_instead_of_poses():
    env = kvs.sim.Env(observation="image", duration=0.2)
    obs, _ = env.reset(seed=3)
    assert "vision_position" not in obs and obs["image"].shape == (480, 640)
    assert env.observation_space.contains(obs)
    frames = 0
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(np.zeros(6))
        done = term or trunc
        if obs["vision_new"]:
            frames += 1
            # The workpiece's tag is in the frame and the detector reads it.
            d = vision.detect(obs["image"], vision.default_camera(), vision.Marker(size=0.08))
            assert len(d) == 1
    assert frames >= 4
    with pytest.raises(ValueError, match="observation"):
        kvs.sim.Env(observation="pixels")


def test_a_bad_detector_covariance_in_the_observation_is_refused():
    env = kvs.sim.Env(duration=0.2)
    policy = kvs.sim.KvsPolicy(env, "tailored")
    obs, _ = env.reset(seed=1)
    while not obs["vision_new"]:
        obs, *_ = env.step(policy(obs))
    good = dict(obs, vision_position_cov=np.diag([1e-6, 1e-6, 1e-5]))
    assert np.all(np.isfinite(policy(good)))
    for bad in (np.diag([1e-6, -1e-6, 1e-6]), np.full((3, 3), np.nan), np.eye(2)):
        with pytest.raises(ValueError, match="vision_position_cov"):
            policy(dict(obs, vision_position_cov=bad, vision_seq=obs["vision_seq"] + 1))


# --- kvs's Rust chain (what the simulator and the kvs-vision process run) against OpenCV ---


def test_the_rust_renderer_draws_what_opencv_draws_and_opencv_reads_its_tags():
    # Independent of the AprilTag library the Rust texture comes from: OpenCV's own dictionary
    # decodes each rendered id, its corners sit on the true projection, and OpenCV's renderer
    # (warpPerspective of OpenCV's marker image) gives the same frame.
    cam = vision.Camera.from_fov(640, 480, 60.0)
    cv_det = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), cv2.aruco.DetectorParameters()
    )
    for k, T in random_poses(8, 11):
        marker = vision.Marker(id=k * 37 % 587, size=0.08)
        a = vision.render_rust(cam, marker, T, noise_std=0.0, seed=k)
        b = vision.render(cam, marker, T, noise_std=0.0)
        diff = np.abs(a.astype(int) - b.astype(int))
        # Only edge pixels differ (sampling: jittered 3×3 against a bilinear 3×3 box).
        assert diff.mean() < 0.5 and np.mean(diff > 60) < 2e-3, (diff.mean(), np.mean(diff > 60))
        corners, ids, _ = cv_det.detectMarkers(a)
        assert ids is not None and list(ids.ravel()) == [marker.id], ids
        truth, _ = cv2.projectPoints(marker.corners(), cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], cam.K, cam.D)
        # OpenCV 4 lists an AprilTag's corners from the one a half turn off the reference's
        # first (opencv/opencv-python#1195); kvs.vision.detect puts them back in order.
        turns = vision._opencv_turns(marker)
        assert turns == 2
        c = np.roll(corners[0].reshape(4, 2), -turns, axis=0)
        # (OpenCV's default corners, not refined to sub-pixel.)
        assert np.abs(c - truth.reshape(4, 2)).max() < 1.5


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), (-0.12, 0.03, 0.0005, -0.0004, 0.0)])
def test_the_rust_detector_agrees_with_opencvs_within_their_covariances(dist):
    cam = vision.Camera.from_fov(640, 480, 60.0, dist=dist)
    marker = vision.Marker(size=0.08)
    z_rust, z_cv, n = [], [], 0
    for k, T in random_poses(24, 13):
        img = vision.render_rust(cam, marker, T, seed=100 + k)
        r = vision.detect_rust(img, cam, marker, prediction=T)
        c = vision.detect(img, cam, marker, prediction=T)
        assert len(r) == 1 and len(c) == 1, k
        r, c = r[0], c[0]
        # Each against the truth, normalised by its own covariance.
        for d, z in ((r, z_rust), (c, z_cv)):
            e = d.T[:3, 3] - T[:3, 3]
            z.append(e @ np.linalg.solve(d.position_cov, e))
        # And against each other, within their combined covariance (4σ per axis).
        e = r.T[:3, 3] - c.T[:3, 3]
        s = np.sqrt(np.diag(r.position_cov + c.position_cov))
        assert np.all(np.abs(e) < 4 * s), (k, e, s)
        assert angle(r.T, c.T) < 5.0
        n += 1
    # Both covariances hold their errors (mean 3-dof NEES at most ~2× its expectation).
    assert np.mean(z_rust) < 6 and np.mean(z_cv) < 6, (np.mean(z_rust), np.mean(z_cv))


def test_the_rust_chain_refuses_bad_input_naming_it():
    cam = vision.Camera.from_fov(640, 480, 60.0)
    with pytest.raises(ValueError, match="family"):
        vision.render_rust(cam, vision.Marker(family="aruco_4x4_50"), pose([0, 0, 0], [0, 0, 0.5]))
    with pytest.raises(ValueError, match="marker.id"):
        vision.render_rust(cam, vision.Marker(id=100000), pose([0, 0, 0], [0, 0, 0.5]))
    with pytest.raises(ValueError, match="image"):
        vision.detect_rust(np.zeros((10, 10), np.uint8), cam, vision.Marker())
    with pytest.raises(ValueError, match="T_cam_marker"):
        vision.render_rust(cam, vision.Marker(), np.full((4, 4), np.nan))
