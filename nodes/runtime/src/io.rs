//! The generic side of a node's I/O: every node's `main.rs` merges its subscriptions, timers
//! and the shutdown signal into one stream of its own input type with [`Inputs`], and sends
//! with [`Publisher::send`], which reports a failed publish once in the log (a lost sample is
//! not fatal to a node). The node's core sees only its input enum and its `Io` trait, so its
//! loop runs over channels in tests.

use crate::node::{Publisher, Shutdown, Subscription};
use futures::StreamExt;
use futures::stream::{LocalBoxStream, SelectAll};
use sononav_msgs::RosMessage;
use std::time::Duration;

/// A node's inputs, merged: topics, periodic ticks and the shutdown signal.
pub struct Inputs<E> {
    streams: SelectAll<LocalBoxStream<'static, E>>,
    shutdown: Shutdown,
}

impl<E: 'static> Inputs<E> {
    /// Installs the SIGINT / SIGTERM handlers (needs a tokio runtime).
    pub fn new() -> crate::Result<Self> {
        Ok(Inputs { streams: SelectAll::new(), shutdown: Shutdown::new()? })
    }

    /// Every message of `sub`, as `wrap` makes it an input.
    pub fn topic<T: RosMessage + 'static>(mut self, sub: Subscription<T>, wrap: impl Fn(T) -> E + 'static) -> Self {
        let s = futures::stream::unfold(sub, |sub| async move {
            let m = sub.recv().await;
            Some((m, sub))
        });
        self.streams.push(s.map(wrap).boxed_local());
        self
    }

    /// Any other source of inputs (an action server's goals, a channel).
    pub fn stream(mut self, s: impl futures::Stream<Item = E> + 'static) -> Self {
        self.streams.push(s.boxed_local());
        self
    }

    /// `make()` every `period` (missed ticks are skipped, not bunched).
    pub fn every(mut self, period: Duration, make: impl Fn() -> E + 'static) -> Self {
        let mut t = tokio::time::interval(period);
        t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let s = futures::stream::unfold(t, |mut t| async move {
            t.tick().await;
            Some(((), t))
        });
        self.streams.push(s.map(move |()| make()).boxed_local());
        self
    }

    /// The next input; `None` once SIGINT or SIGTERM came (or every source has ended).
    pub async fn recv(&mut self) -> Option<E> {
        tokio::select! {
            e = self.streams.next() => e,
            _ = self.shutdown.recv() => None,
        }
    }
}

impl<T: RosMessage> Publisher<T> {
    /// Publishes; a failure is logged here, once, and the node goes on.
    pub fn send(&self, msg: T) {
        if let Err(e) = self.publish(msg) {
            tracing::warn!("{e}");
        }
    }
}
