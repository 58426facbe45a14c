//! Writing simple FITS images (synthetic warps, masks, variances, test fixtures) atomically:
//! the file is written under a temporary name in the same folder and renamed when complete.

use crate::core::paths::temp_sibling;
use std::path::Path;

use fitsio::FitsFile;
use fitsio::images::{ImageDescription, ImageType};
use ndarray::Array2;

use super::FitsError;
use super::image::cfitsio_reason;

/// A header value to write.
#[derive(Debug, Clone, PartialEq)]
pub enum KeyValue {
    /// A real number.
    Real(f64),
    /// An integer.
    Int(i64),
    /// A string.
    Text(String),
}

/// Pixel type on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelType {
    /// BITPIX −32.
    Float32,
    /// BITPIX 32 (masks).
    Int32,
    /// BITPIX 16 with BZERO = 32768: unsigned 16-bit counts, as raw CCD frames and many
    /// archives (CFHT, older stacks) store them; values are rounded and clamped to 0–65535.
    UInt16,
}

/// Writes `data` (rows = y) as the primary image of a new file `path`, with `keys` in the
/// header (names longer than 8 characters, such as `FPA.FILTERID`, become `HIERARCH` cards).
/// Replaces an existing file only once the new one is complete.
pub fn write_image(
    path: &Path,
    data: &Array2<f64>,
    pixel: PixelType,
    keys: &[(&str, KeyValue)],
) -> Result<(), FitsError> {
    let fail = |reason: String| FitsError::Unreadable {
        path: path.to_path_buf(),
        reason,
    };
    let tmp = temp_sibling(path);
    let _ = std::fs::remove_file(&tmp);
    let result = (|| {
        let (ny, nx) = data.dim();
        let desc = ImageDescription {
            data_type: match pixel {
                PixelType::Float32 => ImageType::Float,
                PixelType::Int32 => ImageType::Long,
                PixelType::UInt16 => ImageType::UnsignedShort,
            },
            dimensions: &[ny, nx],
        };
        let mut f = FitsFile::create(&tmp)
            .with_custom_primary(&desc)
            .open()
            .map_err(|e| fail(cfitsio_reason(&e)))?;
        let hdu = f.primary_hdu().map_err(|e| fail(cfitsio_reason(&e)))?;
        for (k, v) in keys {
            let r = match v {
                KeyValue::Real(x) => hdu.write_key(&mut f, k, *x),
                KeyValue::Int(x) => hdu.write_key(&mut f, k, *x),
                KeyValue::Text(s) => hdu.write_key(&mut f, k, s.as_str()),
            };
            r.map_err(|e| fail(format!("key {k}: {e}")))?;
        }
        let flat: Vec<f64> = data.iter().copied().collect();
        match pixel {
            PixelType::Float32 => {
                let v: Vec<f32> = flat.iter().map(|&x| x as f32).collect();
                hdu.write_image(&mut f, &v)
            }
            PixelType::Int32 => {
                let v: Vec<i32> = flat.iter().map(|&x| x as i32).collect();
                hdu.write_image(&mut f, &v)
            }
            PixelType::UInt16 => {
                let v: Vec<u16> = flat
                    .iter()
                    .map(|&x| x.round().clamp(0.0, 65535.0) as u16)
                    .collect();
                hdu.write_image(&mut f, &v)
            }
        }
        .map_err(|e| fail(cfitsio_reason(&e)))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| fail(e.to_string()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
