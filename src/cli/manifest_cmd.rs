//! `binast manifest`: images + JPL Horizons ephemerides → a manifest CSV.

use std::path::{Path, PathBuf};

use anyhow::Context;
use binast::fits::HduSelector;
use binast::orbit::horizons;
use binast::pipeline::ephemeris::{ImageEntry, place_images, relative_to, write_manifest_csv};
use clap::Args;

#[derive(Debug, Args)]
pub struct ManifestArgs {
    /// Image files (glob pattern, quoted so the shell leaves it alone), e.g. 'warps/*.fits'.
    #[arg(long, required = true, num_args = 1..)]
    images: Vec<String>,
    /// JPL Horizons observer-table replies (CSV mode), one per target.
    #[arg(long, required = true, num_args = 1..)]
    horizons: Vec<PathBuf>,
    /// Manifest to write (paths inside it are relative to its folder).
    #[arg(long)]
    out: PathBuf,
    /// HDU of the images (index or EXTNAME; default: the first 2-D image).
    #[arg(long)]
    hdu: Option<String>,
    /// Companion mask file: replace FROM with TO in each image's file name, e.g. sci=mask.
    #[arg(long, value_name = "FROM=TO")]
    mask_replace: Option<String>,
    /// Companion variance file, e.g. sci=var.
    #[arg(long, value_name = "FROM=TO")]
    variance_replace: Option<String>,
    /// Companion weight file, e.g. ooi=oow.
    #[arg(long, value_name = "FROM=TO")]
    weight_replace: Option<String>,
}

fn companion(image: &Path, rule: &Option<String>, dir: &Path) -> anyhow::Result<Option<String>> {
    let Some(rule) = rule else { return Ok(None) };
    let (from, to) = rule
        .split_once('=')
        .with_context(|| format!("`{rule}`: expected FROM=TO"))?;
    let name = image
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if !name.contains(from) {
        return Ok(None);
    }
    let p = image.with_file_name(name.replacen(from, to, 1));
    Ok(p.is_file().then(|| relative_to(&p, dir)))
}

pub fn run(a: ManifestArgs) -> anyhow::Result<()> {
    let dir = a
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let mut paths: Vec<PathBuf> = Vec::new();
    for pat in &a.images {
        let mut n = 0;
        for p in glob::glob(pat).with_context(|| format!("bad pattern `{pat}`"))? {
            let p = p?;
            if p.is_file() {
                paths.push(p);
                n += 1;
            }
        }
        if n == 0 {
            eprintln!("binast: warning: `{pat}` matches no file");
        }
    }
    paths.sort();
    paths.dedup();
    let mut entries = Vec::new();
    for p in &paths {
        entries.push(ImageEntry {
            relative: relative_to(p, &dir),
            mask: companion(p, &a.mask_replace, &dir)?,
            variance: companion(p, &a.variance_replace, &dir)?,
            weight: companion(p, &a.weight_replace, &dir)?,
            path: p.clone(),
        });
    }
    let mut ephs = Vec::new();
    for h in &a.horizons {
        let text =
            std::fs::read_to_string(h).with_context(|| format!("cannot read {}", h.display()))?;
        let e = horizons::parse(&text).with_context(|| format!("in {}", h.display()))?;
        ephs.push(e);
    }
    let hdu = a
        .hdu
        .as_deref()
        .map_or(HduSelector::Auto, HduSelector::parse);
    let (placed, unplaced) = place_images(&entries, &ephs, &hdu);
    write_manifest_csv(&a.out, &placed)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    println!(
        "{} image(s), {} ephemeris(es): {} placed, {} not placed → {}",
        entries.len(),
        ephs.len(),
        placed.len(),
        unplaced.len(),
        a.out.display()
    );
    for u in &unplaced {
        println!("  not placed: {}: {}", u.path.display(), u.reason);
    }
    Ok(())
}
