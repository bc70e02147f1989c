//! Logging through `tracing`: to stderr, and forwarded to `/rosout` once a node exists.

use ros2_client::log::LogLevel;
use ros2_client::{NodeLoggingHandle, RosoutRaw};
use std::cell::Cell;
use std::sync::{Arc, OnceLock, RwLock};
use tracing::field::{Field, Visit};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

type Sink = RwLock<Option<Arc<(NodeLoggingHandle, String)>>>;

fn sink() -> &'static Sink {
    static SINK: OnceLock<Sink> = OnceLock::new();
    SINK.get_or_init(Default::default)
}

thread_local! {
    // ros2-client logs through tracing while publishing to rosout: don't loop.
    static IN_ROSOUT: Cell<bool> = const { Cell::new(false) };
}

/// Installs the global subscriber once: stderr output filtered by `RUST_LOG` or `level`
/// (default `info`; RustDDS internals are silent unless `RUST_LOG` names `rustdds`), plus
/// the `/rosout` layer. Later calls do nothing.
pub fn init(level: Option<&str>) {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        let filter = match level {
            Some(l) => EnvFilter::new(format!("{l},rustdds=off,ros2_client=warn,ros2_client::rosout=off")),
            None => EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| EnvFilter::new("info,rustdds=off,ros2_client=warn,ros2_client::rosout=off")),
        };
        let _ = tracing_subscriber::registry()
            .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_target(false).with_filter(filter))
            .with(RosoutLayer.with_filter(tracing_subscriber::filter::LevelFilter::INFO))
            .try_init();
    });
}

/// From now on, `tracing` events of level INFO and above also go to `/rosout` as `name`.
pub(crate) fn attach(handle: NodeLoggingHandle, name: String) {
    if let Ok(mut s) = sink().write() {
        *s = Some(Arc::new((handle, name)));
    }
}

struct RosoutLayer;

#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        } else {
            self.0.push_str(&format!(" {}={value:?}", field.name()));
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        } else {
            self.0.push_str(&format!(" {}={value}", field.name()));
        }
    }
}

impl<S: tracing::Subscriber> Layer<S> for RosoutLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        // Events of crates that log through `log` (RustDDS, ros2-client) arrive with the target
        // "log": they stay on stderr. Forwarding them would publish from inside the DDS event
        // loop's own thread, which that publish may wait for.
        let target = meta.target();
        if target == "log" || target.starts_with("ros2_client") || target.starts_with("rustdds") || IN_ROSOUT.get() {
            return;
        }
        // Publish outside the lock: a publish that waits must not hold up `attach`, and through
        // its queued writer, every other thread's logging.
        let Some(sink) = sink().read().ok().and_then(|g| g.clone()) else { return };
        let (handle, name) = &*sink;
        let mut msg = Message::default();
        event.record(&mut msg);
        let level = match *meta.level() {
            tracing::Level::ERROR => LogLevel::Error,
            tracing::Level::WARN => LogLevel::Warn,
            tracing::Level::INFO => LogLevel::Info,
            _ => LogLevel::Debug,
        };
        IN_ROSOUT.set(true);
        handle.rosout_raw(
            ros2_client::ROSTime::from(ros2_client::SystemTime::now()).into(),
            level,
            name,
            &msg.0,
            meta.file().unwrap_or(""),
            meta.module_path().unwrap_or(""),
            meta.line().unwrap_or(0),
        );
        IN_ROSOUT.set(false);
    }
}
