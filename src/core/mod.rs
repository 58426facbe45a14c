//! Units, angle and pixel conventions, error types and configuration: the layer everything
//! else stands on (design §2–3). No I/O.

pub mod angle;
pub mod config;
pub mod error;
pub mod paths;
pub mod survey;
pub mod units;

pub use config::Config;
pub use error::CoreError;
pub use survey::Survey;
