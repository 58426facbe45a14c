//! `binast verify`: is a measurement folder complete (every manifest row once, every part
//! whole, every shard run)?

use anyhow::bail;
use binast::pipeline::{Manifest, verify, verify_store};
use binast::store::{Location, Mirror};
use clap::Args;

#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// Measurement folder (`binast measure --out`, or shards copied together), or an object
    /// store's prefix (`s3://bucket/prefix`: checked by the same rules in a temporary
    /// folder, into which only the run records, the `images` parts and the other parts'
    /// footers are downloaded).
    #[arg(long, value_name = "DIR|URL")]
    data: String,
    /// Check against this manifest's row count instead of the one the run records declare
    /// (a path, or a store URL).
    #[arg(long, value_name = "FILE|URL")]
    manifest: Option<String>,
}

pub fn run(a: VerifyArgs) -> anyhow::Result<()> {
    let rows = a
        .manifest
        .as_ref()
        .map(|p| Manifest::open(p).map(|m| m.rows.len()))
        .transpose()?;
    let v = match Location::parse(&a.data)? {
        Location::Local(dir) => verify(&dir, rows)?,
        Location::Remote(r) => {
            let copy = std::env::temp_dir().join(format!("binast-verify-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&copy);
            let found = Mirror::new(r, copy.clone())
                .map_err(anyhow::Error::from)
                .and_then(|m| Ok(verify_store(&m, rows)?));
            let _ = std::fs::remove_dir_all(&copy);
            found?
        }
    };
    let shards: Vec<String> = v.shards.iter().map(|(i, n)| format!("{i}/{n}")).collect();
    println!(
        "{}: {} images row(s) for {} manifest row(s); shards run: {}",
        a.data,
        v.image_rows,
        v.manifest_rows.map_or("?".into(), |m| m.to_string()),
        if shards.is_empty() {
            "none".into()
        } else {
            shards.join(", ")
        }
    );
    for (s, k) in &v.status {
        println!("  {s:24} {k}");
    }
    let mut problems = v.records.clone();
    if v.n_missing > 0 {
        problems.push(format!(
            "{} manifest row(s) missing from images (first: {:?}); rerun `binast measure` with --resume",
            v.n_missing, v.missing
        ));
    }
    if !v.duplicates.is_empty() {
        problems.push(format!(
            "{} row(s) appear more than once (first: {:?}): runs of different chunking mixed in one folder?",
            v.duplicates.len(),
            &v.duplicates[..v.duplicates.len().min(20)]
        ));
    }
    for (_, why) in &v.damaged {
        problems.push(format!("damaged part: {why}"));
    }
    for p in &v.absent_parts {
        problems.push(format!(
            "part missing from a finished chunk: {}",
            p.display()
        ));
    }
    if !v.unfinished.is_empty() {
        problems.push(format!(
            "{} part(s) of unfinished chunks (first: {}); --resume measures them again",
            v.unfinished.len(),
            v.unfinished[0].display()
        ));
    }
    if !problems.is_empty() {
        for p in &problems {
            eprintln!("binast: {p}");
        }
        bail!("{} is incomplete ({} problem(s))", a.data, problems.len());
    }
    println!("complete: every manifest row once, every part whole, every shard run");
    Ok(())
}
