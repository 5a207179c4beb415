//! Procedural geometry: a scene definition becomes the renderer's [`Scene`], the true mesh (every
//! triangle in the renderer's order, so a triangle id in a render is a face index in
//! `gt/mesh.ply`) and the GCPs.

use crate::def::{
    BuildingDef, GcpDef, LayerDef, ObjectDef, RoadDef, RoomDef, SceneDef, SurfaceDef, TerrainDef,
    TextureDef, TextureKind,
};
use crate::noise::{derive_seed, fbm};
use crate::textures;
use geometry::{DVec2, DVec3, PlyData};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use renderer::{
    Albedo, Lighting, Material, MaterialId, Scene, SceneBuilder, Shading, Texture, TextureFilter,
    TextureLayer, TextureWrap, TriangleMesh,
};
use std::collections::BTreeMap;

/// What a triangle range of the scene is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ObjectInfo {
    pub name: String,
    pub first_triangle: u32,
    pub triangle_count: u32,
}

/// Whether a GCP is used in the adjustment or held back to check it (the dataset's own word).
pub use ::dataset::GcpRole;

/// A ground control point: the centre of its target's top face.
#[derive(Debug, Clone, PartialEq)]
pub struct Gcp {
    /// 1-based.
    pub id: u32,
    pub xyz: DVec3,
    pub role: GcpRole,
}

/// A heightfield on a regular grid, interpolated exactly as its triangle mesh is.
#[derive(Debug, Clone)]
pub struct Heightfield {
    pub origin: DVec2,
    pub spacing_m: f64,
    pub nx: u32,
    pub ny: u32,
    /// `(nx + 1) * (ny + 1)` heights, row j (north) by column i (east).
    pub z: Vec<f64>,
}

impl Heightfield {
    fn at(&self, i: u32, j: u32) -> f64 {
        self.z[(j * (self.nx + 1) + i) as usize]
    }

    /// The mesh surface height at `(x, y)` (clamped to the grid), on the same two triangles per
    /// cell as [`TriangleMesh::grid`] (diagonal from (i, j) to (i + 1, j + 1)).
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let gx = ((x - self.origin.x) / self.spacing_m).clamp(0.0, self.nx as f64);
        let gy = ((y - self.origin.y) / self.spacing_m).clamp(0.0, self.ny as f64);
        let i = (gx.floor() as u32).min(self.nx - 1);
        let j = (gy.floor() as u32).min(self.ny - 1);
        let (fx, fy) = (gx - i as f64, gy - j as f64);
        let h00 = self.at(i, j);
        let h11 = self.at(i + 1, j + 1);
        if fx >= fy {
            let h10 = self.at(i + 1, j);
            h00 + fx * (h10 - h00) + fy * (h11 - h10)
        } else {
            let h01 = self.at(i, j + 1);
            h00 + fy * (h01 - h00) + fx * (h11 - h01)
        }
    }

    /// Lowest mesh height over a set of points (sampled at the grid spacing in between).
    pub fn min_over(&self, corners: &[DVec2]) -> f64 {
        let (mut lo, mut hi) = (corners[0], corners[0]);
        for c in corners {
            lo = lo.min(*c);
            hi = hi.max(*c);
        }
        let n = (((hi - lo).max_element() / self.spacing_m).ceil() as u32 + 1).max(2);
        let mut m = f64::INFINITY;
        for a in 0..=n {
            for b in 0..=n {
                let p = lo + (hi - lo) * DVec2::new(a as f64 / n as f64, b as f64 / n as f64);
                m = m.min(self.height(p.x, p.y));
            }
        }
        m
    }
}

/// The rendered world of one resolved definition.
pub struct World {
    pub scene: Scene,
    pub mesh: PlyData,
    pub objects: Vec<ObjectInfo>,
    pub gcps: Vec<Gcp>,
    pub terrain: Option<Heightfield>,
    /// Triangle range of each GCP target's top face, for visibility tests.
    pub gcp_top_objects: Vec<u32>,
}

/// Rolling hills: the sum of five seeded plane waves of wavelengths 0.6-1.6 times the dominant
/// one (amplitude proportional to wavelength), scaled to `relief_m` peak to trough.
pub fn hill_height(t: &TerrainDef, x: f64, y: f64) -> f64 {
    if t.relief_m == 0.0 {
        return 0.0;
    }
    let mut rng = StdRng::seed_from_u64(derive_seed(t.seed, &[0x4111]));
    let (mut sum, mut norm) = (0.0, 0.0);
    for _ in 0..5 {
        let lambda = t.wavelength_m * rng.random_range(0.6..1.6);
        let dir = rng.random_range(0.0..std::f64::consts::TAU);
        let phase = rng.random_range(0.0..std::f64::consts::TAU);
        let k = std::f64::consts::TAU / lambda;
        sum += lambda * (k * (x * dir.cos() + y * dir.sin()) + phase).sin();
        norm += lambda;
    }
    0.5 * t.relief_m * sum / norm
}

struct Builder<'a> {
    def: &'a SceneDef,
    b: SceneBuilder,
    mesh: PlyData,
    objects: Vec<ObjectInfo>,
    textures: BTreeMap<String, renderer::TextureId>,
    triangles: u32,
}

impl<'a> Builder<'a> {
    fn texture_id(&mut self, name: &str, def: &TextureDef) -> renderer::TextureId {
        if let Some(id) = self.textures.get(name) {
            return *id;
        }
        let id = self.b.add_texture(textures::texture(def));
        self.textures.insert(name.to_string(), id);
        id
    }

    fn material(&mut self, s: &SurfaceDef) -> MaterialId {
        let albedo = if s.layers.is_empty() {
            Albedo::Constant(s.color.map(|c| c as f32))
        } else {
            let layers = s
                .layers
                .iter()
                .map(|l: &LayerDef| {
                    let def = &self.def.textures[&l.texture];
                    TextureLayer {
                        texture: self.texture_id(&l.texture, def),
                        tiling: [l.tiling, l.tiling],
                        alpha: l.alpha as f32,
                    }
                })
                .collect();
            Albedo::Layered(layers)
        };
        self.b.add_material(Material {
            albedo,
            shading: if s.shadeless {
                Shading::Shadeless
            } else {
                Shading::Lambertian
            },
        })
    }

    fn add(&mut self, name: String, mesh: &TriangleMesh, material: MaterialId) -> u32 {
        self.b.add_mesh(mesh, material);
        let base = self.mesh.vertices.len() as u32;
        self.mesh
            .vertices
            .extend(mesh.positions.iter().map(|p| p.to_array()));
        self.mesh
            .faces
            .extend(mesh.triangles.iter().map(|t| t.map(|i| i + base)));
        let n = mesh.triangles.len() as u32;
        self.objects.push(ObjectInfo {
            name,
            first_triangle: self.triangles,
            triangle_count: n,
        });
        self.triangles += n;
        self.objects.len() as u32 - 1
    }
}

/// Builds the world of a resolved definition.
pub fn build(def: &SceneDef) -> World {
    let mut w = Builder {
        def,
        b: SceneBuilder::new(),
        mesh: PlyData::default(),
        objects: Vec::new(),
        textures: BTreeMap::new(),
        triangles: 0,
    };
    let terrain = def.terrain.as_ref().map(|t| {
        let nx = (t.size_m[0] / t.grid_m).round() as u32;
        let ny = (t.size_m[1] / t.grid_m).round() as u32;
        let origin = DVec2::new(-t.size_m[0] / 2.0, -t.size_m[1] / 2.0);
        let mesh = TriangleMesh::heightfield(origin, nx, ny, t.grid_m, |x, y| hill_height(t, x, y));
        let z = mesh.positions.iter().map(|p| p.z).collect();
        let m = w.material(&t.surface);
        w.add("terrain".into(), &mesh, m);
        Heightfield {
            origin,
            spacing_m: t.grid_m,
            nx,
            ny,
            z,
        }
    });
    let ground = |x: f64, y: f64| terrain.as_ref().map_or(0.0, |h| h.height(x, y));
    for (i, r) in def.roads.iter().enumerate() {
        let mesh = road_mesh(r, &ground);
        let m = w.material(&r.surface);
        w.add(format!("road {i}"), &mesh, m);
    }
    for (i, b) in def.boxes.iter().enumerate() {
        let corners = footprint(b.center_m, [b.size_m[0], b.size_m[1]], b.yaw_deg);
        let base = b
            .base_z_m
            .unwrap_or_else(|| terrain.as_ref().map_or(0.0, |h| h.min_over(&corners)));
        let mesh = box_mesh(&corners, base, base + b.size_m[2]);
        let m = w.material(&b.surface);
        w.add(format!("box {i}"), &mesh, m);
    }
    for (i, b) in def.buildings.iter().enumerate() {
        add_building(&mut w, i, b, terrain.as_ref());
    }
    if let Some(r) = &def.room {
        add_room(&mut w, r);
    }
    if let Some(o) = &def.object {
        add_turntable(&mut w, o);
    }
    let mut gcps = Vec::new();
    let mut gcp_top_objects = Vec::new();
    if let (
        Some(g),
        crate::def::FlightDef::Grid {
            aoi_center_m,
            aoi_size_m,
            ..
        },
    ) = (&def.gcps, &def.flight)
    {
        let top = Texture::checkerboard(2, TextureFilter::Nearest, TextureWrap::Clamp);
        let top_m = textured_material(&mut w.b, top, Shading::Lambertian);
        let side_m = w.b.add_material(Material {
            albedo: Albedo::Constant([0.8; 3]),
            shading: Shading::Lambertian,
        });
        for (k, c) in gcp_layout(g, *aoi_center_m, *aoi_size_m)
            .into_iter()
            .enumerate()
        {
            let id = k as u32 + 1;
            let bottom = ground(c.x, c.y) + g.height_above_ground_m;
            let top_z = bottom + g.size_m[2];
            let corners = footprint(c.to_array(), [g.size_m[0], g.size_m[1]], 0.0);
            let [a, b, cc, d] = [0, 1, 2, 3].map(|i| corners[i].extend(top_z));
            let obj = w.add(
                format!("gcp {id} top"),
                &TriangleMesh::quad(a, b, cc, d),
                top_m,
            );
            gcp_top_objects.push(obj);
            let mut sides = box_mesh(&corners, bottom, top_z);
            // The box without its top face (triangles 2 and 3 are the top; see box_mesh).
            sides.triangles.drain(2..4);
            w.add(format!("gcp {id} sides"), &sides, side_m);
            gcps.push(Gcp {
                id,
                xyz: DVec3::new(c.x, c.y, top_z),
                role: if g.check.contains(&id) {
                    GcpRole::Check
                } else {
                    GcpRole::Control
                },
            });
        }
    }
    let lighting = Lighting {
        ambient_intensity: def.lighting.ambient as f32,
        ..Lighting::default()
    };
    World {
        scene: w.b.build(lighting),
        mesh: w.mesh,
        objects: w.objects,
        gcps,
        terrain,
        gcp_top_objects,
    }
}

/// GCP positions spread evenly over the AOI: `round(sqrt(n))` rows, the remainder going to the
/// middle rows, alternate rows staggered, inset by `margin`.
pub fn gcp_layout(g: &GcpDef, aoi_center: [f64; 2], aoi_size: [f64; 2]) -> Vec<DVec2> {
    let n = g.count as usize;
    let rows = ((n as f64).sqrt().round() as usize).max(1);
    let mut per_row = vec![n / rows; rows];
    let extra = n - per_row.iter().sum::<usize>();
    // Middle rows first.
    let mut order: Vec<usize> = (0..rows).collect();
    order.sort_by_key(|&r| (2 * r as i64 - (rows as i64 - 1)).abs());
    for &r in order.iter().take(extra) {
        per_row[r] += 1;
    }
    let lo = DVec2::from(aoi_center) - DVec2::from(aoi_size) * (0.5 - g.margin);
    let span = DVec2::from(aoi_size) * (1.0 - 2.0 * g.margin);
    let mut out = Vec::with_capacity(n);
    for (r, &count) in per_row.iter().enumerate() {
        let fy = if rows == 1 {
            0.5
        } else {
            r as f64 / (rows - 1) as f64
        };
        for k in 0..count {
            let fx = if count == 1 {
                0.5
            } else {
                k as f64 / (count - 1) as f64
            };
            out.push(lo + span * DVec2::new(fx, fy));
        }
    }
    out
}

/// The four corners (counter-clockwise from above) of a `size` rectangle at `center` turned
/// by `yaw_deg` (counter-clockwise from east).
fn footprint(center: [f64; 2], size: [f64; 2], yaw_deg: f64) -> [DVec2; 4] {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    let ex = DVec2::new(c, s) * (size[0] / 2.0);
    let ey = DVec2::new(-s, c) * (size[1] / 2.0);
    let o = DVec2::from(center);
    [o - ex - ey, o + ex - ey, o + ex + ey, o - ex + ey]
}

/// A closed box over a counter-clockwise footprint, faces wound outwards, each face's UVs
/// spanning [0, 1]. Triangles 0-1 are the bottom, 2-3 the top, then the four sides.
fn box_mesh(corners: &[DVec2; 4], z0: f64, z1: f64) -> TriangleMesh {
    let lo = corners.map(|c| c.extend(z0));
    let hi = corners.map(|c| c.extend(z1));
    let mut m = TriangleMesh::quad(lo[0], lo[3], lo[2], lo[1]); // bottom, facing down
    append(&mut m, &TriangleMesh::quad(hi[0], hi[1], hi[2], hi[3])); // top, facing up
    for k in 0..4 {
        let n = (k + 1) % 4;
        append(&mut m, &TriangleMesh::quad(lo[k], lo[n], hi[n], hi[k]));
    }
    m
}

fn append(m: &mut TriangleMesh, other: &TriangleMesh) {
    let base = m.positions.len() as u32;
    m.positions.extend_from_slice(&other.positions);
    let uvs = m.uvs.get_or_insert_with(Vec::new);
    uvs.extend(
        other
            .uvs
            .clone()
            .unwrap_or_else(|| vec![DVec2::ZERO; other.positions.len()]),
    );
    m.triangles
        .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
}

/// A road strip on the ground: u across (0 at the left edge), v along, `lift_m` above.
fn road_mesh(r: &RoadDef, ground: &dyn Fn(f64, f64) -> f64) -> TriangleMesh {
    let a = DVec2::from(r.from_m);
    let b = DVec2::from(r.to_m);
    let along = b - a;
    let len = along.length();
    let dir = along / len;
    let left = DVec2::new(-dir.y, dir.x);
    let nu = ((r.width_m / r.segment_m).ceil() as u32).max(1);
    let nv = ((len / r.segment_m).ceil() as u32).max(1);
    TriangleMesh::grid(nu, nv, |u, v| {
        let p = a + along * v + left * (r.width_m * (0.5 - u));
        p.extend(ground(p.x, p.y) + r.lift_m)
    })
}

fn add_building(w: &mut Builder, index: usize, b: &BuildingDef, terrain: Option<&Heightfield>) {
    let c = footprint(b.center_m, b.footprint_m, b.yaw_deg);
    let base = terrain.map_or(0.0, |h| h.min_over(&c)) - 0.2;
    let top = base + 0.2 + b.wall_height_m;
    for k in 0..4 {
        let n = (k + 1) % 4;
        let len = (c[n] - c[k]).length();
        let tex = TextureDef {
            kind: TextureKind::Facade,
            texels: ((len * b.facade_texels_per_m).round() as u32).max(2),
            texels_v: Some((((top - base) * b.facade_texels_per_m).round() as u32).max(2)),
            contrast: 1.0,
            base_cycles: Some(b.facade_texels_per_m),
            detail: 1.0,
            seed: derive_seed(b.seed, &[index as u64, k as u64]),
            filter: TextureFilter::Bilinear,
            wrap: TextureWrap::Clamp,
        };
        let m = textured_material(&mut w.b, textures::texture(&tex), Shading::Lambertian);
        let quad = TriangleMesh::quad(
            c[k].extend(base),
            c[n].extend(base),
            c[n].extend(top),
            c[k].extend(top),
        );
        w.add(format!("building {index} wall {k}"), &quad, m);
    }
    // Gable roof, ridge along the footprint's x axis (corners 0-1 and 3-2 are the long sides).
    let m = w.material(&b.roof);
    let ridge0 = ((c[0] + c[3]) / 2.0).extend(top + b.roof_height_m);
    let ridge1 = ((c[1] + c[2]) / 2.0).extend(top + b.roof_height_m);
    let [c0, c1, c2, c3] = c.map(|p| p.extend(top));
    let mut roof = TriangleMesh::quad(c0, c1, ridge1, ridge0);
    append(&mut roof, &TriangleMesh::quad(c2, c3, ridge0, ridge1));
    if b.roof_height_m > 0.0 {
        let gable = |p: DVec3, q: DVec3, r: DVec3| TriangleMesh {
            positions: vec![p, q, r],
            uvs: Some(vec![DVec2::ZERO, DVec2::X, DVec2::new(0.5, 1.0)]),
            triangles: vec![[0, 1, 2]],
        };
        append(&mut roof, &gable(c1, c2, ridge1));
        append(&mut roof, &gable(c3, c0, ridge0));
    }
    w.add(format!("building {index} roof"), &roof, m);
}

/// A material of one texture, untiled, opaque.
fn textured_material(b: &mut SceneBuilder, texture: Texture, shading: Shading) -> MaterialId {
    let texture = b.add_texture(texture);
    b.add_material(Material {
        albedo: Albedo::Layered(vec![TextureLayer {
            texture,
            tiling: [1.0, 1.0],
            alpha: 1.0,
        }]),
        shading,
    })
}

/// A shadeless material with a `cells x cells`-texel checkerboard sampled nearest.
fn checker_material(b: &mut SceneBuilder, cells: u32) -> MaterialId {
    let checker = Texture::checkerboard(cells, TextureFilter::Nearest, TextureWrap::Clamp);
    textured_material(b, checker, Shading::Shadeless)
}

/// The six inner walls of the checker room, each a `cells x cells` grid (its vertices are the
/// checker corners) with a `cells x cells`-texel checkerboard sampled nearest, shadeless.
fn add_room(w: &mut Builder, r: &RoomDef) {
    let m = checker_material(&mut w.b, r.cells);
    for (k, mesh) in room_walls(r.half_size_m, r.cells).iter().enumerate() {
        w.add(format!("room wall {k}"), mesh, m);
    }
}

/// The checker room alone, unlit (it is shadeless): the scene of `bench validate`.
pub fn checker_room(half_size_m: f64, cells: u32) -> Scene {
    let mut b = SceneBuilder::new();
    let m = checker_material(&mut b, cells);
    for mesh in room_walls(half_size_m, cells) {
        b.add_mesh(&mesh, m);
    }
    b.build(Lighting {
        sun: None,
        ambient_intensity: 0.0,
        ambient_color: [0.0; 3],
    })
}

/// Each wall of a cube of side `2 * half_size_m` centred at the origin as (corner, u edge,
/// v edge): floor, ceiling, y = -s, y = +s, x = -s, x = +s.
pub fn room_wall_frames(half_size_m: f64) -> Vec<(DVec3, DVec3, DVec3)> {
    let s = half_size_m;
    let e = 2.0 * s;
    vec![
        (DVec3::new(-s, -s, -s), DVec3::X * e, DVec3::Y * e),
        (DVec3::new(-s, -s, s), DVec3::X * e, DVec3::Y * e),
        (DVec3::new(-s, -s, -s), DVec3::X * e, DVec3::Z * e),
        (DVec3::new(-s, s, -s), DVec3::X * e, DVec3::Z * e),
        (DVec3::new(-s, -s, -s), DVec3::Y * e, DVec3::Z * e),
        (DVec3::new(s, -s, -s), DVec3::Y * e, DVec3::Z * e),
    ]
}

/// The room's walls as `cells x cells` grids, in [`room_wall_frames`] order.
pub fn room_walls(half_size_m: f64, cells: u32) -> Vec<TriangleMesh> {
    room_wall_frames(half_size_m)
        .into_iter()
        .map(|(origin, du, dv)| TriangleMesh::grid(cells, cells, |u, v| origin + du * u + dv * v))
        .collect()
}

/// A rock-like blob standing on a round textured plate at the origin (plate top at z = 0).
fn add_turntable(w: &mut Builder, o: &ObjectDef) {
    let plate_segments = 96u32;
    let mut plate = TriangleMesh {
        positions: vec![DVec3::ZERO],
        uvs: Some(vec![DVec2::splat(0.5)]),
        triangles: Vec::new(),
    };
    let rings = 8u32;
    for ring in 1..=rings {
        let rr = o.plate_radius_m * ring as f64 / rings as f64;
        for k in 0..plate_segments {
            let phi = std::f64::consts::TAU * k as f64 / plate_segments as f64;
            let p = DVec2::new(phi.cos(), phi.sin()) * rr;
            plate.positions.push(p.extend(0.0));
            plate
                .uvs
                .as_mut()
                .unwrap()
                .push(DVec2::splat(0.5) + p / (2.0 * o.plate_radius_m));
        }
    }
    let idx = |ring: u32, k: u32| 1 + (ring - 1) * plate_segments + k % plate_segments;
    for k in 0..plate_segments {
        plate.triangles.push([0, idx(1, k), idx(1, k + 1)]);
    }
    for ring in 1..rings {
        for k in 0..plate_segments {
            let (a, b) = (idx(ring, k), idx(ring, k + 1));
            let (c, d) = (idx(ring + 1, k), idx(ring + 1, k + 1));
            plate.triangles.push([a, c, d]);
            plate.triangles.push([a, d, b]);
        }
    }
    let m = w.material(&o.plate);
    w.add("turntable plate".into(), &plate, m);

    let [nlat, nlon] = o.segments;
    let seed = derive_seed(o.seed, &[0xb10b]);
    let center = DVec3::new(0.0, 0.0, o.radius_m * (1.0 - 0.5 * o.relief));
    let blob = TriangleMesh::grid(nlon, nlat, |u, v| {
        let lon = u * std::f64::consts::TAU;
        let lat = (v - 0.5) * std::f64::consts::PI;
        // Relief periodic in longitude and fading at the poles, so the surface closes smoothly.
        let n = fbm(seed, u, v, 3.0, 5, 0.5, true);
        let r = o.radius_m * (1.0 + o.relief * lat.cos() * n);
        center + r * DVec3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin())
    });
    let m = w.material(&o.surface);
    w.add("object".into(), &blob, m);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heightfield_interpolation_matches_the_mesh() {
        let t = TerrainDef {
            size_m: [8.0, 6.0],
            grid_m: 1.0,
            relief_m: 3.0,
            wavelength_m: 5.0,
            seed: 2,
            surface: SurfaceDef::default(),
        };
        let origin = DVec2::new(-4.0, -3.0);
        let mesh = TriangleMesh::heightfield(origin, 8, 6, 1.0, |x, y| hill_height(&t, x, y));
        let h = Heightfield {
            origin,
            spacing_m: 1.0,
            nx: 8,
            ny: 6,
            z: mesh.positions.iter().map(|p| p.z).collect(),
        };
        // Every triangle's centroid lies on the interpolated surface.
        for tri in &mesh.triangles {
            let c = tri
                .iter()
                .map(|&i| mesh.positions[i as usize])
                .sum::<DVec3>()
                / 3.0;
            assert!((h.height(c.x, c.y) - c.z).abs() < 1e-12);
        }
    }

    #[test]
    fn ten_gcps_spread_three_four_three() {
        let g = GcpDef {
            count: 10,
            size_m: [1.0, 1.0, 0.05],
            height_above_ground_m: 0.25,
            margin: 0.1,
            check: vec![],
            survey_sigma_m: 0.0,
            click_sigma_px: 0.0,
        };
        let p = gcp_layout(&g, [0.0, 0.0], [100.0, 100.0]);
        assert_eq!(p.len(), 10);
        let rows: Vec<usize> = [-40.0, 0.0, 40.0]
            .iter()
            .map(|y| p.iter().filter(|q| (q.y - y).abs() < 1e-9).count())
            .collect();
        assert_eq!(rows, vec![3, 4, 3]);
        assert!(p.iter().all(|q| q.x.abs() <= 40.0 + 1e-9));
    }
}
