//! The estimator's history of the last measurements that reached its gate, which lets a late one
//! (from another camera, with another latency) be fused in its place.

use super::{State, TargetEstimator};
use crate::vsdc::{BaseObservation, Counters, Event, Rejection};

// Fusing in capture order when measurements arrive out of it: the estimator keeps its whole
// state ([`State`]: filter, hypothesis bank, refit, outlier counts, sources, counters) before
// each of the last measurements that reached the gate — fused, started the filter, or gated
// out — so one that belongs before some of them is fused in its place: restore the state before
// the first one after it, fuse the late one, and give the later ones again to the same code
// path. Fused this way, the estimate is the one that fusing in order gives, for every motion
// model and gate (a later measurement gated out on arrival may pass once the late one is in).
//
// The order is the capture time, and for equal capture times (hardware-synchronised cameras)
// the source id: both arrival orders of two such frames give one answer.

/// How many measurements back a late one can be put in its place.
pub(crate) const REORDER_DEPTH: usize = 6;

/// The order measurements are fused in: capture time, then source.
pub(super) fn precedes(a: &BaseObservation, b: &BaseObservation) -> bool {
    a.capture_time < b.capture_time || (a.capture_time == b.capture_time && a.source < b.source)
}

/// A measurement that reached the gate and the state before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Record {
    before: State,
    pub(in crate::vsdc) obs: BaseObservation,
    /// Fused (or started the filter), not gated out.
    fused: bool,
    /// What it counted.
    counted: Counters,
}

/// The last measurements that reached the gate, oldest first: a ring of [`REORDER_DEPTH`]
/// records, so a push moves none of the others. Two histories are equal when they hold the
/// same records in the same order, wherever the ring keeps them.
#[derive(Clone, Copy, Debug)]
pub(in crate::vsdc) struct History {
    items: [Option<Record>; REORDER_DEPTH],
    /// The oldest record's slot.
    head: usize,
    len: usize,
    /// The last record that left the window: a late measurement before it cannot be placed.
    floor: Option<BaseObservation>,
}

impl Default for History {
    fn default() -> Self {
        Self {
            items: [None; REORDER_DEPTH],
            head: 0,
            len: 0,
            floor: None,
        }
    }
}

impl PartialEq for History {
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && self.floor == other.floor && self.records().eq(other.records())
    }
}

impl History {
    /// The slot of record `i` (0: the oldest).
    fn slot(&self, i: usize) -> usize {
        (self.head + i) % REORDER_DEPTH
    }

    /// Appends `r`, the oldest leaving the window when it is full.
    fn push(&mut self, r: Record) {
        if self.len == REORDER_DEPTH {
            self.floor = self.items[self.head].map(|f| f.obs);
            self.head = self.slot(1);
            self.len -= 1;
        }
        let s = self.slot(self.len);
        self.items[s] = Some(r);
        self.len += 1;
    }

    fn records(&self) -> impl Iterator<Item = &Record> {
        (0..self.len).filter_map(move |i| self.items[self.slot(i)].as_ref())
    }

    /// The last measurement that reached the gate.
    pub(super) fn last(&self) -> Option<&BaseObservation> {
        self.records().last().map(|r| &r.obs)
    }
}

impl TargetEstimator {
    /// Gives `obs` to the filter, counts what happened, and remembers it, with the state before
    /// it, when it reached the gate (was fused, started the filter, or was gated out).
    pub(super) fn fuse_recorded(&mut self, obs: &BaseObservation) -> Event {
        let (before, counted_before) = (self.st, self.counters);
        let ev = self.update_inner(obs);
        if let Event::Rejected(r) = ev {
            self.counters.reject(r);
        }
        let reached_gate = match ev {
            Event::Fused | Event::Initialized => Some(true),
            Event::Rejected(Rejection::Outlier) => Some(false),
            _ => None,
        };
        if let Some(fused) = reached_gate {
            self.history.push(Record {
                before,
                obs: *obs,
                fused,
                counted: self.counters.since(&counted_before),
            });
        }
        ev
    }

    /// A measurement that belongs before the last one that reached the gate: fused in its place
    /// when the history reaches back to it (`None` otherwise: the caller screens it as out of
    /// order or a duplicate). The counters end as fusing in order leaves them.
    pub(super) fn fuse_late(&mut self, obs: &BaseObservation) -> Option<Event> {
        let h = self.history;
        if h.floor.is_some_and(|f| !precedes(&f, obs)) {
            return None;
        }
        // One source's own frames come in capture order: one not after its source's last
        // (or already seen) is a replay, not a late one.
        let replay = |o: &BaseObservation| {
            o.source == obs.source && (o.seq == obs.seq || o.capture_time >= obs.capture_time)
        };
        if self
            .st
            .sources
            .last(obs.source)
            .is_some_and(|l| l.seq == obs.seq || l.capture >= obs.capture_time)
            || h.records().any(|r| replay(&r.obs))
        {
            return None;
        }
        let k = h.records().position(|r| precedes(obs, &r.obs))?;
        let innovation_later = self.innovation;
        self.st = h.records().nth(k)?.before;
        self.history.len = k;
        // What the later ones counted is counted again by their replay.
        let mut counters = Counters::default();
        for r in h.records().skip(k) {
            counters.add(&r.counted);
        }
        self.counters = self.counters.since(&counters);
        let ev = self.fuse_recorded(obs);
        let innovation = self.innovation;
        for r in h.records().skip(k) {
            self.fuse_recorded(&r.obs);
        }
        self.repropagate_now();
        // The innovation reported is the late measurement's own.
        self.innovation = match ev {
            Event::Fused | Event::Initialized => innovation,
            _ => innovation_later,
        };
        Some(ev)
    }
}
