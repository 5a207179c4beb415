//! The layout the stereo's work files share (`depth_map` and `view` own their pixels): 8 magic
//! bytes, width and height as u32 little-endian, then `width x height` pixels of a fixed size
//! in row order. Written through a temporary name, so a killed run leaves no half file.

use std::io::{Read, Write};
use std::path::Path;

/// The header of a `width` x `height` file, ready for `bytes_per_pixel`-byte pixels.
pub(crate) fn header(
    magic: &[u8; 8],
    width: usize,
    height: usize,
    bytes_per_pixel: usize,
) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(16 + width * height * bytes_per_pixel);
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&(width as u32).to_le_bytes());
    bytes.extend_from_slice(&(height as u32).to_le_bytes());
    bytes
}

pub(crate) fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::File::create(&tmp)?.write_all(bytes)?;
    std::fs::rename(&tmp, path)
}

/// Width, height and the pixels' bytes of a file with `magic`, or the error naming the file and
/// what it is (`what`, as "depth map").
pub(crate) fn read(
    path: &Path,
    magic: &[u8; 8],
    what: &str,
    bytes_per_pixel: usize,
) -> Result<(usize, usize, Vec<u8>), String> {
    let err = |m: String| format!("{}: {m}", path.display());
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| err(format!("cannot read the {what}: {e}")))?;
    if bytes.len() < 16 || &bytes[..8] != magic {
        let m = String::from_utf8_lossy(magic);
        return Err(err(format!("not a {what} (no {m} header)")));
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    let (width, height) = (u32_at(8), u32_at(12));
    let expected = 16 + width * height * bytes_per_pixel;
    if bytes.len() != expected {
        return Err(err(format!(
            "{} bytes, but a {width} x {height} {what} has {expected}: the file is cut short; run the stereo again",
            bytes.len()
        )));
    }
    bytes.drain(..16);
    Ok((width, height, bytes))
}
