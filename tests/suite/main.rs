//! binast's integration tests, one binary made of modules (as DataFusion does), so the suite
//! links once.

mod baseline;
mod binary_fit;
mod cli;
mod closed_forms;
mod crash;
mod crosstrack;
mod determinism;
mod docs;
mod fuzz;
mod horizons;
mod hostile;
mod layering;
mod moments;
mod paper;
mod pipeline;
mod psf_galsim;
mod real_archive;
mod real_data;
mod real_fits;
mod recovery;
mod s3_server;
mod sextractor;
mod slt;
mod star_nulls;
mod store;
mod survey;
mod util;
