//! The frame service: a slow reader takes the newest frame and the older ones are released
//! unread and counted (never queued without bound); a frame larger than the service's is
//! refused with an error, nothing sent.

use kvs_ipc::{node, IpcError, Names, Ports};

#[test]
fn a_slow_reader_gets_the_newest_frame_and_an_oversized_one_is_refused() {
    let prefix = format!("kvs/test-frames-{}", std::process::id());
    let n = node("kvs-test-frames").unwrap();
    let ports = Ports::new(&n, Names::new(&prefix).unwrap());
    let mut rx = ports.frame_receiver().unwrap();
    let mut tx = ports.frame_sender(64 * 48, 5).unwrap();
    assert!(rx.latest(|_, _| ()).unwrap().is_none());
    // Five frames while the reader is busy: it holds at most FRAME_BUFFER of them.
    for k in 1..=5u8 {
        tx.send_with(64, 48, 1000 + k as u64, 4_000_000, |px| px.fill(k))
            .unwrap();
    }
    let (h, first) = rx.latest(|h, px| (*h, px[0])).unwrap().expect("a frame");
    assert_eq!((h.header.seq, h.header.stamp_ns, first), (5, 1005, 5));
    assert_eq!((h.width, h.height, h.exposure_ns), (64, 48, 4_000_000));
    assert_eq!(rx.taken, 1);
    assert!(
        rx.skipped >= 1,
        "older frames released unread: {}",
        rx.skipped
    );
    assert!(
        rx.latest(|_, _| ()).unwrap().is_none(),
        "nothing queued behind it"
    );
    match tx.send_with(640, 480, 0, 0, |_| panic!("not loaned")) {
        Err(IpcError::Config(m)) => assert!(m.contains("does not fit"), "{m}"),
        other => panic!("{other:?}"),
    }
    assert!(tx.send_with(0, 48, 0, 0, |_| ()).is_err());
    // A second camera on the same frame service is refused (one publisher).
    assert!(ports.frame_sender(64 * 48, 6).is_err());
}
