//! One controller per robot: the command service takes one publisher, and a second is refused
//! with an error naming who is there; once the first is gone, a new one starts.

use kvs_ipc::msg::ControlCommand;
use kvs_ipc::{node, IpcError, Names, Ports};

#[test]
fn a_second_command_publisher_is_refused_and_the_first_can_be_replaced() {
    let prefix = format!("kvs/test-exclusive-{}", std::process::id());
    let a = node("kvs-controller-first").unwrap();
    let pa = Ports::new(&a, Names::new(&prefix).unwrap());
    let first = pa.exclusive_sender::<ControlCommand>("command", 0).unwrap();
    let b = node("kvs-controller-second").unwrap();
    let pb = Ports::new(&b, Names::new(&prefix).unwrap());
    match pb.exclusive_sender::<ControlCommand>("command", 0) {
        Err(IpcError::Busy(m)) => {
            assert!(
                m.contains("command") && m.contains("kvs-controller-first"),
                "{m}"
            );
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a second controller was let in"),
    }
    drop(first);
    assert!(pb.exclusive_sender::<ControlCommand>("command", 0).is_ok());
}
