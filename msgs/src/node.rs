//! The I/O seam of a node that maps each input message to one output (the image nodes:
//! confidence_map, view_recognizer): the node's core is a function, [`run_map`] is its loop, the
//! runtime implements [`MapIo`] over DDS and tests over channels. No DDS here.

/// A message with a header stamp (ns, ROS time), named when an input is dropped.
pub trait Stamped {
    fn stamp_ns(&self) -> i64;
}

impl Stamped for crate::sensor_msgs::Image {
    fn stamp_ns(&self) -> i64 {
        self.header.stamp.to_nanos()
    }
}

/// Inputs in, outputs out, drops reported.
#[allow(async_fn_in_trait)]
pub trait MapIo<In, Out> {
    /// The next input, or `None` when the input has ended (shutdown).
    async fn recv(&mut self) -> Option<In>;
    fn publish(&mut self, out: Out);
    /// An input the core refused, and why (the node goes on).
    fn dropped(&mut self, stamp_ns: i64, reason: &dyn std::fmt::Display);
}

/// Maps inputs until they end; a refused input is reported and skipped.
pub async fn run_map<In: Stamped, Out, E: std::fmt::Display>(
    io: &mut impl MapIo<In, Out>,
    mut core: impl FnMut(&In) -> Result<Out, E>,
) {
    while let Some(msg) = io.recv().await {
        match core(&msg) {
            Ok(out) => io.publish(out),
            Err(e) => io.dropped(msg.stamp_ns(), &e),
        }
    }
}

/// A [`MapIo`] over channels, for a node's tests: inputs from a queue, outputs and drops kept.
#[derive(Debug)]
pub struct Channel<In, Out> {
    pub inputs: std::collections::VecDeque<In>,
    pub out: Vec<Out>,
    /// Stamp and reason of each dropped input.
    pub drops: Vec<(i64, String)>,
}

impl<In, Out> Channel<In, Out> {
    pub fn new(inputs: impl IntoIterator<Item = In>) -> Self {
        Channel { inputs: inputs.into_iter().collect(), out: vec![], drops: vec![] }
    }
}

impl<In, Out> MapIo<In, Out> for Channel<In, Out> {
    async fn recv(&mut self) -> Option<In> {
        self.inputs.pop_front()
    }
    fn publish(&mut self, out: Out) {
        self.out.push(out);
    }
    fn dropped(&mut self, stamp_ns: i64, reason: &dyn std::fmt::Display) {
        self.drops.push((stamp_ns, reason.to_string()));
    }
}

/// Inputs for a node's channel tests, each at the time it arrives (ns): [`Timed::pop`] gives
/// the next one and moves [`Timed::now`] to its time.
#[derive(Debug)]
pub struct Timed<I> {
    queue: std::collections::VecDeque<(i64, I)>,
    now: i64,
}

impl<I> Timed<I> {
    pub fn new(inputs: impl IntoIterator<Item = (i64, I)>) -> Self {
        Timed { queue: inputs.into_iter().collect(), now: 0 }
    }
    pub fn pop(&mut self) -> Option<I> {
        let (t, i) = self.queue.pop_front()?;
        self.now = t;
        Some(i)
    }
    pub fn now(&self) -> i64 {
        self.now
    }
}
