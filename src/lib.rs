//! # binast — binary-asteroid candidates from wide-field survey images
//!
//! Implements the two PSF techniques of Ou, Baranec & Bus, "Searching for Binary Asteroids in
//! Pan-STARRS1 Archival Images": (i) the orientation of the PSF major axis against the
//! ephemeris motion, judged against Monte Carlo baselines of solitary asteroids, and (ii) the
//! cross-track profile against a model built from the image's field stars; and a third,
//! (iii), that fits each target as one and as two trailed sources with the image's own
//! empirical PSF and calibrates the false-alarm probability of the improvement.
//!
//! ## Map of the crate
//!
//! ```text
//!   cli (binary)      parse, call, print, progress bars
//!     │
//!   demo              the whole chain on an embedded synthetic survey
//!     │
//!   report            HTML report, figures, the typed headline of a data folder
//!     │
//!   query             DataFusion session over a data folder or a store, the sql/
//!                     catalog, UDAFs
//!     │
//!   pipeline          manifest → staged measurement of each image → Parquet parts;
//!                     sharding, resumption, verification, runs into a store
//!     │
//!   sim               synthetic warps and surveys, Monte Carlo baselines, sensitivity
//!     │
//!   table             Arrow schemas with units, the run record, atomic Parquet I/O
//!   store             data locations: a folder or an object store's prefix (S3)
//!   fits              FITS images, masks, headers, WCS (cfitsio through fitsio)
//!   orbit             Hill radius, V vs Ceres, opposition rates, Horizons  (paper §3.1)
//!     │
//!   kernels           PSF models, noise, moments, cross-track, hex-bins, baselines,
//!                     background, detection, empirical PSF, binary fit, tail fits
//!     │
//!   core              angles, units, errors, Config, survey profiles       (design §3)
//! ```
//!
//! Dependencies point downward only; `kernels` never does I/O.
//!
//! ## Entry points
//!
//! Measure with a kernel: a Gaussian of σ = 2 px seen through the paper's Gaussian window
//! of the same σ has the windowed second moment (1/σ² + 1/σ_w²)⁻¹ on both axes.
//!
//! ```
//! use binast::core::config::MomentParams;
//! use binast::core::units::sigma_to_fwhm;
//! use binast::kernels::moments::weighted_moments;
//! use binast::kernels::psf::{RenderParams, TrailedSource, render};
//! let mut img = ndarray::Array2::<f64>::zeros((48, 48));
//! let star = TrailedSource { x: 24.3, y: 23.8, flux: 1e4, sigma: 2.0, length: 0.0, angle: 0.0 };
//! render(&mut img.view_mut(), &star, &RenderParams::default());
//! let m = weighted_moments(img.view(), None, 24.0, 24.0, sigma_to_fwhm(2.0), &MomentParams::default())?;
//! // The pixel adds 1/12 px² to the rendered (pixel-integrated) Gaussian's variance.
//! let want = 1.0 / (1.0 / (4.0 + 1.0 / 12.0) + 1.0 / 4.0);
//! assert!((m.i11 - want).abs() < 2e-3 && (m.i22 - want).abs() < 2e-3 && m.i12.abs() < 1e-3);
//! assert!((m.x - 24.3).abs() < 1e-3 && (m.y - 23.8).abs() < 1e-3);
//! # Ok::<(), binast::kernels::KernelError>(())
//! ```
//!
//! Simulate images, measure a manifest, and ask the SQL catalog a question:
//!
//! ```
//! use binast::core::{Config, Survey};
//! use binast::pipeline::{Manifest, RunInputs, RunOptions, run};
//! use binast::query::{QueryCatalog, Session};
//! use binast::sim::warp_set::{WarpSetSpec, write_warp_set};
//!
//! let dir = std::env::temp_dir().join(format!("binast-doc-{}", std::process::id()));
//! let spec = WarpSetSpec { images: 2, size: 400, stars: 150, survey: Survey::ps1(), seed: 1 };
//! std::fs::create_dir_all(dir.join("warps"))?;
//! write_warp_set(&spec, &dir.join("warps"), &|| {})?;
//! let manifest = Manifest::read(&dir.join("warps").join("manifest.csv"))?;
//! let summary = run(&manifest, &Config::default(), &RunInputs::default(),
//!                   &RunOptions::new(dir.join("data")), &|_| {})?;
//! assert_eq!(summary.rows, 2);
//!
//! let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
//! let rows = rt.block_on(async {
//!     let session = Session::open(&dir.join("data"), false).await?;
//!     let q = QueryCatalog::builtin();
//!     session.run(&q.get("image_status").unwrap().sql).await
//! })?;
//! assert!(rows.iter().map(|b| b.num_rows()).sum::<usize>() >= 1);
//! # std::fs::remove_dir_all(&dir).ok();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The whole chain, as `binast demo` runs it: [`demo::run`]. A data folder's headline as
//! typed values: [`report::summary::CatalogSummary`]. Thresholds: [`core::Config`], whose
//! SQL-facing values every catalog question reads from the `runs` table
//! ([`table::runs::Settings`]).

pub mod core;
pub mod demo;
pub mod fits;
pub mod kernels;
pub mod orbit;
pub mod pipeline;
pub mod query;
pub mod report;
pub mod sim;
pub mod store;
pub mod table;
