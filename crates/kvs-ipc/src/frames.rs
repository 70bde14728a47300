//! Camera frames over shared memory (`<prefix>/frames`): the camera (or `kvs-robot-sim
//! --vision rendered`) writes each frame straight into an iceoryx2 sample (zero copy: the
//! detector reads the pixels where the camera wrote them), the vision process (`kvs-vision`)
//! reads the newest one.
//!
//! - **Format**: 8-bit grey (`mono8`), row-major, `width × height` bytes, no padding; the
//!   [`FrameHeader`] (iceoryx2's user header) carries the size, the capture time and the
//!   exposure. The service's largest frame is fixed when it is created ([`FRAME_BYTES`]
//!   by default, 640×480); a larger one is refused, not reallocated.
//! - **Memory is bounded**: each subscriber holds at most [`FRAME_BUFFER`] frames (the oldest
//!   is overwritten), no history is kept, and [`FrameReceiver::latest`] takes the newest and
//!   releases the rest — a slow detector drops frames (counted), it never queues them.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::msg::Header;
use crate::{monotonic_ns, tr, IpcError, Ports, Svc};

/// The largest frame a frame service carries by default: 640×480 `mono8`.
pub const FRAME_BYTES: usize = 640 * 480;

/// Frames each subscriber may hold before the oldest is overwritten.
pub const FRAME_BUFFER: usize = 2;

/// The pixel format on the wire: 8-bit grey.
pub const FORMAT_MONO8: u32 = 0;

/// What precedes the pixels of a frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("kvs::FrameHeader")]
pub struct FrameHeader {
    /// Header; `stamp_ns` is the middle of the exposure (ns, monotonic).
    pub header: Header,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// [`FORMAT_MONO8`].
    pub format: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Exposure time (ns).
    pub exposure_ns: u64,
}

/// The camera's side: frames written into shared memory.
pub struct FrameSender {
    publisher: Publisher<Svc, [u8], FrameHeader>,
    notifier: Notifier<Svc>,
    seq: u64,
    source: u32,
}

/// The vision process's side.
pub struct FrameReceiver {
    subscriber: Subscriber<Svc, [u8], FrameHeader>,
    listener: Listener<Svc>,
    /// Frames released unread because a newer one was there.
    pub skipped: u64,
    /// Frames taken.
    pub taken: u64,
}

impl Ports<'_> {
    fn frame_service(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], FrameHeader>,
        IpcError,
    > {
        let name = self.names().service("frames");
        let sn: ServiceName = name.as_str().try_into().map_err(tr("service name"))?;
        self.node()
            .service_builder(&sn)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .enable_safe_overflow(true)
            .history_size(0)
            .subscriber_max_buffer_size(FRAME_BUFFER)
            // `latest` holds the newest while it takes the next: two at once.
            .subscriber_max_borrowed_samples(2)
            .max_publishers(1)
            .max_subscribers(4)
            .max_nodes(8)
            .open_or_create()
            .map_err(tr("open_or_create frame service"))
    }

    /// The camera's sender on `<prefix>/frames`, for frames of at most `max_bytes` pixels.
    pub fn frame_sender(&self, max_bytes: usize, source: u32) -> Result<FrameSender, IpcError> {
        let publisher = self
            .frame_service()?
            .publisher_builder()
            .initial_max_slice_len(max_bytes)
            .max_loaned_samples(1)
            .create()
            .map_err(tr("create frame publisher"))?;
        let notifier = self
            .event("frames")?
            .notifier_builder()
            .create()
            .map_err(tr("create notifier"))?;
        Ok(FrameSender {
            publisher,
            notifier,
            seq: 0,
            source,
        })
    }

    /// The vision process's receiver on `<prefix>/frames`.
    pub fn frame_receiver(&self) -> Result<FrameReceiver, IpcError> {
        let subscriber = self
            .frame_service()?
            .subscriber_builder()
            .create()
            .map_err(tr("create frame subscriber"))?;
        let listener = self
            .event("frames")?
            .listener_builder()
            .create()
            .map_err(tr("create listener"))?;
        Ok(FrameReceiver {
            subscriber,
            listener,
            skipped: 0,
            taken: 0,
        })
    }
}

impl FrameSender {
    /// Loans a `width × height` frame in shared memory, lets `fill` write its pixels, stamps
    /// it (capture time `stamp_ns`, exposure `exposure_ns`) and publishes it. Returns the
    /// sequence number. A frame larger than the service's is an error (nothing is sent).
    pub fn send_with(
        &mut self,
        width: u32,
        height: u32,
        stamp_ns: u64,
        exposure_ns: u64,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<u64, IpcError> {
        let n = width as usize * height as usize;
        if n == 0 || n > self.publisher.initial_max_slice_len() {
            return Err(IpcError::Config(format!(
                "frame {width}×{height} does not fit the frame service's {} bytes",
                self.publisher.initial_max_slice_len()
            )));
        }
        let mut sample = self.publisher.loan_slice(n).map_err(tr("loan frame"))?;
        fill(sample.payload_mut());
        self.seq += 1;
        *sample.user_header_mut() = FrameHeader {
            header: Header {
                seq: self.seq,
                stamp_ns,
                send_ns: monotonic_ns(),
                source: self.source,
                reserved: 0,
            },
            width,
            height,
            format: FORMAT_MONO8,
            reserved: 0,
            exposure_ns,
        };
        sample.send().map_err(tr("send frame"))?;
        self.notifier.notify().map_err(tr("notify"))?;
        Ok(self.seq)
    }
}

impl FrameReceiver {
    /// The newest frame waiting, read in place by `read` (header, pixels); the older ones are
    /// released unread and counted in [`Self::skipped`]. `None` if none waits. A frame whose
    /// header does not match its size or format is released and skipped.
    pub fn latest<R>(
        &mut self,
        read: impl FnOnce(&FrameHeader, &[u8]) -> R,
    ) -> Result<Option<R>, IpcError> {
        let mut newest = None;
        while let Some(s) = self.subscriber.receive().map_err(tr("receive frame"))? {
            if newest.replace(s).is_some() {
                self.skipped += 1;
            }
        }
        let Some(s) = newest else {
            return Ok(None);
        };
        let h = *s.user_header();
        if h.format != FORMAT_MONO8 || h.width as usize * h.height as usize != s.payload().len() {
            self.skipped += 1;
            return Ok(None);
        }
        self.taken += 1;
        Ok(Some(read(&h, s.payload())))
    }

    /// Blocks until a frame is announced or `timeout` passes (clears the announcements); a
    /// signal interrupting the wait returns `false` ([`crate::Receiver::wait`]).
    pub fn wait(&self, timeout: core::time::Duration) -> Result<bool, IpcError> {
        crate::listen(&self.listener, timeout)
    }
}
