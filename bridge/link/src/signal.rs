//! Ctrl-C (SIGINT) and SIGTERM, as the controller node and the bridge both stop on them.

/// A future that resolves on Ctrl-C (SIGINT) or SIGTERM. The handlers are installed by this
/// call, not on first poll, so a signal that arrives during start-up is not lost. Needs a
/// Tokio runtime.
pub fn shutdown_signal() -> std::io::Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        Ok(async move {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(async {
            let _ = tokio::signal::ctrl_c().await;
        })
    }
}
