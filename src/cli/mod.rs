//! Command-line interface (the only layer that prints).

mod baseline;
mod config_cmd;
mod demo;
mod manifest_cmd;
mod measure;
mod physics;
mod progress;
mod report_cmd;
mod simulate;
mod sql_cmd;
mod sql_prompt;
mod star_nulls;
mod verify_cmd;

use clap::{Parser, Subcommand};

/// Find candidate binary asteroids in wide-field survey images.
#[derive(Debug, Parser)]
#[command(name = "binast", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print or check the configuration (every threshold of the paper, with its default).
    Config(config_cmd::ConfigArgs),
    /// Target-selection physics: Hill radius angles, V relative to Ceres, opposition trails.
    #[command(subcommand)]
    Physics(physics::PhysicsCommand),
    /// Monte Carlo baselines of solitary asteroids (technique i) → Parquet.
    Baseline(baseline::BaselineArgs),
    /// Build a manifest from images and JPL Horizons ephemerides.
    Manifest(manifest_cmd::ManifestArgs),
    /// Measure every manifest image → images, stars, major_axis, crosstrack tables.
    Measure(measure::MeasureArgs),
    /// Technique (iii)'s calibration on real stars: isolated stars of each image measured as
    /// targets → star_nulls table and how uniform their p_single are.
    StarNulls(star_nulls::StarNullsArgs),
    /// Check that a measurement folder is complete: every manifest row once, every part
    /// whole, every shard run.
    Verify(verify_cmd::VerifyArgs),
    /// Run SQL over a data folder's tables (or a named query of the sql/ catalog).
    Sql(sql_cmd::SqlArgs),
    /// The HTML report (figures, candidate tables, selection effects, injection–recovery).
    Report(report_cmd::ReportArgs),
    /// Simulated stamps and the binary sensitivity of technique (i).
    #[command(subcommand)]
    Simulate(simulate::SimulateCommand),
    /// Run the whole chain on an embedded synthetic survey (runs what exists so far).
    Demo(demo::DemoArgs),
}

/// Parses the command line and runs the command.
pub fn run() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config(a) => config_cmd::run(a),
        Command::Physics(c) => physics::run(c),
        Command::Baseline(a) => baseline::run(a),
        Command::Manifest(a) => manifest_cmd::run(a),
        Command::Measure(a) => measure::run_cmd(a),
        Command::StarNulls(a) => star_nulls::run(a),
        Command::Verify(a) => verify_cmd::run(a),
        Command::Sql(a) => sql_cmd::run(a),
        Command::Report(a) => report_cmd::run(a),
        Command::Simulate(c) => simulate::run(c),
        Command::Demo(a) => demo::run(a),
    }
}

/// Tells the user, on stderr, when the catalog applies default thresholds (no run record).
pub fn session_notes(s: &binast::query::Session) {
    if let Some(n) = &s.settings_note {
        eprintln!("note: {n}");
    }
}
