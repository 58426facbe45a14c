//! Simulation: synthetic stamps of trailed single and binary asteroids (paper §4.2).
//! Monte Carlo baselines and the synthetic survey build on this layer.

pub mod baseline;
pub mod paper_checks;
pub mod sensitivity;
pub mod stamp;
pub mod survey;
pub mod tables;
pub mod warp;
pub mod warps;

pub use stamp::{StampSpec, noisy_stamp, render_stamp};
