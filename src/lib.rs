//! # binast — binary-asteroid candidates from wide-field survey images
//!
//! Implements the two PSF techniques of Ou, Baranec & Bus, "Searching for Binary Asteroids in
//! Pan-STARRS1 Archival Images": (i) the orientation of the PSF major axis against the
//! ephemeris motion, judged against Monte Carlo baselines of solitary asteroids, and (ii) the
//! cross-track profile against a model built from the image's field stars.
//!
//! ## Map of the crate
//!
//! ```text
//!   cli (binary)      parse, call, print, progress bars
//!     │
//!   sim               stamps, Monte Carlo baselines, binary sensitivity    (paper §4.2)
//!     │
//!   table             Arrow schemas with units, atomic Parquet I/O
//!     │
//!   orbit             Hill radius, V vs Ceres, opposition rates, Horizons  (paper §3.1)
//!   kernels           PSF models, noise, moments, cross-track, hex-bins,   (paper §3.2, §4–6)
//!                     baseline maps and the hit rule, star FWHM
//!     │
//!   core              angles, units, errors, Config, survey profiles       (design §3)
//! ```
//!
//! Dependencies point downward only (`table` reads `kernels`' plain data types); `kernels`
//! never does I/O. Most users start from [`kernels::moments::weighted_moments`],
//! [`kernels::crosstrack::crosstrack_profile`], [`sim::baseline::run_configuration`] with
//! [`kernels::baseline::BaselineMap::lookup`], and [`core::Config`]. Layers for FITS
//! ingestion, the per-image pipeline, the SQL catalog and reports arrive with their issues
//! (see `ARCHITECTURE.md`).

pub mod core;
pub mod fits;
pub mod kernels;
pub mod orbit;
pub mod pipeline;
pub mod query;
pub mod report;
pub mod sim;
pub mod table;
