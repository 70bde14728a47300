//! The estimator's history of its last fused measurements, which lets a late one from another
//! camera be fused in capture order.

use super::{Snapshot, Sources, TargetEstimator};
use crate::vsdc::{BaseObservation, Event};

// Fusing in capture-time order when measurements arrive out of it (several cameras with
// different latencies): the estimator keeps its state before each of its last fused
// measurements, so one captured before the last fused one can still be fused in its place —
// rewind to the state before the first later measurement, fuse the late one, fuse the later
// ones again. Fusing out of order this way gives the estimate that fusing in order gives.

/// How many fused measurements back a late one can be put in its place.
pub(crate) const REORDER_DEPTH: usize = 6;

/// The estimator's state before a fuse: what a rewind restores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Before {
    anchor: Option<Snapshot>,
    refit_from: Option<f64>,
    track_start: f64,
    sources: Sources,
    outliers: u32,
    rot_outliers: u32,
}

/// A fused measurement and the state before it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct Fused {
    before: Before,
    pub(in crate::vsdc) obs: BaseObservation,
    /// It (re)started the filter: nothing before it can be rewound to.
    initialized: bool,
}

/// The last fused measurements, oldest first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(in crate::vsdc) struct History {
    items: [Option<Fused>; REORDER_DEPTH],
    len: usize,
}

impl Default for History {
    fn default() -> Self {
        Self {
            items: [None; REORDER_DEPTH],
            len: 0,
        }
    }
}

impl History {
    fn push(&mut self, f: Fused) {
        if f.initialized {
            self.len = 0;
        }
        if self.len == REORDER_DEPTH {
            self.items.copy_within(1.., 0);
            self.len -= 1;
        }
        self.items[self.len] = Some(f);
        self.len += 1;
    }

    /// The fused measurements, oldest first.
    pub(in crate::vsdc) fn fused(&self) -> impl Iterator<Item = &Fused> {
        self.items[..self.len].iter().flatten()
    }
}

impl TargetEstimator {
    fn before(&self) -> Before {
        Before {
            anchor: self.anchor,
            refit_from: self.refit_from,
            track_start: self.track_start,
            sources: self.sources,
            outliers: self.outliers,
            rot_outliers: self.rot_outliers,
        }
    }

    fn restore(&mut self, b: &Before) {
        self.anchor = b.anchor;
        self.refit_from = b.refit_from;
        self.track_start = b.track_start;
        self.sources = b.sources;
        self.outliers = b.outliers;
        self.rot_outliers = b.rot_outliers;
    }

    /// Fuses `obs` in arrival order and remembers it for a later rewind.
    pub(super) fn fuse_recorded(&mut self, obs: &BaseObservation) -> Event {
        let before = self.before();
        let ev = self.update_inner(obs);
        if matches!(ev, Event::Fused | Event::Initialized) {
            self.history.push(Fused {
                before,
                obs: *obs,
                initialized: ev == Event::Initialized,
            });
        }
        ev
    }

    /// A measurement captured before the last fused one: fused in its place when the history
    /// reaches back to it (`None` otherwise: the caller rejects it as out of order). The
    /// counters count the late measurement once; the later ones fused again are not counted
    /// twice.
    pub(super) fn fuse_late(&mut self, obs: &BaseObservation) -> Option<Event> {
        let h = self.history;
        let k = h
            .fused()
            .position(|f| f.obs.capture_time > obs.capture_time)?;
        let first_later = *h.fused().nth(k)?;
        // Not before the filter's (re)start, and strictly after the measurement before it.
        let prev = first_later.before.anchor?;
        if first_later.initialized || prev.t >= obs.capture_time {
            return None;
        }
        // Only across sources: one source's own frames come in capture order, so one older
        // than its source's last fused capture (or already fused) is a replay, not a late one.
        if self
            .sources
            .last(obs.source)
            .is_some_and(|l| l.capture >= obs.capture_time)
            || h.fused()
                .any(|f| f.obs.source == obs.source && f.obs.seq == obs.seq)
        {
            return None;
        }
        let counters = self.counters;
        let innovation_later = self.innovation;
        self.restore(&first_later.before);
        self.history.len = k;
        let ev = self.fuse_recorded(obs);
        let innovation = self.innovation;
        for f in h.fused().skip(k) {
            self.fuse_recorded(&f.obs);
        }
        self.counters = counters;
        if ev == Event::Fused {
            self.counters.fused += 1;
        }
        // The innovation reported is the late measurement's own.
        self.innovation = if ev == Event::Fused {
            innovation
        } else {
            innovation_later
        };
        Some(ev)
    }
}
