//! Simulation: synthetic stamps of trailed single and binary asteroids (paper §4.2).
//! Monte Carlo baselines and the synthetic survey build on this layer.

pub mod baseline;
pub mod bench_tables;
pub mod paper_checks;
pub mod sensitivity;
pub mod stamp;
pub mod survey;
pub mod synthetic_warp;
pub mod warp_set;

pub use stamp::{StampSpec, noisy_stamp, render_stamp};
