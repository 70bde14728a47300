//! Shared-memory transport for kvs on [iceoryx2], and the standalone controller process.
//!
//! - [`msg`]: the `#[repr(C)]`, fixed-size, zero-copy payloads with stable type names —
//!   [`msg::JointState`], [`msg::VisionMeasurement`], [`msg::ControlCommand`],
//!   [`msg::ControllerStatus`] — each with a [`msg::Header`] (sequence number, capture and send
//!   time on the monotonic clock, source id).
//! - [`Names`]: the service names under a configurable prefix (`kvs/<robot>/…`), so several
//!   robots and test runs coexist on one machine.
//! - [`Ports`]: opening the services with one set of QoS settings, after removing what dead
//!   processes left behind (so a restarted controller reconnects without manual clean-up).
//! - [`SeqTracker`]: sequence gaps and reordering, counted; stale or out-of-order messages are
//!   never applied.
//! - [`process`]: the `kvs-controller` loop (driven by joint-state arrivals, with a deadline
//!   guard), its TOML configuration, and the MCAP logging thread fed by a bounded lock-free queue.
//! - [`robot`]: the simulated robot and camera speaking the same services (`kvs-robot-sim`).
//! - [`frames`]: camera frames in shared memory, zero copy, for a vision process
//!   (`kvs-vision`) between the camera and the controller.
//! - [`vision`]: that process: frames in, AprilTag detections out as measurements.
//!
//! [iceoryx2]: https://iceoryx.io

pub mod frames;
pub mod log;
pub mod msg;
pub mod operator;
pub mod planner;
pub mod process;
pub mod realtime;
pub mod robot;
pub mod tick;
pub mod vision;

use core::fmt;
use core::time::Duration;

use iceoryx2::node::NodeState;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The iceoryx2 service flavour kvs uses (inter-process, shared memory).
pub type Svc = ipc::Service;

/// Nanoseconds on the monotonic clock (`CLOCK_MONOTONIC`), the time base every header uses; the
/// same in every process on the machine.
pub fn monotonic_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// [`monotonic_ns`] in seconds.
pub fn monotonic_s() -> f64 {
    monotonic_ns() as f64 * 1e-9
}

/// Pins the calling thread to CPU `cpu` (Linux `sched_setaffinity`), so a spinning controller
/// and a spinning robot driver do not share a core (`docs/results.md`, controller process).
pub fn pin_to_cpu(cpu: usize) -> Result<(), IpcError> {
    let mut set = rustix::thread::CpuSet::new();
    set.set(cpu);
    rustix::thread::sched_setaffinity(None, &set)
        .map_err(|e| IpcError::Config(format!("cannot pin to CPU {cpu}: {e}")))
}

/// Errors of the transport and the processes.
#[derive(Debug, Clone, PartialEq)]
pub enum IpcError {
    /// A service name is not valid.
    Name(String),
    /// iceoryx2 failed (creating a node, a service or a port, sending, receiving).
    Transport(String),
    /// A configuration value is out of range or missing.
    Config(String),
    /// An I/O error (config file, log file).
    Io(String),
    /// A service that takes one publisher already has one (e.g. a second controller on a
    /// robot's command service).
    Busy(String),
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IpcError::Name(m) => write!(f, "service name: {m}"),
            IpcError::Transport(m) => write!(f, "iceoryx2: {m}"),
            IpcError::Config(m) => write!(f, "config: {m}"),
            IpcError::Io(m) => write!(f, "io: {m}"),
            IpcError::Busy(m) => write!(f, "busy: {m}"),
        }
    }
}

impl std::error::Error for IpcError {}

/// Waits on `listener` up to `timeout`: whether a notification came; an interrupting signal is
/// "no notification" (see [`Receiver::wait`]).
pub(crate) fn listen(listener: &Listener<Svc>, timeout: Duration) -> Result<bool, IpcError> {
    use iceoryx2::port::listener::ListenerWaitError;
    match listener.timed_wait(|_| {}, timeout) {
        Ok(n) => Ok(n > 0),
        Err(ListenerWaitError::InterruptSignal) => Ok(false),
        Err(e) => Err(IpcError::Transport(format!("wait: {e:?}"))),
    }
}

pub(crate) fn tr<E: fmt::Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::Transport(format!("{what}: {e:?}"))
}

/// The service names of one robot: `<prefix>/joint_state`, `<prefix>/vision`,
/// `<prefix>/command`, `<prefix>/status`, and the events that wake the receivers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Names {
    prefix: String,
}

impl Names {
    /// Names under `prefix` (e.g. `kvs/m16ib`); slashes separate levels. Rejects an empty
    /// prefix and whitespace.
    pub fn new(prefix: &str) -> Result<Self, IpcError> {
        let p = prefix.trim_end_matches('/');
        if p.is_empty() || p.chars().any(char::is_whitespace) {
            return Err(IpcError::Name(format!(
                "prefix {prefix:?} must be non-empty and without whitespace"
            )));
        }
        Ok(Self {
            prefix: p.to_owned(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// `<prefix>/<leaf>`.
    pub fn service(&self, leaf: &str) -> String {
        format!("{}/{leaf}", self.prefix)
    }
}

/// Removes the shared-memory resources of nodes whose process died (a killed controller or
/// robot), so services can be reopened cleanly. Returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes() -> usize {
    quiet_iceoryx2();
    let mut n = 0;
    let _ = Node::<Svc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                n += 1;
            }
        }
        CallbackProgression::Continue
    });
    n
}

/// Creates this process's node (after [`cleanup_dead_nodes`]). Signal handling is left to the
/// caller (the processes install their own SIGINT/SIGTERM flag).
pub fn node(name: &str) -> Result<Node<Svc>, IpcError> {
    cleanup_dead_nodes();
    let node_name = NodeName::new(name).map_err(tr("node name"))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(tr("create node"))
}

/// iceoryx2 logs at warning level by default, and warns on every start that it loaded no
/// config file (kvs uses its defaults on purpose): errors only, unless `IOX2_LOG_LEVEL` asks
/// for more. Once per process.
fn quiet_iceoryx2() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// The command service's leaf: one publisher only.
pub const COMMAND: &str = "command";

/// Opens (or creates) the services of one robot with fixed QoS: every subscriber buffer holds
/// the last 8 samples (oldest overwritten), no history, up to 4 publishers and 8 subscribers.
pub struct Ports<'a> {
    node: &'a Node<Svc>,
    names: Names,
}

/// A publisher with the notifier that wakes its subscribers.
pub struct Sender<T: msg::Payload> {
    publisher: Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    seq: u64,
    source: u32,
}

/// A subscriber with the listener its publisher notifies.
pub struct Receiver<T: msg::Payload> {
    subscriber: Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
}

impl<'a> Ports<'a> {
    /// Ports of `node` under `names`.
    pub fn new(node: &'a Node<Svc>, names: Names) -> Self {
        Self { node, names }
    }

    /// The names.
    pub fn names(&self) -> &Names {
        &self.names
    }

    /// The node the ports belong to.
    pub(crate) fn node(&self) -> &Node<Svc> {
        self.node
    }

    fn pubsub<T: msg::Payload>(
        &self,
        leaf: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError>
    {
        let name = self.names.service(leaf);
        let sn: ServiceName = name.as_str().try_into().map_err(tr("service name"))?;
        self.node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .history_size(0)
            .subscriber_max_buffer_size(8)
            // The command service takes its one controller only: iceoryx2 refuses a second
            // publisher (another controller, or anyone else's process), atomically.
            .max_publishers(if leaf == COMMAND { 1 } else { 4 })
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(tr("open_or_create publish-subscribe service"))
    }

    /// The event service that wakes `<prefix>/<leaf>`'s receivers.
    pub(crate) fn event(
        &self,
        leaf: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let name = self.names.service(&format!("{leaf}/ready"));
        let sn: ServiceName = name.as_str().try_into().map_err(tr("service name"))?;
        self.node
            .service_builder(&sn)
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(tr("open_or_create event service"))
    }

    /// A sender on `<prefix>/<leaf>` with source id `source`.
    pub fn sender<T: msg::Payload>(&self, leaf: &str, source: u32) -> Result<Sender<T>, IpcError> {
        self.sender_on(&self.pubsub::<T>(leaf)?, leaf, source)
    }

    /// A publisher on an opened service, with its notifier.
    fn sender_on<T: msg::Payload>(
        &self,
        factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>,
        leaf: &str,
        source: u32,
    ) -> Result<Sender<T>, IpcError> {
        let publisher = factory.publisher_builder().create().map_err(|e| {
            use iceoryx2::port::publisher::PublisherCreateError;
            match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => IpcError::Busy(format!(
                    "{} takes {} publisher(s) and has them: another process publishes here",
                    self.names.service(leaf),
                    if leaf == COMMAND { 1 } else { 4 }
                )),
                e => IpcError::Transport(format!("create publisher: {e:?}")),
            }
        })?;
        let notifier = self
            .event(leaf)?
            .notifier_builder()
            .create()
            .map_err(tr("create notifier"))?;
        Ok(Sender {
            publisher,
            notifier,
            seq: 0,
            source,
        })
    }

    /// A sender on `<prefix>/<leaf>` that must be the service's only publisher: fails with
    /// [`IpcError::Busy`] while another (live) one exists, e.g. a second controller started on
    /// a robot's command service. Publishers of dead processes are cleaned up when the node is
    /// created ([`node`]), so a restart after a crash is not refused.
    pub fn exclusive_sender<T: msg::Payload>(
        &self,
        leaf: &str,
        source: u32,
    ) -> Result<Sender<T>, IpcError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        let factory = self.pubsub::<T>(leaf)?;
        let n = factory.dynamic_config().number_of_publishers();
        if n > 0 {
            let mut others = Vec::new();
            // The names are for the message only: if listing fails, the refusal stands.
            let _ = factory.nodes(|state| {
                if let NodeState::Alive(view) = state {
                    if let Some(d) = iceoryx2::node::NodeView::details(&view) {
                        others.push(d.name().as_str().to_owned());
                    }
                }
                CallbackProgression::Continue
            });
            return Err(IpcError::Busy(format!(
                "{} already has {n} publisher(s) (nodes on the service: {}): another controller \
                 drives this robot; stop it first",
                self.names.service(leaf),
                others.join(", ")
            )));
        }
        self.sender_on(&factory, leaf, source)
    }

    /// A receiver on `<prefix>/<leaf>`.
    pub fn receiver<T: msg::Payload>(&self, leaf: &str) -> Result<Receiver<T>, IpcError> {
        let subscriber = self
            .pubsub::<T>(leaf)?
            .subscriber_builder()
            .create()
            .map_err(tr("create subscriber"))?;
        let listener = self
            .event(leaf)?
            .listener_builder()
            .create()
            .map_err(tr("create listener"))?;
        Ok(Receiver {
            subscriber,
            listener,
        })
    }
}

impl<T: msg::Payload> Sender<T> {
    /// Stamps `value`'s header (next sequence number, this sender's source id, send time now;
    /// the capture time is the caller's) and publishes it, then wakes the receivers. Returns
    /// the sequence number used.
    pub fn send(&mut self, mut value: T) -> Result<u64, IpcError> {
        self.seq += 1;
        let h = value.header_mut();
        h.seq = self.seq;
        h.source = self.source;
        h.send_ns = monotonic_ns();
        self.publisher.send_copy(value).map_err(tr("send"))?;
        self.notifier.notify().map_err(tr("notify"))?;
        Ok(self.seq)
    }

    /// The last sequence number sent (0 before the first).
    pub fn last_seq(&self) -> u64 {
        self.seq
    }
}

impl<T: msg::Payload> Receiver<T> {
    /// The next received sample, if any (oldest first).
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self.try_recv_with_origin()?.map(|(t, _)| t))
    }

    /// [`Self::try_recv`] with the id of the publisher that wrote the sample (iceoryx2's,
    /// unique per publisher port): two writers on one source id tell apart by it.
    pub fn try_recv_with_origin(&self) -> Result<Option<(T, u128)>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(tr("receive"))?
            .map(|s| (*s, s.origin().value())))
    }

    /// Blocks until notified or `timeout` passes; clears pending notifications. Returns whether a
    /// notification arrived. A signal (SIGINT, SIGTERM) interrupting the wait returns `false`:
    /// the caller's stop flag decides, so a stop request ends the loop cleanly.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        listen(&self.listener, timeout)
    }

    /// Clears pending notifications without blocking.
    pub fn clear(&self) -> Result<(), IpcError> {
        self.listener.try_wait(|_| {}).map_err(tr("try_wait"))?;
        Ok(())
    }
}

/// Counts sequence gaps and reordering of one stream; a sample is applied only if it is newer
/// than every sample before it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<u64>,
    /// A forward jump beyond [`SeqTracker::MAX_JUMP`] waiting to be confirmed: the sequence
    /// number it reached and how many samples followed it in order.
    jump: Option<(u64, u32)>,
    /// Sequence numbers skipped (lost or overwritten samples).
    pub gaps: u64,
    /// Samples that arrived with a sequence number not above the last applied one (dropped).
    pub reordered: u64,
    /// Samples dropped as an unconfirmed jump of the sequence number.
    pub jumps: u64,
    /// Samples accepted.
    pub accepted: u64,
}

impl SeqTracker {
    /// The largest forward step of the sequence number taken at once: 1000 samples lost (a
    /// second of a 1 kHz joint stream, 16 s of a 60 Hz camera). A larger jump — one message
    /// with a huge number would otherwise make every later one look old and blind the stream —
    /// is taken only once [`SeqTracker::CONFIRM`] samples continue from it in order; the old
    /// stream carries on meanwhile.
    pub const MAX_JUMP: u64 = 1000;
    /// Samples in order after a jump that confirm it (a sender really restarted its count).
    pub const CONFIRM: u32 = 3;

    /// Whether a sample with `seq` may be applied; updates the counters. A sender restart (a
    /// jump back to 1) is accepted as a new stream.
    pub fn accept(&mut self, seq: u64) -> bool {
        match self.last {
            Some(last) if seq > last && seq - last <= Self::MAX_JUMP => {
                self.gaps = self.gaps.saturating_add(seq - last - 1);
            }
            Some(last) if seq > last => {
                // Far ahead: a new stream only if it goes on from there.
                let confirmed = match self.jump {
                    Some((at, n)) if seq > at && seq - at <= Self::MAX_JUMP => {
                        self.jump = Some((seq, n + 1));
                        n + 1 >= Self::CONFIRM
                    }
                    _ => {
                        self.jump = Some((seq, 1));
                        false
                    }
                };
                if !confirmed {
                    self.jumps += 1;
                    return false;
                }
                self.jump = None;
            }
            // A restarted sender counts from 1 again: a new stream.
            Some(last) if seq == 1 && last > 1 => {}
            Some(_) => {
                self.reordered += 1;
                return false;
            }
            None => {}
        }
        self.last = Some(seq);
        self.accepted += 1;
        true
    }

    /// The last accepted sequence number.
    pub fn last(&self) -> Option<u64> {
        self.last
    }
}

/// [`SeqTracker`]s for up to [`SourceTrackers::MAX`] senders of one stream, by source id (a
/// camera pipeline and a second one, or a replacement after a restart, count separately).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SourceTrackers {
    /// Per source: id, its tracker, when it was last heard (ns, the caller's clock), and the
    /// publisher that writes it (when the transport says).
    slots: [(u32, SeqTracker, u64, Option<u128>); 4],
    used: usize,
    /// Samples from sources beyond the first `MAX` (dropped).
    pub unknown_sources: u64,
    /// Slots given to a new source after their old one fell silent.
    pub evicted: u64,
    /// Samples refused because a second publisher wrote on a source id whose first one is
    /// alive (a spoof, or two pipelines configured with one id): the first keeps the source.
    pub second_writer: u64,
}

impl SourceTrackers {
    /// Sources tracked.
    pub const MAX: usize = 4;
    /// A source silent this long (ns) gives its slot to a new one when all are taken: a few
    /// stray senders (a test tool, a crashed pipeline's last frames) cannot lock the real
    /// camera out for good.
    pub const STALE_NS: u64 = 1_000_000_000;

    /// Whether a sample from `source` with `seq` may be applied (no clock: slots are never
    /// freed).
    pub fn accept(&mut self, source: u32, seq: u64) -> bool {
        self.accept_at(source, seq, 0)
    }

    /// [`Self::accept`] at `now_ns`: when every slot is taken, the one silent longest gives way
    /// to a new source if it has been silent for [`Self::STALE_NS`].
    pub fn accept_at(&mut self, source: u32, seq: u64, now_ns: u64) -> bool {
        self.accept_from(source, seq, now_ns, None)
    }

    /// [`Self::accept_at`] with the publisher that wrote the sample (`writer`,
    /// [`Receiver::try_recv_with_origin`]): a source id belongs to its first writer while that
    /// writer is heard; another writer's samples on it are refused and counted
    /// ([`Self::second_writer`]). After [`Self::STALE_NS`] of silence the new writer takes the
    /// source over as a new stream (a restarted camera process).
    pub fn accept_from(
        &mut self,
        source: u32,
        seq: u64,
        now_ns: u64,
        writer: Option<u128>,
    ) -> bool {
        if let Some((_, t, last, owner)) = self.slots[..self.used]
            .iter_mut()
            .find(|(s, ..)| *s == source)
        {
            match (*owner, writer) {
                (Some(o), Some(w)) if o != w => {
                    if now_ns.saturating_sub(*last) < Self::STALE_NS {
                        self.second_writer += 1;
                        return false;
                    }
                    *t = SeqTracker::default();
                    *owner = Some(w);
                }
                (None, Some(w)) => *owner = Some(w),
                _ => {}
            }
            let ok = t.accept(seq);
            if ok {
                *last = now_ns;
            }
            return ok;
        }
        let slot = if self.used < Self::MAX {
            self.used += 1;
            self.used - 1
        } else {
            let (i, &(_, _, last, _)) = self
                .slots
                .iter()
                .enumerate()
                .min_by_key(|(_, s)| s.2)
                .expect("MAX > 0");
            if now_ns.saturating_sub(last) < Self::STALE_NS {
                self.unknown_sources += 1;
                return false;
            }
            self.evicted += 1;
            i
        };
        self.slots[slot] = (source, SeqTracker::default(), now_ns, writer);
        self.slots[slot].1.accept(seq)
    }

    fn sum(&self, f: impl Fn(&SeqTracker) -> u64) -> u64 {
        self.slots[..self.used].iter().map(|(_, t, ..)| f(t)).sum()
    }

    /// Gaps over all sources.
    pub fn gaps(&self) -> u64 {
        self.sum(|t| t.gaps)
    }

    /// Reordered or duplicate samples over all sources (plus unknown sources).
    pub fn reordered(&self) -> u64 {
        self.sum(|t| t.reordered) + self.unknown_sources
    }

    /// Accepted samples over all sources.
    pub fn accepted(&self) -> u64 {
        self.sum(|t| t.accepted)
    }
}

#[cfg(test)]
mod tests {
    /// A second publisher on a live source id is refused and counted, the first keeps it; once
    /// the first has been silent for `STALE_NS`, the new one takes the source as a new stream.
    #[test]
    fn a_second_writer_on_one_source_id_is_refused_while_the_first_is_alive() {
        let mut s = super::SourceTrackers::default();
        let ms = 1_000_000;
        assert!(s.accept_from(7, 1, 0, Some(0xA)));
        assert!(s.accept_from(7, 2, 33 * ms, Some(0xA)));
        // The spoof pre-empts the sequence: refused, however new its numbers.
        assert!(!s.accept_from(7, 3, 40 * ms, Some(0xB)));
        assert!(!s.accept_from(7, 100, 41 * ms, Some(0xB)));
        assert!(s.accept_from(7, 3, 66 * ms, Some(0xA)));
        assert_eq!(s.second_writer, 2);
        // The first falls silent for over a second: the second takes over, counting from 1.
        assert!(s.accept_from(7, 1, 66 * ms + super::SourceTrackers::STALE_NS, Some(0xB)));
        assert!(!s.accept_from(7, 4, 1_200 * ms, Some(0xA)));
        assert_eq!(s.second_writer, 3);
        // Without a writer (a caller that does not know it) nothing changes.
        assert!(s.accept_from(7, 2, 1_201 * ms, None));
    }

    #[test]
    fn source_trackers_are_independent() {
        let mut s = super::SourceTrackers::default();
        assert!(s.accept(2, 10));
        assert!(s.accept(7, 1));
        assert!(s.accept(2, 11));
        assert!(!s.accept(2, 11));
        assert!(s.accept(7, 2));
        assert_eq!((s.accepted(), s.reordered(), s.gaps()), (4, 1, 0));
        for src in 10..13 {
            s.accept(src, 1);
        }
        assert_eq!(s.unknown_sources, 1);
    }

    #[test]
    fn stray_sources_give_their_slots_back() {
        let mut s = super::SourceTrackers::default();
        // Four strays at t = 0 s take every slot.
        for src in 100..104 {
            assert!(s.accept_at(src, 1, 0));
        }
        // The camera at 0.5 s: refused (they are not stale yet); at 1.2 s it gets a slot.
        assert!(!s.accept_at(7, 1, 500_000_000));
        assert!(s.accept_at(7, 2, 1_200_000_000));
        assert!(s.accept_at(7, 3, 1_233_000_000));
        assert_eq!((s.evicted, s.unknown_sources), (1, 1));
    }

    use super::*;

    #[test]
    fn one_huge_sequence_number_does_not_blind_the_stream() {
        let mut s = SeqTracker::default();
        for k in 1..=10 {
            assert!(s.accept(k));
        }
        // A forged or corrupted sample far ahead: dropped, the stream goes on.
        assert!(!s.accept(u64::MAX - 5));
        for k in 11..=20 {
            assert!(s.accept(k), "{k}");
        }
        assert_eq!((s.jumps, s.reordered, s.gaps), (1, 0, 0));
        // A sender that really jumped: taken once three samples go on from there in order.
        assert!(!s.accept(50_000));
        assert!(!s.accept(50_001));
        assert!(s.accept(50_002));
        assert!(s.accept(50_003));
        assert!(!s.accept(21), "the old count is now behind");
    }

    #[test]
    fn seq_tracker_counts_gaps_and_reordering() {
        let mut s = SeqTracker::default();
        assert!(s.accept(5));
        assert!(s.accept(6));
        assert!(s.accept(9));
        assert_eq!(s.gaps, 2);
        assert!(!s.accept(8));
        assert!(!s.accept(9));
        assert_eq!(s.reordered, 2);
        assert!(s.accept(1)); // sender restarted
        assert_eq!(s.last(), Some(1));
        assert_eq!(s.accepted, 4);
    }

    #[test]
    fn names_are_prefixed_and_checked() {
        let n = Names::new("kvs/m16ib/").unwrap();
        assert_eq!(n.service("command"), "kvs/m16ib/command");
        assert!(Names::new("").is_err());
        assert!(Names::new("kvs/a b").is_err());
    }
}
