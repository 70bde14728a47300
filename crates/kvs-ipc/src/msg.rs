//! The messages: `#[repr(C)]`, fixed-size, self-contained (no pointers), with stable type names
//! (`kvs::JointState`, ...) so processes built separately — and the Python package — agree on
//! them. Every message starts with a [`Header`]. Times are nanoseconds on the monotonic clock
//! ([`crate::monotonic_ns`]); vectors hold up to [`MAX_JOINTS`] joints, `n` says how many are
//! used.

use iceoryx2::prelude::ZeroCopySend;
pub use kvs_core::controller::Mode;

/// Largest number of joints a message carries.
pub const MAX_JOINTS: usize = 8;

/// The header of every message.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::Header")]
pub struct Header {
    /// Sequence number, per sender, from 1.
    pub seq: u64,
    /// When the data was captured (joint sample, camera exposure) (ns, monotonic).
    pub stamp_ns: u64,
    /// When the message was sent (ns, monotonic).
    pub send_ns: u64,
    /// Sender id (configurable; distinguishes several drivers or cameras).
    pub source: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// A message with a header.
pub trait Payload: ZeroCopySend + Copy + core::fmt::Debug + 'static {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutable.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! payload {
    ($t:ty) => {
        impl Payload for $t {
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

/// Robot driver → controller, once per control period: the measured joint state.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::JointState")]
pub struct JointState {
    /// Header; `stamp_ns` is when the joints were sampled.
    pub header: Header,
    /// Joints used.
    pub n: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Joint positions (rad or m, link side).
    pub q: [f64; MAX_JOINTS],
    /// Joint velocities (rad/s or m/s).
    pub qd: [f64; MAX_JOINTS],
    /// Measured (or applied) joint torques (N·m), if the driver has them (else zeros).
    pub tau: [f64; MAX_JOINTS],
}

/// Vision pipeline → controller: the target pose in the camera frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::VisionMeasurement")]
pub struct VisionMeasurement {
    /// Header; `stamp_ns` is the capture (exposure) time.
    pub header: Header,
    /// Target position in the camera frame (m).
    pub position: [f64; 3],
    /// Target orientation in the camera frame, row-major 3×3 (valid if `has_rotation != 0`).
    pub rotation: [f64; 9],
    /// 1: `rotation` is measured; 0: position only.
    pub has_rotation: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Detection quality in [0, 1] (1: best; informational).
    pub quality: f64,
    /// Position variances (m², camera axes) and orientation variances (rad²), or zeros for
    /// "use the configured noise".
    pub variance: [f64; 6],
}

/// Controller → robot driver, one per joint state: the torque command and the references.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::ControlCommand")]
pub struct ControlCommand {
    /// Header; `stamp_ns` is the `stamp_ns` of the joint state this answers.
    pub header: Header,
    /// Sequence number of the joint state this command answers (0: issued by the deadline
    /// guard without a new joint state).
    pub answers: u64,
    /// Joints used.
    pub n: u32,
    /// Controller mode: see [`mode_code`].
    pub mode: u32,
    /// Torque command (N·m, link side), within the limits.
    pub tau: [f64; MAX_JOINTS],
    /// Position reference (rad).
    pub q_d: [f64; MAX_JOINTS],
    /// Velocity reference (rad/s).
    pub qd_d: [f64; MAX_JOINTS],
    /// Acceleration reference (rad/s²).
    pub qdd_d: [f64; MAX_JOINTS],
}

/// The controller's mode on the wire: 0 idle, 1 approach, 2 track, 3 hold, 4 safe stop.
pub fn mode_code(m: Mode) -> u32 {
    match m {
        Mode::Idle => 0,
        Mode::Approach => 1,
        Mode::Track => 2,
        Mode::Hold => 3,
        Mode::SafeStop => 4,
    }
}

/// The mode a wire value stands for (unknown values read as `SafeStop`).
pub fn mode_from_code(v: u32) -> Mode {
    match v {
        0 => Mode::Idle,
        1 => Mode::Approach,
        2 => Mode::Track,
        3 => Mode::Hold,
        _ => Mode::SafeStop,
    }
}

/// Controller → anyone (monitoring, Python), once per tick: the telemetry.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::ControllerStatus")]
pub struct ControllerStatus {
    /// Header; `stamp_ns` is the tick time.
    pub header: Header,
    /// Controller mode: see [`mode_code`].
    pub mode: u32,
    /// How many joints were clipped at their torque limit this tick (a count, not a mask).
    pub joints_clipped: u32,
    /// Estimator status: 0 uninitialized, 1 tracking, 2 coasting, 3 lost.
    pub estimator: u32,
    /// 1 if a shutdown was requested and this is the final status.
    pub final_status: u32,
    /// Estimated target − tool position (m, base frame).
    pub position_error: [f64; 3],
    /// Estimated orientation error (rad).
    pub orientation_error: f64,
    /// Largest requested |τ|/τ_max this tick.
    pub peak_torque_ratio: f64,
    /// Time since the last fused camera capture (s).
    pub staleness: f64,
    /// Time the tick's computation took (ns).
    pub tick_ns: u64,
    /// Ticks so far.
    pub ticks: u64,
    /// Joint-state sequence gaps so far.
    pub joint_gaps: u64,
    /// Joint states dropped as reordered or duplicate.
    pub joint_reordered: u64,
    /// Ticks issued by the deadline guard (no joint state in time).
    pub deadline_ticks: u64,
    /// Vision sequence gaps.
    pub vision_gaps: u64,
    /// Vision measurements dropped as reordered or duplicate.
    pub vision_reordered: u64,
    /// Vision measurements refused because a second publisher wrote on a source id whose
    /// first publisher is alive (a spoof, or two pipelines on one id).
    pub vision_second_writer: u64,
    /// Vision measurements accepted (passed to the estimator), all sources.
    pub vision_accepted: u64,
    /// Log records dropped because the logging queue was full.
    pub log_dropped: u64,
    /// Ticks whose joint data the controller rejected (stale, non-finite, backwards,
    /// implausible).
    pub bad_joint_ticks: u64,
    /// Vision measurements the estimator fused so far (of those accepted by the transport).
    pub vision_fused: u64,
    /// Vision measurements the estimator rejected, by reason: non-finite, future, duplicate,
    /// out of order, too old, outlier, bad rotation, out of range.
    pub vision_rejected: [u64; 8],
    /// Ticks whose computation took longer than the budget (`[realtime] budget`).
    pub overruns: u64,
    /// The fault that safe-stopped the controller this tick: 0 none, 1 stale joints, 2
    /// non-finite joints, 3 time backwards, 4 implausible joints, 5 non-finite torque.
    pub fault: u32,
    /// Reserved (zero).
    pub reserved: u32,
}

/// The wire code of a fault (see [`ControllerStatus::fault`]).
pub fn fault_code(f: Option<kvs_core::Fault>) -> u32 {
    use kvs_core::Fault;
    match f {
        None => 0,
        Some(Fault::StaleJoints) => 1,
        Some(Fault::NonFiniteJoints) => 2,
        Some(Fault::TimeBackwards) => 3,
        Some(Fault::ImplausibleJoints) => 4,
        Some(Fault::NonFiniteTorque) => 5,
    }
}

/// Operator → controller: engage, disengage, or reset after a safe stop. A human decides when
/// the robot may move; the controller never resumes by itself after a fault.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::OperatorCommand")]
pub struct OperatorCommand {
    /// Header (`stamp_ns`: when the operator asked).
    pub header: Header,
    /// What: see [`Operation`] and [`Operation::code`].
    pub operation: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// What an operator can ask of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Operation {
    /// Start (or resume) pursuing the target; also clears a latched safe stop
    /// ([`kvs_core::Controller::engage`]).
    Engage,
    /// Stop pursuing and hold ([`kvs_core::Controller::disengage`]).
    Disengage,
    /// Forget the estimate, the references and the mode; disengaged afterwards
    /// ([`kvs_core::Controller::reset`]).
    Reset,
}

impl Operation {
    /// The wire code (1, 2, 3).
    pub fn code(self) -> u32 {
        match self {
            Operation::Engage => 1,
            Operation::Disengage => 2,
            Operation::Reset => 3,
        }
    }

    /// The operation a wire code stands for (`None` for an unknown code).
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Operation::Engage),
            2 => Some(Operation::Disengage),
            3 => Some(Operation::Reset),
            _ => None,
        }
    }

    /// By name: `engage`, `disengage`, `reset`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "engage" => Some(Operation::Engage),
            "disengage" => Some(Operation::Disengage),
            "reset" => Some(Operation::Reset),
            _ => None,
        }
    }
}

payload!(OperatorCommand);
payload!(JointState);
payload!(VisionMeasurement);
payload!(ControlCommand);
payload!(ControllerStatus);
