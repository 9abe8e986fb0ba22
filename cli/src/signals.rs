//! Ctrl-C and SIGTERM become a stop flag that the learner and actor loops poll, so they stop
//! between steps and leave a checkpoint instead of dying mid-write.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::Result;

pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    Ok(stop)
}
