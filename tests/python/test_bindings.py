"""The Python package `kvs` (crates/kvs-py): numerics against Pinocchio and identities, the
array contract (shapes, dtypes, NaN, strides), the exception tree, configs, the controller
pieces and the cascade in a closed loop driven from Python."""

import math
import pathlib
import re
import threading
import time

import numpy as np
import pinocchio as pin
import pytest

import kvs

ROOT = pathlib.Path(__file__).resolve().parents[2]
MODELS = ROOT / "crates" / "kvs-core" / "models"
ERD = pathlib.Path(pin.__file__).resolve().parents[4] / "share" / "example-robot-data" / "robots"


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


# --- Model against Pinocchio ------------------------------------------------------------------

URDFS = [
    ("m16ib", MODELS / "m16ib.urdf", "tool0", {}),
    ("planar2", MODELS / "planar2.urdf", "tool0", {}),
    ("ur5", ERD / "ur_description" / "urdf" / "ur5_robot.urdf", "tool0", {}),
    ("panda", ERD / "panda_description" / "urdf" / "panda.urdf", "panda_hand_tcp",
     {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}),
]


def pin_model(path, locks):
    full = pin.buildModelFromUrdf(str(path))
    if not locks:
        return full
    q_ref = pin.neutral(full)
    ids = []
    for name, value in locks.items():
        jid = full.getJointId(name)
        ids.append(jid)
        q_ref[full.joints[jid].idx_q] = value
    return pin.buildReducedModel(full, ids, q_ref)


@pytest.mark.parametrize("name,path,tool,locks", URDFS, ids=[u[0] for u in URDFS])
def test_model_against_pinocchio(name, path, tool, locks):
    m = kvs.Model.from_urdf(path, tool=tool, locked=locks)
    pm = pin_model(path, locks)
    n = m.dof
    assert pm.nq == n
    assert m.joint_names == [pm.names[i] for i in range(1, pm.njoints)]
    pm.gravity.linear = m.gravity_vector
    pm.armature = m.armature
    pd = pm.createData()
    fid = pm.getFrameId(tool)
    rng = np.random.default_rng(7)
    k = 20
    q, v, a = (rng.uniform(-2, 2, (k, n)) for _ in range(3))
    # Batched calls: (k, n) in, stacked results out.
    tau = m.rnea(q, v, a, friction=False)
    mm = m.mass_matrix(q)
    g = m.gravity(q)
    c = m.coriolis(q, v)
    nle = m.nonlinear_effects(q, v)
    fk = m.fk(q)
    jac = m.jacobian(q)
    qdd = m.forward_dynamics(q, v, m.rnea(q, v, a))  # with the drives' friction
    assert tau.shape == (k, n) and mm.shape == (k, n, n) and fk.shape == (k, 4, 4)
    assert jac.shape == (k, 6, n)
    for i in range(k):
        assert rel(tau[i], pin.rnea(pm, pd, q[i], v[i], a[i])) < 1e-9
        pmm = pin.crba(pm, pd, q[i])
        assert rel(mm[i], np.triu(pmm) + np.triu(pmm, 1).T) < 1e-9
        assert rel(g[i], pin.computeGeneralizedGravity(pm, pd, q[i])) < 1e-9
        assert rel(c[i], pin.computeCoriolisMatrix(pm, pd, q[i], v[i])) < 1e-9
        assert rel(nle[i], pin.nonLinearEffects(pm, pd, q[i], v[i])) < 1e-9
        assert rel(qdd[i], a[i]) < 1e-8  # ABA inverts RNEA
        pin.forwardKinematics(pm, pd, q[i])
        pin.updateFramePlacements(pm, pd)
        o = pd.oMf[fid]
        assert rel(fk[i][:3], np.hstack([o.rotation, o.translation[:, None]])) < 1e-9
        pj = pin.computeFrameJacobian(pm, pd, q[i], fid, pin.LOCAL_WORLD_ALIGNED)
        assert rel(jac[i], pj) < 1e-9


def test_batch_equals_single_and_presets():
    m = kvs.Model.m16ib()
    rng = np.random.default_rng(1)
    q, v, a = (rng.uniform(-1, 1, (100, 6)) for _ in range(3))  # >= 64: computed without the GIL
    tau = m.rnea(q, v, a)
    for i in (0, 37, 99):
        np.testing.assert_array_equal(tau[i], m.rnea(q[i], v[i], a[i]))
    np.testing.assert_allclose(m.forward_dynamics(q, v, tau), a, atol=1e-9)
    # Friction: rnea with friction minus without is the drive friction, velocity dependent only.
    f = m.rnea(q, v, a) - m.rnea(q, v, a, friction=False)
    np.testing.assert_allclose(f, m.rnea(q * 0, v, a * 0) - m.rnea(q * 0, v, a * 0, friction=False), atol=1e-9)
    p2 = kvs.Model.planar2()
    assert p2.dof == 2 and p2.mass_matrix([0.1, 0.2]).shape == (2, 2)


def test_mdot_minus_2c_is_skew():
    # Ṁ by central differences along q̇; Ṁ − 2C must be skew-symmetric (passivity).
    m = kvs.Model.m16ib()
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    h = 1e-6
    mdot = (m.mass_matrix(q + h * v) - m.mass_matrix(q - h * v)) / (2 * h)
    s = mdot - 2 * m.coriolis(q, v)
    assert np.max(np.abs(s + s.T)) < 1e-6


def test_jacobian_finite_differences():
    m = kvs.Model.m16ib()
    q = np.array([0.2, -0.3, 0.4, 0.5, -0.6, 0.7])
    j = m.jacobian(q)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        tp, tm = m.fk(q + dq), m.fk(q - dq)
        np.testing.assert_allclose((tp[:3, 3] - tm[:3, 3]) / (2 * h), j[:3, i], atol=1e-7)
        dr = (tp[:3, :3] - tm[:3, :3]) / (2 * h) @ m.fk(q)[:3, :3].T
        w = np.array([dr[2, 1], dr[0, 2], dr[1, 0]])
        np.testing.assert_allclose(w, j[3:, i], atol=1e-7)


def test_wrist_solution_round_trip():
    m = kvs.Model.m16ib()
    q = np.array([0.3, -0.2, 0.25, 0.4, -0.7, 0.5])
    p = m.wrist_point(q[:3])
    q_arm = m.inverse_position(p, current=q[:3])
    np.testing.assert_allclose(q_arm, q[:3], atol=1e-9)
    np.testing.assert_allclose(m.wrist_point(q_arm), p, atol=1e-12)
    r = m.fk(q)[:3, :3]
    q_w, info = m.wrist_angles(r, q[:3], current=q[3:])
    assert not info["singular"] and info["within_limits"] and info["residual"] < 1e-9
    np.testing.assert_allclose(q_w, q[3:], atol=1e-9)
    jw = m.wrist_jacobian(q[:3])
    h = 1e-6
    fd = np.column_stack([(m.wrist_point(q[:3] + h * e) - m.wrist_point(q[:3] - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(jw, fd, atol=1e-7)
    with pytest.raises(kvs.KinematicsError):
        m.inverse_position([10.0, 0.0, 0.0])
    with pytest.raises(kvs.KinematicsError):
        kvs.Model.planar2().wrist_point([0.0, 0.0, 0.0])


# --- The array contract and errors -------------------------------------------------------------


def test_bad_arrays_raise_value_errors():
    m = kvs.Model.m16ib()
    q = np.zeros(6)
    with pytest.raises(ValueError, match=r"q: expected shape \(6,\) or \(n, 6\), got \(5,\)"):
        m.gravity(np.zeros(5))
    with pytest.raises(ValueError, match="qd is a batch of 3 but q is a single state"):
        m.rnea(q, np.zeros((3, 6)), q)
    with pytest.raises(ValueError, match="not finite"):
        m.rnea(q, q, np.full(6, np.nan))
    with pytest.raises(ValueError, match="not finite"):
        m.gravity([0, 0, np.inf, 0, 0, 0])
    with pytest.raises(ValueError, match="complex128"):
        m.gravity(q.astype(complex))
    with pytest.raises(ValueError, match="real numbers"):
        m.gravity(np.array(["a"] * 6))
    with pytest.raises(ValueError):
        m.gravity([[1, 2], [3]])  # ragged
    with pytest.raises(ValueError, match="frame"):
        m.fk(q, frame="nope")
    with pytest.raises(ValueError, match="rotation"):
        m.wrist_angles(np.ones((3, 3)), q[:3])
    bad = np.eye(4)
    bad[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        m.with_tool(bad)


def test_dtypes_and_strides_are_accepted():
    m = kvs.Model.m16ib()
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
    ref = m.gravity(q)
    np.testing.assert_array_equal(m.gravity(list(q)), ref)
    q32 = q.astype(np.float32)
    np.testing.assert_array_equal(m.gravity(q32), m.gravity(q32.astype(np.float64)))
    np.testing.assert_array_equal(m.gravity(np.zeros(6, dtype=np.int64)), m.gravity(np.zeros(6)))
    big = np.zeros((6, 3))
    big[:, 1] = q  # a non-contiguous column view
    assert not big[:, 1].flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(m.gravity(big[:, 1]), ref)
    qs = np.tile(q, (4, 1))
    np.testing.assert_array_equal(m.gravity(qs.T.copy().T), np.tile(ref, (4, 1)))  # Fortran order
    np.testing.assert_array_equal(m.gravity(qs[::2]), np.tile(ref, (2, 1)))  # strided rows
    ro = q.copy()
    ro.setflags(write=False)
    np.testing.assert_array_equal(m.gravity(ro), ref)


def test_urdf_errors(tmp_path):
    with pytest.raises(kvs.UrdfError):
        kvs.Model.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(kvs.UrdfError):
        kvs.Model.from_urdf_string("<robot name='x'><link name='a'>")
    with pytest.raises(kvs.UrdfError):
        kvs.Model.from_urdf_string("<notarobot/>")
    bad = (MODELS / "m16ib.urdf").read_text().replace('<mass value="', '<mass value="-', 1)
    with pytest.raises(kvs.ModelError):  # UrdfError is a ModelError
        kvs.Model.from_urdf_string(bad)
    assert issubclass(kvs.UrdfError, kvs.KvsError) and issubclass(kvs.ConfigError, ValueError)
    # Round trip through URDF text.
    m = kvs.Model.m16ib()
    assert m.urdf_report is None
    back = kvs.Model.from_urdf_string(m.to_urdf("tool0"), tool="tool0")
    q = np.full(6, 0.3)
    np.testing.assert_allclose(back.fk(q), m.fk(q), atol=1e-12)
    rep = back.urdf_report
    assert set(rep) == {"locked", "merged_links", "dropped_frames", "warnings", "reversed_motors"}
    assert "tool0" in rep["merged_links"] and rep["reversed_motors"] == []
    # Hostile input: a clear error, the process alive.
    with pytest.raises(kvs.UrdfError, match="nested more than 64"):
        kvs.Model.from_urdf_string("<robot name='r'>" + "<a>" * 20000 + "</a>" * 20000 + "</robot>")
    with pytest.raises(ValueError, match="transmissions"):
        kvs.Model.from_urdf_string(m.to_urdf("tool0"), transmissions="loose")
    plain = kvs.Model.from_urdf_string(m.to_urdf("tool0"), tool="tool0", transmissions="ignore")
    assert np.all(plain.gear_ratios == 1.0) and not np.all(back.gear_ratios == 1.0)
    huge = re.sub(r'<mass value="[^"]*"', '<mass value="1e300"', (MODELS / "m16ib.urdf").read_text(), count=1)
    with pytest.raises(kvs.UrdfError, match="mass"):
        kvs.Model.from_urdf_string(huge)


# --- Configs -----------------------------------------------------------------------------------


def test_configs_validate_and_keep_their_value():
    cfg = kvs.ControllerConfig.fig6()
    assert cfg.dt == 0.001 and cfg.law.kind == "tailored"
    with pytest.raises(kvs.ConfigError, match="dt"):
        cfg.dt = -1.0
    assert cfg.dt == 0.001  # unchanged after the rejected change
    with pytest.raises(kvs.ConfigError, match="unknown field"):
        cfg.replace(gains={"positon": [1, 1, 1]})
    with pytest.raises(AttributeError):
        cfg.nonexistent
    with pytest.raises(kvs.ConfigError):
        cfg.lead = float("nan")
    cfg.gains.position = np.array([0.3, 0.3, 0.1])
    assert cfg.gains.position == [0.3, 0.3, 0.1]
    fig7 = kvs.ControllerConfig.fig7_reduced()
    assert fig7.gains.frame == "target" and fig7.gains.position == [3.0, 3.0, 1.0]
    # TOML: the shipped file is the Fig. 6 preset.
    shipped = kvs.ControllerConfig.load(ROOT / "configs" / "m16ib_fig6.toml")
    assert shipped == kvs.ControllerConfig.fig6()
    assert kvs.ControllerConfig.from_toml(cfg.to_toml()) == cfg
    opt = kvs.ControllerConfig.optimal(feedback=[20.0, 8.0])
    assert opt.law.kind == "optimal" and opt.law.optimal.feedback == [20.0, 8.0]
    with pytest.raises(kvs.ConfigError):
        kvs.QpConfig(horizon=0)
    assert kvs.KvsGains.linear(4.0).switching.kind == "linear"


# --- The controller pieces ---------------------------------------------------------------------

CAMERA = np.array([[1.0, 0, 0, 0.0], [0, 1, 0, 0.1], [0, 0, 1, -0.15], [0, 0, 0, 1]])


def grasp_pose(m, q):
    return m.fk(q)


def test_rdc_is_rnea_of_the_reference_acceleration():
    m = kvs.Model.m16ib()
    rdc = kvs.Rdc(m)
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
    qd = np.array([0.2, -0.1, 0.1, 0.0, 0.3, -0.2])
    qdd = np.array([1.0, -2.0, 0.5, 0.0, 1.0, 2.0])
    tau, clip = rdc.compute(q, qd, q, qd, qdd)
    # No tracking error: the robust term is zero and tau = RNEA(q, qd, qdd_d) with friction.
    np.testing.assert_allclose(tau, m.rnea(q, qd, qdd), atol=1e-9)
    assert clip["joints_clipped"] == 0
    # A huge acceleration is clipped to the limits and reported.
    tau, clip = rdc.compute(q, qd, q, qd, qdd * 1e4)
    assert np.all(np.abs(tau) <= m.torque_limits + 1e-9) and clip["joints_clipped"] > 0
    assert clip["peak_ratio"] > 1.0


def test_jacobian_kvs_laws():
    m = kvs.Model.m16ib()
    q = np.array([0.1, 0.3, -0.2, 0.3, -0.8, 0.2])
    target = m.fk(q)
    for law in ("tailored", "jacobian", "pose"):
        kv = kvs.JacobianKvs(m, kvs.KvsGains.linear(5.0), law=law, camera=CAMERA)
        qd, rep = kv.velocity(q, target)
        assert np.max(np.abs(qd)) < 1e-6, law  # on a still target: no motion
        # Target moving at v: the tool follows with v (feedforward), exactly on target.
        v = np.array([0.05, -0.02, 0.01])
        qd, _ = kv.velocity(q, target, velocity=v)
        np.testing.assert_allclose(m.jacobian(q)[:3] @ qd, v, atol=1e-6)
        # Offset target: the tool moves toward it at K·e.
        off = target.copy()
        off[:3, 3] += [0.01, 0.0, -0.005]
        qd, rep = kv.velocity(q, off)
        vt = m.jacobian(q)[:3] @ qd
        np.testing.assert_allclose(vt, 5.0 * np.array([0.01, 0.0, -0.005]), rtol=0.05, atol=2e-4)
    with pytest.raises(kvs.ControllerError):
        kvs.JacobianKvs(kvs.Model.planar2(), law="tailored")


def test_vsdc_compensates_latency():
    # A target moving at constant velocity seen at 30 Hz with 33 ms latency by a fixed camera:
    # the estimate at t is the current position, not the 33 ms old one.
    m = kvs.Model.m16ib()
    cfg = kvs.VsdcConfig(model={"kind": "constant_velocity", "accel_psd": 1e-4})
    vs = kvs.Vsdc(m, cfg, camera=np.eye(4), camera_frame=None)
    p0, v = np.array([1.5, -0.2, 0.8]), np.array([0.1, 0.05, -0.02])
    q = np.zeros(6)
    seq, est = 0, None
    for k in range(2000):
        t = k * 1e-3
        obs = None
        cap = (seq * 33 + 1) * 1e-3
        if t >= cap + 0.033 - 1e-12:
            obs = kvs.Observation(seq, cap, p0 + v * cap)
            seq += 1
        est = vs.step(t, q, obs)
    assert est["valid"] and est["status"] == "tracking"
    np.testing.assert_allclose(est["position"], p0 + v * t, atol=1e-4)
    np.testing.assert_allclose(est["velocity"], v, atol=1e-3)
    pred = vs.predict(0.01, 5)
    np.testing.assert_allclose(pred["position"][4], p0 + v * (t + 0.04), atol=2e-4)
    # Out-of-order and NaN measurements are rejected and counted, the estimate kept.
    before = vs.estimate()["position"]
    e = vs.step(t + 1e-3, q, kvs.Observation(seq, 0.5, p0))
    assert e["event"].startswith("rejected")
    np.testing.assert_allclose(e["position"], before + v * 1e-3, atol=1e-5)
    with pytest.raises(ValueError):
        kvs.Observation(1, 0.1, [np.nan, 0, 0])
    # A detector's own covariance: kept, and refused when it cannot be a covariance.
    cov = np.diag([1e-6, 1e-6, 1e-4])
    np.testing.assert_array_equal(kvs.Observation(1, 0.1, p0, position_cov=cov).position_cov, cov)
    assert kvs.Observation(1, 0.1, p0).position_cov is None
    for bad, why in [
        (np.eye(2), "shape"),
        ([[1e-6, 1e-7, 0], [0, 1e-6, 0], [0, 0, 1e-6]], "symmetric"),
        (np.diag([1e-6, -1e-6, 1e-6]), "positive definite"),
        (np.diag([1e-6, np.nan, 1e-6]), "finite"),
    ]:
        with pytest.raises(ValueError, match=f"position_cov.*{why}"):
            kvs.Observation(1, 0.1, p0, position_cov=bad)
    with pytest.raises(kvs.ConfigError):
        kvs.Vsdc(m, {"meas_pos_std": [-1.0, 1.0, 1.0]})


def test_optimal_kvs_against_least_squares():
    # With limits far away the QP is a least-squares problem in q̈: solve it with numpy.
    n, dt = 33, 1e-3
    opt = kvs.OptimalKvs(2, kvs.QpConfig(horizon=n, lambda_=None) if False else kvs.QpConfig(horizon=n))
    qp = opt.config
    q0, qd0 = np.array([0.3, -0.2]), np.array([0.1, 0.0])
    steps = np.arange(1, n + 1)[:, None] * dt
    q_tgt = np.array([0.32, -0.19]) + np.array([0.2, 0.1]) * steps
    qd_tgt = np.tile([0.2, 0.1], (n, 1))
    mass, cor, g = np.diag([2.0, 1.0]), np.zeros((2, 2)), np.array([1.0, 0.5])
    plan = opt.solve(dt, q0, qd0, q_tgt, qd_tgt, mass, cor, g, [10.0, 10.0], [1e4, 1e4])
    assert plan["solved"], plan["status"]
    acc, qs, qds = plan["acc"], plan["q"], plan["qd"]
    assert acc.shape == (n, 2) and qs.shape == (n + 1, 2)
    # The plan obeys the double integrator.
    np.testing.assert_allclose(qs[1:], qs[:-1] + dt * qds[:-1] + 0.5 * dt**2 * acc, atol=1e-12)
    np.testing.assert_allclose(qds[1:], qds[:-1] + dt * acc, atol=1e-12)
    # Reference: per joint, states are affine in u; minimise the weighted cost exactly.
    lam, mu, eps = qp.to_dict()["lambda"], qp.mu, qp.regularization
    for j in range(2):
        rows, rhs = [], []
        for i in range(1, n + 1):
            w = math.sqrt(1.0 + lam if i == n else 1.0)
            a_q = np.array([dt * dt * (i - k - 0.5) if k < i else 0.0 for k in range(n)])
            a_v = np.array([dt if k < i else 0.0 for k in range(n)])
            rows.append(w * a_q)
            rhs.append(w * (q_tgt[i - 1, j] - q0[j] - i * dt * qd0[j]))
            rows.append(w * math.sqrt(mu) * a_v)
            rhs.append(w * math.sqrt(mu) * (qd_tgt[i - 1, j] - qd0[j]))
        rows += list(math.sqrt(eps) * np.eye(n))
        rhs += [0.0] * n
        u = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        assert np.max(np.abs(acc[:, j] - u)) < 1e-3 * max(1.0, np.max(np.abs(u))), j
    # Tight torque limits: the plan's affine torque estimate stays inside them.
    plan = opt.solve(dt, q0, qd0, q_tgt + 0.05, qd_tgt, mass, cor, g, [10.0, 10.0], [3.0, 3.0])
    assert plan["solved"]
    assert np.max(np.abs(plan["torque"])) <= 3.0 * (1 + 1e-6)
    with pytest.raises(ValueError, match="horizon"):
        opt.solve(dt, q0, qd0, q_tgt[:5], qd_tgt, mass, cor, g, [10.0, 10.0], [3.0, 3.0])


def test_optimal_kvs_terminal_position_bounds():
    # A target running away on J1: the unbounded plan ends past 0.35 rad; with q_upper there the
    # plan ends on it (to the solver's tolerance), J2 unbounded is the same plan's, and the
    # dense export gains one row per bounded joint. Bad bounds are refused with a clear error.
    n, dt = 33, 1e-3
    opt = kvs.OptimalKvs(2, kvs.QpConfig(horizon=n))
    q0, qd0 = np.array([0.3, -0.2]), np.array([2.0, 0.0])
    steps = np.arange(1, n + 1)[:, None] * dt
    q_tgt = np.array([0.4, -0.19]) + np.array([3.0, 0.1]) * steps
    qd_tgt = np.tile([3.0, 0.1], (n, 1))
    args = (dt, q0, qd0, q_tgt, qd_tgt, np.diag([2.0, 1.0]), np.zeros((2, 2)), np.array([1.0, 0.5]), [10.0, 10.0], [1e4, 1e4])
    free = opt.solve(*args)
    assert free["solved"] and free["q"][-1, 0] > 0.36, free["q"][-1]
    bounded = opt.solve(*args, q_upper=[0.35, np.finfo(float).max])
    assert bounded["solved"], bounded["status"]
    assert bounded["q"][-1, 0] <= 0.35 + 1e-9 and bounded["q"][-1, 0] > 0.35 - 1e-6, bounded["q"][-1]
    rows_free = opt.problem(*args)["A"].shape[0]
    qp = opt.problem(*args, q_lower=[-1.0, -1.0], q_upper=[0.35, 1.0])
    assert qp["A"].shape[0] == rows_free + 2
    with pytest.raises(ValueError, match="q_lower: element 0"):
        opt.solve(*args, q_lower=[0.5, -1.0], q_upper=[0.35, 1.0])
    with pytest.raises(ValueError, match="q_upper"):
        opt.solve(*args, q_upper=[np.nan, 1.0])
    with pytest.raises(ValueError, match="q_upper"):
        opt.solve(*args, q_upper=[0.35])


# --- The cascade in a closed loop driven from Python -------------------------------------------


def test_controller_closed_loop_from_python():
    """The M-16iB on a rigid plant integrated here (semi-implicit Euler on kvs forward
    dynamics, 1 kHz), a still target seen by the eye-in-hand camera at 30 Hz with 33 ms
    latency: the cascade brings the tool within 5 mm."""
    m = kvs.Model.m16ib()
    q = np.array([0.0, 0.2, -0.1, 0.0, -1.2, 0.0])
    qd = np.zeros(6)
    target = m.fk(np.array([0.08, 0.25, -0.05, 0.1, -1.1, 0.1]))
    ctl = kvs.Controller(m, kvs.ControllerConfig.fig6(), camera=CAMERA)
    dt, seq, pending = 1e-3, 0, []
    err = []
    for k in range(2500):
        t = k * dt
        if k % 33 == 0:  # capture now, deliver 33 ms later
            cam = m.fk(q) @ CAMERA
            t_ct = np.linalg.inv(cam) @ target
            pending.append(kvs.Observation(seq, t, t_ct[:3, 3], t_ct[:3, :3]))
            seq += 1
        obs = pending.pop(0) if pending and t >= pending[0].capture_time + 0.033 - 1e-9 else None
        out = ctl.update(t, q, qd, obs)
        tau = out["tau"]
        assert np.all(np.abs(tau) <= m.torque_limits + 1e-9)
        qdd = m.forward_dynamics(q, qd, tau)
        qd = qd + dt * qdd
        q = q + dt * qd
        err.append(np.linalg.norm(m.fk(q)[:3, 3] - target[:3, 3]))
    assert err[0] > 0.05
    assert max(err[-300:]) < 5e-3, max(err[-300:])
    assert out["telemetry"]["mode"] == "track"
    assert out["estimate"]["valid"]


def test_controller_searches_for_a_target_it_has_not_seen():
    """Engaged (auto-engage) with no frame yet and the search on: the rigid M-16iB turns its
    camera's optical axis onto the configured watch point, 45° off axis at the start, and the
    telemetry says which law drives; off, the arm holds still."""
    m = kvs.Model.m16ib()
    q0 = np.array([0.0, 0.2, -0.1, 0.0, -1.2, 0.0])
    cam0 = m.fk(q0) @ CAMERA
    a = math.radians(45.0)
    watch = cam0[:3, 3] + cam0[:3, :3] @ (0.8 * np.array([0.0, -math.sin(a), math.cos(a)]))

    def off_axis(q):
        cam = m.fk(q) @ CAMERA
        sight = (watch - cam[:3, 3]) / np.linalg.norm(watch - cam[:3, 3])
        return math.degrees(math.acos(min(1.0, float(cam[:3, 2] @ sight))))

    for enabled in (True, False):
        cfg = kvs.ControllerConfig.fig6()
        cfg.search.enabled = enabled
        cfg.search.watch_point = [float(x) for x in watch]
        ctl = kvs.Controller(m, cfg, camera=CAMERA)
        q, qd, dt = q0.copy(), np.zeros(6), 1e-3
        for k in range(4000):
            out = ctl.update(k * dt, q, qd)
            assert np.all(np.abs(out["tau"]) <= m.torque_limits + 1e-9)
            qd = qd + dt * m.forward_dynamics(q, qd, out["tau"])
            q = q + dt * qd
        assert out["telemetry"]["mode"] == "idle"
        if enabled:
            assert out["telemetry"]["law"] == "search"
            assert off_axis(q) < 2.0, off_axis(q)
        else:
            assert out["telemetry"]["law"] == "hold"
            assert abs(off_axis(q) - 45.0) < 1.0, off_axis(q)


def test_controller_takes_several_cameras_per_tick():
    """Two synchronised cameras (same capture time, sources 0 and 1, each its own view: a
    tenth of a millimetre apart — an exact copy would be a duplicate) handed over in one tick:
    every frame is fused; a wrong vision argument is a clear error that changes nothing."""
    m = kvs.Model.m16ib()
    q = np.array([0.0, 0.2, -0.1, 0.0, -1.2, 0.0])
    target = m.fk(np.array([0.02, 0.22, -0.08, 0.02, -1.18, 0.02]))
    ctl = kvs.Controller(m, "fig6", camera=CAMERA)
    cam = m.fk(q) @ CAMERA
    t_ct = np.linalg.inv(cam) @ target
    frames = 0
    for k in range(400):
        t = k * 1e-3
        vision = None
        if k >= 33 and k % 33 == 0:
            cap = t - 0.033
            vision = [kvs.Observation(k, cap, t_ct[:3, 3] + s * 1e-4, t_ct[:3, :3], source=s)
                      for s in (0, 1)]
            frames += 2
        out = ctl.update(t, q, np.zeros(6), vision)
    counters = out["estimate"]["counters"]
    assert counters["fused"] == frames, counters
    with pytest.raises(TypeError, match="vision"):
        ctl.update(0.401, q, np.zeros(6), [1, 2])
    too_many = [kvs.Observation(1000 + s, 0.39, t_ct[:3, 3], source=s) for s in range(5)]
    with pytest.raises(ValueError, match="at most 4"):
        ctl.update(0.401, q, np.zeros(6), too_many)
    assert ctl.update(0.401, q, np.zeros(6))["estimate"]["counters"]["fused"] == frames


def test_controller_faults_and_shapes():
    m = kvs.Model.m16ib()
    ctl = kvs.Controller(m, "fig6", camera=CAMERA)
    q = np.array([0.0, 0.2, -0.1, 0.0, -1.2, 0.0])
    out = ctl.update(0.0, q, np.zeros(6))
    np.testing.assert_allclose(out["tau"], m.gravity(q) + 0 * q, atol=1e-6 + 0.05 * np.abs(m.gravity(q)).max())
    with pytest.raises(ValueError, match="q: expected shape"):
        ctl.update(0.001, q[:3], np.zeros(6))
    # Non-finite joint data is a sensor fault: safe stop, finite torque, counted.
    out = ctl.update(0.002, np.full(6, np.nan), np.zeros(6))
    assert out["telemetry"]["mode"] == "safe_stop" and np.all(np.isfinite(out["tau"]))
    assert out["telemetry"]["bad_joint_ticks"] == 1
    out = ctl.update(0.003, q, np.zeros(6))
    assert out["telemetry"]["mode"] == "safe_stop"  # latched
    ctl.engage()
    out = ctl.update(0.004, q, np.zeros(6))
    assert out["telemetry"]["mode"] != "safe_stop"
    with pytest.raises(kvs.ConfigError):
        ctl.set_gains({"position": [-1.0, 1.0, 1.0]})
    with pytest.raises(kvs.ControllerError):
        kvs.Controller(kvs.Model.planar2(), "fig6")  # tailored law needs 6 DOF


# --- Scenarios ---------------------------------------------------------------------------------


def test_fig6_scenario_from_python_matches_the_readme(tmp_path):
    r = kvs.sim.run("m16ib_swinging", kvs.ControllerConfig.fig6(), mcap=tmp_path / "run.mcap")
    assert r.outcome == "Completed"
    m = r.metrics
    assert m["converge_time"] is not None and m["converge_time"] < 2.5
    assert m["rms_position"] < 2.5e-3 and m["max_position"] < 5e-3
    assert max(m["velocity_violations"]) == 0
    log = r.log
    assert log["q"].shape == (8001, 6) and log["t"][-1] == pytest.approx(8.0)
    np.testing.assert_allclose(log["position_error_norm"], np.linalg.norm(log["position_error"], axis=1))
    assert (tmp_path / "run.mcap").stat().st_size > 10_000
    pd = pytest.importorskip("pandas")
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == 8001 and df.index.name == "t"
    cols = r.columns()
    assert "q_5" in cols and "position_error_z" in cols and len(cols["t"]) == 8001
    base = kvs.sim.run(controller="baseline", duration=4.0)
    assert base.metrics["rms_position"] > 10 * m["rms_position"]
    with pytest.raises(ValueError):
        kvs.sim.run("nope")
    with pytest.raises(ValueError):
        kvs.sim.run(duration=-1.0)


def test_scenario_options():
    # A later camera makes tracking worse; an ideal (rigid, exact) plant makes it better; the
    # options are checked.
    ref = kvs.sim.run(duration=5.0)
    late = kvs.sim.run(duration=5.0, options={"camera": {"latency": 0.1}})
    ideal = kvs.sim.run(duration=5.0, options={"plant": {"ideal": True}})
    assert late.metrics["rms_position"] > ref.metrics["rms_position"]
    assert ideal.metrics["rms_position"] < ref.metrics["rms_position"]
    # A faster spin of the workpiece is visible in the ground truth.
    spin = kvs.sim.run(duration=1.0, options={"target": {"spin_rate": 0.5}})
    r0, r1 = spin.log["target_rotation"][0], spin.log["target_rotation"][-1]
    assert np.degrees(np.arccos((np.trace(r0.T @ r1) - 1) / 2)) > 20
    for bad in ({"camera": {"latency": -1}}, {"camera": {"nope": 1}}, {"plant": {"flexible": 3}},
                {"camera": 5}):
        with pytest.raises(ValueError):
            kvs.sim.run(duration=0.1, options=bad)


def test_bindings_equal_the_rust_results(crosscheck_exe):
    # The crosscheck example (the Rust library called directly) and the bindings agree exactly:
    # nothing is transposed or reordered on the way through numpy.
    import json
    import subprocess

    exe = crosscheck_exe
    rng = np.random.default_rng(11)
    states = np.hstack([rng.uniform(-2, 2, (5, 6)) for _ in range(3)])
    text = "\n".join(" ".join(repr(float(x)) for x in row) for row in states) + "\n"
    out = subprocess.run([str(exe), str(MODELS / "m16ib.urdf"), "6", "--tool", "tool0"], input=text,
                         capture_output=True, text=True, check=True)
    m = kvs.Model.from_urdf(MODELS / "m16ib.urdf", tool="tool0")
    for row, line in zip(states, out.stdout.splitlines()):
        res = json.loads(line)
        q, v, a = row[:6], row[6:12], row[12:]
        np.testing.assert_allclose(m.rnea(q, v, a, friction=False), res["rnea"], rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m.mass_matrix(q), np.reshape(res["crba"], (6, 6)), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m.coriolis(q, v), np.reshape(res["coriolis"], (6, 6)), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m.jacobian(q), np.reshape(res["jacobian"], (6, 6)), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m.fk(q)[:3], np.reshape(res["tool"], (3, 4)), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m.forward_dynamics(q, v, m.rnea(q, v, a)), res["aba"], rtol=1e-10, atol=1e-10)


def test_long_calls_release_the_gil():
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=count)
    th.start()
    time.sleep(0.01)
    t0 = time.perf_counter()
    kvs.sim.run(duration=6.0)
    t1 = time.perf_counter()
    done.set()
    th.join()
    during = [t for t in ticks if t0 < t < t1]
    # With the GIL held, the counting thread could not run at all during the call.
    assert len(during) >= 0.3 * (t1 - t0) / 0.0011, (len(during), t1 - t0)


def _ramp_period(n, dt):
    """A 3-joint period for the planner's tests: the start state, a target ramping away from
    it over the horizon, and a frozen model (mass, Coriolis, gravity)."""
    q0, qd0 = np.array([0.3, 0.5, -0.4]), np.array([0.1, -0.05, 0.2])
    steps = np.arange(1, n + 1)[:, None] * dt
    q_tgt = q0 + np.array([0.02, -0.03, 0.04]) + np.array([0.3, 0.2, -0.1]) * steps
    qd_tgt = np.tile([0.3, 0.2, -0.1], (n, 1))
    mass = np.array([[20.0, 2.0, 1.0], [2.0, 15.0, 3.0], [1.0, 3.0, 8.0]])
    cor = np.array([[0.5, -0.2, 0.1], [0.3, 0.4, -0.1], [0.0, 0.2, 0.3]])
    return q0, qd0, q_tgt, qd_tgt, mass, cor, np.array([0.0, 150.0, 60.0])


def test_optimal_kvs_dense_export_and_kkt():
    # The dense export is the problem solve() solves: with the torque limits binding, kvs's
    # plan meets every row, and the KKT conditions hold for it with nonnegative multipliers
    # found by numpy (least squares on the active rows): an independent optimality check.
    n, dt = 33, 1e-3
    opt = kvs.OptimalKvs(3, kvs.QpConfig(horizon=n))
    q0, qd0, q_tgt, qd_tgt, mass, cor, g = _ramp_period(n, dt)
    seen = set()
    for scale in (0.5, 1e3):
        args = (dt, q0, qd0, q_tgt, qd_tgt, mass, cor, g, [2 * scale] * 3, [480 * scale, 640 * scale, 240 * scale])
        qp = opt.problem(*args)
        plan = opt.solve(*args)
        seen.add(plan["path"])
        H, f, A, lo, up = qp["H"], qp["f"], qp["A"], qp["lower"], qp["upper"]
        assert H.shape == (3 * n, 3 * n) and A.shape == (6 * n, 3 * n) and qp["block"] == 1
        u = plan["acc"].reshape(-1)
        r = A @ u
        assert np.all(r <= up + 1e-9) and np.all(r >= lo - 1e-9)
        at_up, at_lo = np.isclose(r, up, atol=1e-9), np.isclose(r, lo, atol=1e-9)
        act = np.vstack([A[at_up], -A[at_lo]])
        grad = H @ u + f
        if act.shape[0] == 0:
            assert np.abs(grad).max() < 1e-9 * max(1.0, np.abs(f).max())
            continue
        lam, *_ = np.linalg.lstsq(act.T, -grad, rcond=None)
        assert np.abs(act.T @ lam + grad).max() < 1e-8 * np.abs(f).max()
        assert lam.min() > -1e-8 * lam.max()
    # The constrained period is exact on either path that checks the KKT conditions: the warm
    # start (here from the bounds the unconstrained plan breaks) or the polish after Clarabel.
    assert "unconstrained" in seen and len(seen & {"warmstart", "polished"}) == 1, seen
    with pytest.raises(ValueError, match="q_tgt"):
        opt.problem(dt, q0, qd0, q_tgt[:-1], qd_tgt, mass, cor, g, [2.0] * 3, [480.0] * 3)


def test_optimal_kvs_soft_rows_meet_the_exact_penalty_kkt():
    # A soft row on the plan's last position (J1 + 0.3 J2 at least 5 mrad under where the
    # plan without it ends), at a high penalty and at a low one. kvs's plan is checked against
    # the exact penalty's optimality conditions, found by numpy from the dense export: the
    # gradient is balanced by the active hard rows (multipliers ≥ 0) and the soft row, whose
    # multiplier is within [0, w] where the plan keeps it and w where the plan breaks it.
    n, dt = 33, 1e-3
    opt = kvs.OptimalKvs(3, kvs.QpConfig(horizon=n))
    q0, qd0, q_tgt, qd_tgt, mass, cor, grav = _ramp_period(n, dt)
    args = (dt, q0, qd0, q_tgt, qd_tgt, mass, cor, grav, [2.0] * 3, [480.0, 640.0, 240.0])
    free = opt.solve(*args)
    g = np.array([1.0, 0.3, 0.0])
    h = float(g @ free["q"][n]) - 5e-3
    for penalty, keeps in ((1e6, True), (1e-3, False)):
        soft = np.array([[n, *g, h, penalty]])
        plan = opt.solve(*args, soft=soft)
        qp = opt.problem(*args, soft=soft)
        assert qp["soft_A"].shape == (1, 3 * n) and qp["soft_weight"][0] > 0
        u = plan["acc"].reshape(-1)
        value = float(qp["soft_A"][0] @ u)
        # The export's soft row is the plan's g·q(N) − h, in the rows' units.
        assert (value - qp["soft_upper"][0] > 1e-9) == (not keeps)
        assert np.isclose(plan["soft_excess"], max(0.0, float(g @ plan["q"][n]) - h), atol=1e-12)
        assert (plan["soft_excess"] > 1e-9) == (not keeps)
        H, f, A, lo, up = qp["H"], qp["f"], qp["A"], qp["lower"], qp["upper"]
        r = A @ u
        assert np.all(r <= up + 1e-9) and np.all(r >= lo - 1e-9)
        act = np.vstack([A[np.isclose(r, up, atol=1e-9)], -A[np.isclose(r, lo, atol=1e-9)]])
        w, s = qp["soft_weight"][0], qp["soft_A"][0]
        grad = H @ u + f
        if keeps:
            rows = np.vstack([act, s]) if act.size else s[None, :]
            lam, *_ = np.linalg.lstsq(rows.T, -grad, rcond=None)
            assert np.abs(rows.T @ lam + grad).max() < 1e-8 * np.abs(f).max()
            assert lam[:-1].min(initial=0.0) > -1e-8 * np.abs(lam).max()
            assert -1e-9 * w <= lam[-1] <= w * (1 + 1e-9)
        else:
            grad = grad + w * s
            if act.size:
                lam, *_ = np.linalg.lstsq(act.T, -grad, rcond=None)
                assert np.abs(act.T @ lam + grad).max() < 1e-8 * np.abs(f).max()
                assert lam.min() > -1e-8 * lam.max()
            else:
                assert np.abs(grad).max() < 1e-9 * np.abs(f).max()
    for bad, what in (
        (np.array([[n, *g, h]]), "soft"),
        (np.array([[0, *g, h, 1.0]]), "end"),
        (np.array([[n + 0.5, *g, h, 1.0]]), "end"),
        (np.array([[n, 0.0, 0.0, 0.0, h, 1.0]]), "penalty"),
        (np.array([[n, *g, h, 0.0]]), "penalty"),
        (np.array([[n, *g, np.nan, 1.0]]), "soft"),
    ):
        with pytest.raises(ValueError, match=what):
            opt.solve(*args, soft=bad)
