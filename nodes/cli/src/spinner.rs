//! A spinner for long commands with no natural count (reading and exporting a large
//! recording): elapsed time, on stderr, hidden when stderr is not a terminal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Runs `f` with a spinner labelled `label`.
pub fn with_spinner<R>(label: &str, f: impl FnOnce() -> R) -> R {
    let bar = indicatif::ProgressBar::new_spinner();
    let stop = Arc::new(AtomicBool::new(false));
    let t = Instant::now();
    let ticker = {
        let (bar, stop, label) = (bar.clone(), stop.clone(), label.to_owned());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                bar.set_message(format!("{label} ({:.1} s)", t.elapsed().as_secs_f64()));
                bar.tick();
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let r = f();
    stop.store(true, Ordering::Relaxed);
    let _ = ticker.join();
    bar.finish_and_clear();
    r
}
