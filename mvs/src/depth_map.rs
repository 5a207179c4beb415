//! A depth and normal map of one reference image, and its file (the one owner of the format).
//!
//! File: the 8 bytes `MVSDMAP1`, width and height as u32 little-endian, then per pixel in row
//! order the depth (f32, metres along the optical axis, 0 where there is none), the normal in
//! the reference camera's frame (3 x i16, unit vector times 32767) and the cost (f32).

use crate::raster_file;
use std::path::Path;

const MAGIC: &[u8; 8] = b"MVSDMAP1";

/// Depth (0 = none), normal (reference camera frame, facing the camera) and cost per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    pub cost: Vec<f32>,
}

impl DepthMap {
    pub fn empty(width: usize, height: usize) -> DepthMap {
        DepthMap {
            width,
            height,
            depth: vec![0.0; width * height],
            normal: vec![[0.0, 0.0, -1.0]; width * height],
            cost: vec![2.0; width * height],
        }
    }

    pub fn valid_pixels(&self) -> usize {
        self.depth.iter().filter(|d| **d > 0.0).count()
    }

    /// Writes the map to `path` through a temporary name, so a killed run leaves no half map.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let mut bytes = raster_file::header(MAGIC, self.width, self.height, 14);
        for k in 0..self.depth.len() {
            bytes.extend_from_slice(&self.depth[k].to_le_bytes());
            for c in self.normal[k] {
                let q = (c.clamp(-1.0, 1.0) * 32767.0).round() as i16;
                bytes.extend_from_slice(&q.to_le_bytes());
            }
            bytes.extend_from_slice(&self.cost[k].to_le_bytes());
        }
        raster_file::write(path, &bytes)
    }

    pub fn read(path: &Path) -> Result<DepthMap, String> {
        let (width, height, bytes) = raster_file::read(path, MAGIC, "depth map", 14)?;
        let n = width * height;
        let mut m = DepthMap::empty(width, height);
        for k in 0..n {
            let o = k * 14;
            let f = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
            let i =
                |o: usize| i16::from_le_bytes(bytes[o..o + 2].try_into().unwrap()) as f32 / 32767.0;
            m.depth[k] = f(o);
            m.normal[k] = [i(o + 4), i(o + 6), i(o + 8)];
            m.cost[k] = f(o + 10);
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_map_round_trips_and_a_cut_file_is_refused() {
        let mut m = DepthMap::empty(3, 2);
        m.depth[4] = 12.5;
        m.normal[4] = [0.6, 0.0, -0.8];
        m.cost[4] = 0.25;
        let dir = std::env::temp_dir().join(format!("mvs-dmap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.dmap");
        m.write(&p).unwrap();
        let back = DepthMap::read(&p).unwrap();
        assert_eq!(back.depth, m.depth);
        assert_eq!(back.cost, m.cost);
        assert!((back.normal[4][0] - 0.6).abs() < 1e-4 && (back.normal[4][2] + 0.8).abs() < 1e-4);
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        let e = DepthMap::read(&p).unwrap_err();
        assert!(e.contains("cut short"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
