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

/// Where a map node's outputs go: one publisher, or two for a pair of messages.
pub trait Sink<Out> {
    fn put(&self, out: Out);
}

impl<T: RosMessage> Sink<T> for Publisher<T> {
    fn put(&self, out: T) {
        self.send(out);
    }
}

impl<A: RosMessage, B: RosMessage> Sink<(A, B)> for (Publisher<A>, Publisher<B>) {
    fn put(&self, (a, b): (A, B)) {
        self.0.send(a);
        self.1.send(b);
    }
}

/// The DDS side of a one-in one-out node ([`sononav_msgs::node::MapIo`]): its inputs, where
/// its outputs go; a dropped input is logged with its stamp and reason.
pub struct MapNode<In, S> {
    pub inputs: Inputs<In>,
    pub out: S,
}

impl<In: 'static, Out, S: Sink<Out>> sononav_msgs::node::MapIo<In, Out> for MapNode<In, S> {
    async fn recv(&mut self) -> Option<In> {
        self.inputs.recv().await
    }
    fn publish(&mut self, out: Out) {
        self.out.put(out);
    }
    fn dropped(&mut self, stamp_ns: i64, reason: &dyn std::fmt::Display) {
        tracing::warn!("dropped a message stamped {stamp_ns} ns: {reason}");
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
