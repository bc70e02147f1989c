//! Helpers shared by the DDS commands (`bag record/play`, `topic …`).

/// Completes at `deadline`, or never without one.
pub async fn until(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}
