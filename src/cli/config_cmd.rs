//! `binast config`.

use std::path::PathBuf;

use anyhow::Context;
use binast::core::Config;
use clap::Args;

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("what").required(true))]
pub struct ConfigArgs {
    /// Print the default configuration as TOML.
    #[arg(long, group = "what")]
    defaults: bool,
    /// Validate a TOML configuration file and print it merged with the defaults.
    #[arg(long, value_name = "FILE", group = "what")]
    check: Option<PathBuf>,
    /// Survey profile for --defaults (ps1 or lsst).
    #[arg(long, default_value = "ps1")]
    survey: String,
}

pub fn run(a: ConfigArgs) -> anyhow::Result<()> {
    let config = if let Some(path) = a.check {
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Config::from_toml_str(&text).with_context(|| format!("in {}", path.display()))?
    } else {
        Config::for_survey(&a.survey)?
    };
    print!("{}", config.to_toml_string());
    Ok(())
}
