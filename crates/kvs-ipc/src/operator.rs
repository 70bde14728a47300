//! The operator's side: engage, disengage or reset a running controller, and read its status.
//! `kvs-controller ctl …` and Python's `kvs.ipc.Operator` are thin wrappers of these.

use std::time::{Duration, Instant};

use crate::msg::{ControllerStatus, Header, Operation, OperatorCommand};
use crate::{monotonic_ns, node, IpcError, Names, Ports, Receiver, Sender};

/// A connection to the operator service of one robot.
pub struct Operator {
    // The node owns the ports' resources: declared last, dropped last.
    sender: Sender<OperatorCommand>,
    status: Receiver<ControllerStatus>,
    _node: iceoryx2::node::Node<crate::Svc>,
}

impl Operator {
    /// Connects to `<prefix>/operator` and `<prefix>/status`.
    pub fn connect(prefix: &str) -> Result<Self, IpcError> {
        let names = Names::new(prefix)?;
        let n = node(&format!("kvs-operator-{}", std::process::id()))?;
        let (sender, status) = {
            let ports = Ports::new(&n, names);
            (
                ports.sender::<OperatorCommand>("operator", 0)?,
                ports.receiver::<ControllerStatus>("status")?,
            )
        };
        Ok(Self {
            sender,
            status,
            _node: n,
        })
    }

    /// Sends `op`, stamped now.
    pub fn send(&mut self, op: Operation) -> Result<(), IpcError> {
        self.sender.send(OperatorCommand {
            header: Header {
                stamp_ns: monotonic_ns(),
                ..Default::default()
            },
            operation: op.code(),
            reserved: 0,
        })?;
        Ok(())
    }

    /// The newest status the controller published within `timeout`, if any.
    pub fn status(&self, timeout: Duration) -> Result<Option<ControllerStatus>, IpcError> {
        let until = Instant::now() + timeout;
        let mut last = None;
        loop {
            while let Some(s) = self.status.try_recv()? {
                last = Some(s);
            }
            if last.is_some() || Instant::now() >= until {
                return Ok(last);
            }
            self.status.wait(
                until
                    .saturating_duration_since(Instant::now())
                    .min(Duration::from_millis(10)),
            )?;
        }
    }
}
