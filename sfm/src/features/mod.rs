//! Local features: keypoints and descriptors.
//!
//! * [`sift`]: difference-of-Gaussians SIFT with a 128-D float descriptor (RootSIFT option).
//! * [`orb`]: FAST-9 on a pyramid, Harris ranking, intensity-centroid orientation, steered
//!   BRIEF (256 bits).

pub mod orb;
pub mod sift;

/// A detected feature, positions in input-image pixels (centre of the top-left pixel at
/// (0.5, 0.5)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    /// Blur scale of the detection (pixels).
    pub scale: f32,
    /// Radians, image x towards image y.
    pub orientation: f32,
    pub response: f32,
}

/// Features of one image: keypoints and their descriptors (float, unit length, row-major
/// `descriptor_len` per keypoint; or binary).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FeatureSet {
    pub keypoints: Vec<Keypoint>,
    pub descriptor_len: usize,
    pub float_descriptors: Vec<f32>,
    /// Binary descriptors, `descriptor_len / 8` bytes each.
    pub binary_descriptors: Vec<u8>,
}

impl FeatureSet {
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// The features `which`, in that order.
    pub fn subset(&self, which: &[u32]) -> FeatureSet {
        let d = self.descriptor_len;
        let mut out = FeatureSet {
            keypoints: Vec::with_capacity(which.len()),
            descriptor_len: d,
            float_descriptors: Vec::new(),
            binary_descriptors: Vec::new(),
        };
        for &i in which {
            let i = i as usize;
            out.keypoints.push(self.keypoints[i]);
            if !self.float_descriptors.is_empty() {
                out.float_descriptors
                    .extend_from_slice(&self.float_descriptors[i * d..(i + 1) * d]);
            }
            if !self.binary_descriptors.is_empty() {
                out.binary_descriptors
                    .extend_from_slice(&self.binary_descriptors[i * d / 8..(i + 1) * d / 8]);
            }
        }
        out
    }

    /// Positions scaled by `fx` and `fy` (features found on a downsampled image, reported in
    /// the original image's pixels); blur scales by their geometric mean.
    pub fn scale_positions(&mut self, fx: f32, fy: f32) {
        let fs = (fx * fy).sqrt();
        for k in &mut self.keypoints {
            k.x *= fx;
            k.y *= fy;
            k.scale *= fs;
        }
    }
}

/// Indices of the keypoints to keep (in the given order, which is strongest first): at most
/// `max` in all; with `grid > 1`, first up to `max / grid^2` per cell of a `grid x grid`
/// partition, then the strongest of the rest, so features spread over the image.
pub fn select(
    keypoints: &[Keypoint],
    width: usize,
    height: usize,
    max: usize,
    grid: usize,
) -> Vec<usize> {
    if grid <= 1 {
        return (0..keypoints.len().min(max)).collect();
    }
    let per_cell = (max / (grid * grid)).max(1);
    let mut count = vec![0usize; grid * grid];
    let mut taken = vec![false; keypoints.len()];
    let mut out = Vec::new();
    for (i, k) in keypoints.iter().enumerate() {
        let cx = ((k.x / width as f32 * grid as f32) as usize).min(grid - 1);
        let cy = ((k.y / height as f32 * grid as f32) as usize).min(grid - 1);
        let c = cy * grid + cx;
        if count[c] < per_cell && out.len() < max {
            count[c] += 1;
            taken[i] = true;
            out.push(i);
        }
    }
    for i in 0..keypoints.len() {
        if out.len() >= max {
            break;
        }
        if !taken[i] {
            out.push(i);
        }
    }
    out.sort_unstable();
    out
}

/// Test features at `pos` with the float descriptors `desc`, normalised to unit length.
#[cfg(test)]
pub(crate) fn unit_features(pos: &[(f64, f64)], desc: &[[f32; 4]]) -> FeatureSet {
    FeatureSet {
        keypoints: pos
            .iter()
            .map(|&(x, y)| Keypoint {
                x: x as f32,
                y: y as f32,
                scale: 1.0,
                orientation: 0.0,
                response: 1.0,
            })
            .collect(),
        descriptor_len: 4,
        float_descriptors: desc
            .iter()
            .flat_map(|d| {
                let n = d.iter().map(|v| v * v).sum::<f32>().sqrt();
                d.map(|v| v / n)
            })
            .collect(),
        binary_descriptors: vec![],
    }
}
