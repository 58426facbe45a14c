//! Path conventions shared by every atomic writer.

use std::path::{Path, PathBuf};

/// The temporary name a file is written under before it is renamed to `path`: a hidden
/// sibling `.NAME.tmp-PID` in the same folder (so the rename is atomic, and readers that skip
/// dot-files never see a partial file).
pub fn temp_sibling(path: &Path) -> PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.join(format!(".{name}.tmp-{}", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_files_are_hidden_siblings() {
        let t = temp_sibling(Path::new("out/images/part-000001.parquet"));
        assert_eq!(t.parent(), Some(Path::new("out/images")));
        assert!(
            t.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(".part-000001.parquet.tmp-")
        );
        assert_eq!(
            temp_sibling(Path::new("x.fits")).parent(),
            Some(Path::new("."))
        );
    }
}
