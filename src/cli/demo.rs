//! `binast demo`.
use clap::Args;

#[derive(Debug, Args)]
pub struct DemoArgs {}

pub fn run(_a: DemoArgs) -> anyhow::Result<()> {
    Ok(())
}
