//! Helpers shared by the integration tests: scratch folders, datasets rendered once per test
//! binary, and an exact point-to-mesh distance (independent of the evaluate crate).

use bench_scenes::SceneFile;
use bench_scenes::dataset::{Manifest, RenderRequest, render_dataset};
use geometry::{DVec3, PlyData};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A fresh, empty folder under the system temp dir, unique to this process and `name`,
/// removed when the test binary exits (set `BENCH_KEEP_SCRATCH=1` to keep it for a look):
/// one CI run's datasets must not be left to fill the next run's disk.
pub fn scratch(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("bench-tests-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).unwrap();
    remove_at_exit(&p);
    p
}

static SCRATCH: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn remove_at_exit(p: &Path) {
    static REGISTERED: std::sync::Once = std::sync::Once::new();
    if std::env::var_os("BENCH_KEEP_SCRATCH").is_some() {
        return;
    }
    SCRATCH.lock().unwrap().push(p.to_path_buf());
    // The test harness ends the process with `exit`, which runs C's atexit handlers (and Rust
    // runs no destructors of statics), so this is the one hook every exit path passes.
    REGISTERED.call_once(|| unsafe {
        libc::atexit(remove_scratch);
    });
}

extern "C" fn remove_scratch() {
    if let Ok(dirs) = SCRATCH.lock() {
        for d in dirs.iter() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// Renders a committed scene's preset once per test binary and returns the folder.
pub fn dataset(scene: &str, preset: &str, seed: u64) -> &'static Path {
    static DONE: OnceLock<std::sync::Mutex<std::collections::HashMap<String, &'static Path>>> =
        OnceLock::new();
    let key = format!("{scene}-{preset}-{seed}");
    let mut map = DONE.get_or_init(Default::default).lock().unwrap();
    if let Some(p) = map.get(&key) {
        return p;
    }
    let file = bench_scenes::catalog::find(scene).unwrap();
    let out = scratch(&format!("dataset-{key}")).join("ds");
    render(&file, preset, seed, &out);
    let leaked: &'static Path = Box::leak(out.into_boxed_path());
    map.insert(key, leaked);
    leaked
}

pub fn render(file: &SceneFile, preset: &str, seed: u64, out: &Path) -> Manifest {
    render_dataset(
        &RenderRequest {
            scene: file,
            preset,
            seed,
            out,
            force: true,
            archive: false,
        },
        &mut |_, _| {},
    )
    .unwrap()
}

/// Closest point on triangle `abc` to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
pub fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Unsigned distance from points to a mesh, with triangles bucketed on an xy grid by their
/// bounding boxes; exact (every triangle that could be nearer is checked).
pub struct MeshDistance {
    tris: Vec<[DVec3; 3]>,
    lo: [f64; 2],
    cell: f64,
    n: [usize; 2],
    buckets: Vec<Vec<u32>>,
}

impl MeshDistance {
    pub fn new(mesh: &PlyData, cell: f64) -> Self {
        let tris: Vec<[DVec3; 3]> = mesh
            .faces
            .iter()
            .map(|f| f.map(|i| DVec3::from(mesh.vertices[i as usize])))
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for t in &tris {
            for v in t {
                for k in 0..2 {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
        }
        let n = [0, 1].map(|k| (((hi[k] - lo[k]) / cell).ceil() as usize).max(1));
        let mut buckets = vec![Vec::new(); n[0] * n[1]];
        let idx = |x: f64, k: usize| (((x - lo[k]) / cell).floor().max(0.0) as usize).min(n[k] - 1);
        for (ti, t) in tris.iter().enumerate() {
            let x0 = idx(t.iter().map(|v| v.x).fold(f64::INFINITY, f64::min), 0);
            let x1 = idx(t.iter().map(|v| v.x).fold(f64::NEG_INFINITY, f64::max), 0);
            let y0 = idx(t.iter().map(|v| v.y).fold(f64::INFINITY, f64::min), 1);
            let y1 = idx(t.iter().map(|v| v.y).fold(f64::NEG_INFINITY, f64::max), 1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    buckets[y * n[0] + x].push(ti as u32);
                }
            }
        }
        MeshDistance {
            tris,
            lo,
            cell,
            n,
            buckets,
        }
    }

    pub fn distance(&self, p: DVec3) -> f64 {
        let cx = ((p.x - self.lo[0]) / self.cell).floor() as i64;
        let cy = ((p.y - self.lo[1]) / self.cell).floor() as i64;
        let mut best = f64::INFINITY;
        let max_ring = self.n[0].max(self.n[1]) as i64 + 1;
        for ring in 0..=max_ring {
            // Every triangle within `ring - 1` cells has been seen: stop when nothing nearer
            // can remain.
            if (ring - 1).max(0) as f64 * self.cell > best {
                break;
            }
            for y in cy - ring..=cy + ring {
                for x in cx - ring..=cx + ring {
                    if (x - cx).abs() != ring && (y - cy).abs() != ring {
                        continue;
                    }
                    if x < 0 || y < 0 || x >= self.n[0] as i64 || y >= self.n[1] as i64 {
                        continue;
                    }
                    for &t in &self.buckets[y as usize * self.n[0] + x as usize] {
                        let [a, b, c] = self.tris[t as usize];
                        best = best.min((closest_on_triangle(p, a, b, c) - p).length());
                    }
                }
            }
        }
        best
    }
}

/// A copy of the folder `from` (a dataset, to edit without touching the cached one).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}
