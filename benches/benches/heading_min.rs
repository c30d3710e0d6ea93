//! Raw sample → calibrated attitude, load-robust: the routes of the `heading` benchmark timed
//! in turn, batch after batch (one batch = the 256 readings), for `ROUNDS` rounds; the fastest
//! batch of each route is reported, per reading. Interleaving exposes every route to the same
//! machine load, and the minimum discards the batches a busy neighbour slowed down, so the
//! ratios are fair on a shared machine where criterion's medians drift with the load.
//!
//! `cargo bench -p ecompass-benches --bench heading_min`

use ecompass_benches::heading::{Routes, ROUTES};
use std::time::Instant;

const ROUNDS: usize = 3000;

fn main() {
    let routes = Routes::new();
    let mut best = [f64::INFINITY; ROUTES.len()];
    for _ in 0..ROUNDS {
        for (route, slot) in best.iter_mut().enumerate() {
            let start = Instant::now();
            for r in &routes.raw {
                routes.run(route, r);
            }
            let per_reading = start.elapsed().as_secs_f64() * 1e9 / routes.raw.len() as f64;
            *slot = slot.min(per_reading);
        }
    }
    let baseline = best[ROUTES.len() - 1];
    println!("{:<26} {:>12} {:>12}", "route", "ns/reading", "vs baseline");
    for (name, ns) in ROUTES.iter().zip(best) {
        println!("{name:<26} {ns:>12.2} {:>11.2}x", baseline / ns);
    }
}
