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
//!   cli (binary)      parse, call, print
//!     │
//!   sim               simulated stamps (and, later, baselines and surveys)
//!     │
//!   orbit             Hill radius, V relative to Ceres, opposition rates    (paper §3.1)
//!   kernels           PSF models, noise, moments, cross-track, hex-bins     (paper §4–5)
//!     │
//!   core              angles, units, errors, Config, survey profiles        (design §3)
//! ```
//!
//! Dependencies point downward only; `kernels` never does I/O. Most users start from
//! [`kernels::moments::weighted_moments`], [`kernels::crosstrack::crosstrack_profile`] and
//! [`core::Config`]. Layers for FITS ingestion, Parquet tables, the SQL catalog and reports
//! arrive with their issues (see `ARCHITECTURE.md`).

pub mod core;
pub mod kernels;
pub mod orbit;
pub mod sim;
pub mod table;
