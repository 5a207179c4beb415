//! Scene description: triangle meshes with UVs, materials, textures, sun and ambient light.

use crate::bvh::{Bvh, Hit, Ray};
use crate::texture::{Texture, TextureId, TextureLayer};
use glam::{DVec2, DVec3};

/// An indexed triangle mesh in world coordinates (metres) with optional per-vertex UVs.
#[derive(Debug, Clone, Default)]
pub struct TriangleMesh {
    pub positions: Vec<DVec3>,
    /// Per-vertex texture coordinates; `None` means all zero (constant albedo only).
    pub uvs: Option<Vec<DVec2>>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// A planar quad `a, b, c, d` (counter-clockwise seen from the front) with UVs
    /// (0,0), (1,0), (1,1), (0,1).
    pub fn quad(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> Self {
        TriangleMesh {
            positions: vec![a, b, c, d],
            uvs: Some(vec![
                DVec2::new(0.0, 0.0),
                DVec2::new(1.0, 0.0),
                DVec2::new(1.0, 1.0),
                DVec2::new(0.0, 1.0),
            ]),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    /// A regular grid of `nu x nv` quads (two triangles each) with vertex `(i, j)` at
    /// `point(i / nu, j / nv)` and UV `(i / nu, j / nv)`.
    pub fn grid(nu: u32, nv: u32, point: impl Fn(f64, f64) -> DVec3) -> Self {
        let mut positions = Vec::with_capacity(((nu + 1) * (nv + 1)) as usize);
        let mut uvs = Vec::with_capacity(positions.capacity());
        for j in 0..=nv {
            for i in 0..=nu {
                let uv = DVec2::new(i as f64 / nu as f64, j as f64 / nv as f64);
                positions.push(point(uv.x, uv.y));
                uvs.push(uv);
            }
        }
        let mut triangles = Vec::with_capacity((2 * nu * nv) as usize);
        let idx = |i: u32, j: u32| j * (nu + 1) + i;
        for j in 0..nv {
            for i in 0..nu {
                triangles.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
                triangles.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
            }
        }
        TriangleMesh {
            positions,
            uvs: Some(uvs),
            triangles,
        }
    }

    /// A regular heightfield `z = height(x, y)` on `nx x ny` cells of `spacing_m`, starting at
    /// `origin` (x east, y north), UVs spanning [0, 1] over the whole grid.
    pub fn heightfield(
        origin: DVec2,
        nx: u32,
        ny: u32,
        spacing_m: f64,
        height: impl Fn(f64, f64) -> f64,
    ) -> Self {
        TriangleMesh::grid(nx, ny, |u, v| {
            // Exact grid coordinates: origin + index * spacing.
            let x = origin.x + (u * nx as f64).round() * spacing_m;
            let y = origin.y + (v * ny as f64).round() * spacing_m;
            DVec3::new(x, y, height(x, y))
        })
    }

    /// A flat disc of `segments` triangles around `center`, facing `normal`.
    pub fn disc(center: DVec3, normal: DVec3, radius_m: f64, segments: u32) -> Self {
        let n = normal.normalize();
        let a = n.any_orthonormal_vector();
        let b = n.cross(a);
        let mut positions = vec![center];
        for k in 0..segments {
            let phi = std::f64::consts::TAU * k as f64 / segments as f64;
            positions.push(center + radius_m * (phi.cos() * a + phi.sin() * b));
        }
        let triangles = (0..segments)
            .map(|k| [0, 1 + k, 1 + (k + 1) % segments])
            .collect();
        TriangleMesh {
            positions,
            uvs: None,
            triangles,
        }
    }
}

/// Surface colour before lighting (linear RGB reflectance in [0, 1]).
#[derive(Debug, Clone, PartialEq)]
pub enum Albedo {
    Constant([f32; 3]),
    /// Layers composited bottom first: `c = alpha * layer + (1 - alpha) * c`.
    Layered(Vec<TextureLayer>),
}

/// How a surface responds to light.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shading {
    /// Perfectly diffuse: `albedo * (sun * cos(theta) * visible + ambient)`.
    Lambertian,
    /// Emits its albedo regardless of light (Blender's "shadeless").
    Shadeless,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub albedo: Albedo,
    pub shading: Shading,
}

/// Index into the scene's material list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaterialId(pub u32);

/// Index of an object (one added mesh) in the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObjectId(pub u32);

/// A directional light: parallel rays, with ray-traced cast shadows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sun {
    /// Unit vector from the scene towards the sun (world frame); `(0, 0, 1)` is a sun at the
    /// zenith, lighting straight down.
    pub direction_to_sun: DVec3,
    /// Irradiance scale (the paper: 1).
    pub intensity: f32,
    pub color: [f32; 3],
}

/// The paper's lighting: sun intensity 1, white; ambient 0.25, white.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    pub sun: Option<Sun>,
    pub ambient_intensity: f32,
    pub ambient_color: [f32; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            sun: Some(Sun {
                direction_to_sun: DVec3::Z,
                intensity: 1.0,
                color: [1.0; 3],
            }),
            ambient_intensity: 0.25,
            ambient_color: [1.0; 3],
        }
    }
}

/// Accumulates meshes, materials and textures; [`SceneBuilder::build`] makes the BVH.
#[derive(Debug, Default)]
pub struct SceneBuilder {
    vertices: Vec<[DVec3; 3]>,
    uvs: Vec<[DVec2; 3]>,
    triangle_object: Vec<u32>,
    object_material: Vec<u32>,
    materials: Vec<Material>,
    textures: Vec<Texture>,
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add_texture(&mut self, texture: Texture) -> TextureId {
        self.textures.push(texture);
        TextureId(self.textures.len() as u32 - 1)
    }

    pub fn add_material(&mut self, material: Material) -> MaterialId {
        if let Albedo::Layered(layers) = &material.albedo {
            for l in layers {
                assert!(
                    (l.texture.0 as usize) < self.textures.len(),
                    "material refers to texture {} not added",
                    l.texture.0
                );
            }
        }
        self.materials.push(material);
        MaterialId(self.materials.len() as u32 - 1)
    }

    pub fn add_mesh(&mut self, mesh: &TriangleMesh, material: MaterialId) -> ObjectId {
        assert!(
            (material.0 as usize) < self.materials.len(),
            "mesh refers to material {} not added",
            material.0
        );
        let object = self.object_material.len() as u32;
        self.object_material.push(material.0);
        for t in &mesh.triangles {
            let v = t.map(|i| mesh.positions[i as usize]);
            let uv = match &mesh.uvs {
                Some(uvs) => t.map(|i| uvs[i as usize]),
                None => [DVec2::ZERO; 3],
            };
            self.vertices.push(v);
            self.uvs.push(uv);
            self.triangle_object.push(object);
        }
        ObjectId(object)
    }

    pub fn build(self, lighting: Lighting) -> Scene {
        let bvh = Bvh::build(&self.vertices);
        let normals = self
            .vertices
            .iter()
            .map(|v| {
                let n = (v[1] - v[0]).cross(v[2] - v[0]);
                let l = n.length();
                if l > 0.0 { n / l } else { DVec3::Z }
            })
            .collect();
        Scene {
            bvh,
            vertices: self.vertices,
            normals,
            uvs: self.uvs,
            triangle_object: self.triangle_object,
            object_material: self.object_material,
            materials: self.materials,
            textures: self.textures,
            lighting,
        }
    }
}

/// A scene ready to render: triangles (in the order they were added), their BVH, materials,
/// textures and lighting.
#[derive(Debug)]
pub struct Scene {
    bvh: Bvh,
    vertices: Vec<[DVec3; 3]>,
    /// Unit geometric normal per triangle, from the winding `(v1 - v0) x (v2 - v0)`.
    normals: Vec<DVec3>,
    uvs: Vec<[DVec2; 3]>,
    triangle_object: Vec<u32>,
    object_material: Vec<u32>,
    materials: Vec<Material>,
    textures: Vec<Texture>,
    pub lighting: Lighting,
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.vertices.len()
    }

    pub fn triangle(&self, id: u32) -> [DVec3; 3] {
        self.vertices[id as usize]
    }

    pub fn object_of_triangle(&self, id: u32) -> ObjectId {
        ObjectId(self.triangle_object[id as usize])
    }

    pub fn geometric_normal(&self, id: u32) -> DVec3 {
        self.normals[id as usize]
    }

    /// The geometric normal of the side of triangle `id` that a ray along `direction` sees
    /// (surfaces are two-sided).
    pub fn facing_normal(&self, id: u32, direction: DVec3) -> DVec3 {
        let n = self.normals[id as usize];
        if n.dot(direction) > 0.0 { -n } else { n }
    }

    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.bvh.intersect(ray, 0.0, f64::INFINITY)
    }

    /// Closest hits of four rays traversed as one packet; lane k equals `intersect(&rays[k])`.
    pub fn intersect4(&self, rays: &[Ray; 4]) -> [Option<Hit>; 4] {
        self.bvh.intersect4(rays, 0.0)
    }

    pub fn occluded(&self, ray: &Ray, t_max: f64) -> bool {
        self.bvh.occluded(ray, 0.0, t_max)
    }

    /// The world point of a hit.
    pub fn hit_point(&self, hit: &Hit) -> DVec3 {
        let v = &self.vertices[hit.triangle as usize];
        (1.0 - hit.b1 - hit.b2) * v[0] + hit.b1 * v[1] + hit.b2 * v[2]
    }

    fn albedo(&self, material: &Material, hit: &Hit) -> [f32; 3] {
        match &material.albedo {
            Albedo::Constant(c) => *c,
            Albedo::Layered(layers) => {
                let uv = &self.uvs[hit.triangle as usize];
                let p = (1.0 - hit.b1 - hit.b2) * uv[0] + hit.b1 * uv[1] + hit.b2 * uv[2];
                let mut c = [0f32; 3];
                for l in layers {
                    let t = self.textures[l.texture.0 as usize]
                        .sample(p.x * l.tiling[0], p.y * l.tiling[1]);
                    for k in 0..3 {
                        c[k] = l.alpha * t[k] + (1.0 - l.alpha) * c[k];
                    }
                }
                c
            }
        }
    }

    /// Linear radiance leaving the hit point towards the ray origin.
    pub fn shade(&self, ray: &Ray, hit: &Hit) -> [f32; 3] {
        let terms = self.shade_terms(ray, hit);
        let lit = terms
            .sun
            .as_ref()
            .is_some_and(|(shadow, _)| !self.occluded(shadow, f64::INFINITY));
        terms.radiance(lit)
    }

    /// [`Scene::shade`] of four rays and their hits (`background` where a ray hits nothing),
    /// with the shadow rays traced as one packet. Lane k equals `shade(&rays[k], hit)`.
    pub fn shade4(
        &self,
        rays: &[Ray; 4],
        hits: &[Option<Hit>; 4],
        background: [f32; 3],
    ) -> [[f32; 3]; 4] {
        let terms: [Option<ShadeTerms>; 4] =
            std::array::from_fn(|k| hits[k].as_ref().map(|h| self.shade_terms(&rays[k], h)));
        let no_ray = Ray {
            origin: DVec3::ZERO,
            direction: DVec3::Z,
        };
        let shadow: [Option<Ray>; 4] =
            std::array::from_fn(|k| terms[k].as_ref().and_then(|t| t.sun.map(|(r, _)| r)));
        let active: [bool; 4] = std::array::from_fn(|k| shadow[k].is_some());
        let occluded = match active.iter().filter(|&&a| a).count() {
            0 => [false; 4],
            1 => {
                std::array::from_fn(|k| shadow[k].is_some_and(|r| self.occluded(&r, f64::INFINITY)))
            }
            _ => {
                let packet: [Ray; 4] = std::array::from_fn(|k| shadow[k].unwrap_or(no_ray));
                self.bvh.occluded4(&packet, 0.0, f64::INFINITY, active)
            }
        };
        std::array::from_fn(|k| match &terms[k] {
            Some(t) => t.radiance(active[k] && !occluded[k]),
            None => background,
        })
    }

    /// Everything shading a hit needs but the shadow test.
    fn shade_terms(&self, ray: &Ray, hit: &Hit) -> ShadeTerms {
        let material = &self.materials
            [self.object_material[self.triangle_object[hit.triangle as usize] as usize] as usize];
        let albedo = self.albedo(material, hit);
        if material.shading == Shading::Shadeless {
            return ShadeTerms {
                albedo,
                ambient: None,
                sun: None,
            };
        }
        // Two-sided: the normal of the side the ray sees.
        let n = self.facing_normal(hit.triangle, ray.direction);
        let light = &self.lighting;
        let ambient = [
            light.ambient_intensity * light.ambient_color[0],
            light.ambient_intensity * light.ambient_color[1],
            light.ambient_intensity * light.ambient_color[2],
        ];
        let mut sun_term = None;
        if let Some(sun) = &light.sun {
            let cos_theta = n.dot(sun.direction_to_sun);
            if cos_theta > 0.0 {
                let p = self.hit_point(hit);
                // Offset along the normal, scaled to the coordinate magnitude, so the shadow ray
                // cannot re-hit its own triangle through rounding.
                let eps = 1e-7 * (1.0 + p.abs().max_element());
                let shadow = Ray {
                    origin: p + n * eps,
                    direction: sun.direction_to_sun,
                };
                let e = sun.intensity * cos_theta as f32;
                sun_term = Some((
                    shadow,
                    [e * sun.color[0], e * sun.color[1], e * sun.color[2]],
                ));
            }
        }
        ShadeTerms {
            albedo,
            ambient: Some(ambient),
            sun: sun_term,
        }
    }
}

/// A hit's shading before its shadow test: albedo, ambient irradiance (None: shadeless) and,
/// where the sun is above the surface, the shadow ray and the sun's irradiance.
struct ShadeTerms {
    albedo: [f32; 3],
    ambient: Option<[f32; 3]>,
    sun: Option<(Ray, [f32; 3])>,
}

impl ShadeTerms {
    /// The radiance, with the sun's term if the shadow ray is free (`lit`).
    fn radiance(&self, lit: bool) -> [f32; 3] {
        let Some(mut irradiance) = self.ambient else {
            return self.albedo;
        };
        if let (true, Some((_, sun))) = (lit, &self.sun) {
            for k in 0..3 {
                irradiance[k] += sun[k];
            }
        }
        [
            self.albedo[0] * irradiance[0],
            self.albedo[1] * irradiance[1],
            self.albedo[2] * irradiance[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::{TextureFilter, TextureWrap};

    #[test]
    fn layers_blend_bottom_first_with_alpha() {
        // A red base at alpha 1 under a 2 x 2 white/black tile repeated 10 times at alpha 0.15,
        // as the paper lays grass over its aerial image.
        let mut b = SceneBuilder::new();
        let base = b.add_texture(Texture::new(
            1,
            1,
            vec![[255, 0, 0]],
            TextureFilter::Nearest,
            TextureWrap::Repeat,
        ));
        let tile = b.add_texture(Texture::checkerboard(
            2,
            TextureFilter::Nearest,
            TextureWrap::Repeat,
        ));
        let m = b.add_material(Material {
            albedo: Albedo::Layered(vec![
                TextureLayer {
                    texture: base,
                    tiling: [1.0, 1.0],
                    alpha: 1.0,
                },
                TextureLayer {
                    texture: tile,
                    tiling: [10.0, 10.0],
                    alpha: 0.15,
                },
            ]),
            shading: Shading::Shadeless,
        });
        b.add_mesh(
            &TriangleMesh::quad(DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y),
            m,
        );
        let scene = b.build(Lighting::default());
        let ray_at = |x: f64, y: f64| Ray {
            origin: DVec3::new(x, y, 1.0),
            direction: DVec3::NEG_Z,
        };
        // u = 0.01 -> tile u 0.1 (white column), v = 0.99 -> tile v 9.9 (top row): white.
        let r = ray_at(0.01, 0.99);
        let c = scene.shade(&r, &scene.intersect(&r).unwrap());
        assert!(
            (c[0] - 1.0).abs() < 1e-6 && (c[1] - 0.15).abs() < 1e-6 && (c[2] - 0.15).abs() < 1e-6,
            "{c:?}"
        );
        // One tile texel to the right (tile u 0.6): black.
        let r = ray_at(0.06, 0.99);
        let c = scene.shade(&r, &scene.intersect(&r).unwrap());
        assert!((c[0] - 0.85).abs() < 1e-6 && c[1].abs() < 1e-6, "{c:?}");
    }

    #[test]
    fn shadeless_ignores_light_and_lambertian_follows_cosine() {
        let mut b = SceneBuilder::new();
        let lit = b.add_material(Material {
            albedo: Albedo::Constant([0.8; 3]),
            shading: Shading::Lambertian,
        });
        b.add_mesh(
            &TriangleMesh::quad(
                DVec3::new(-1.0, -1.0, 0.0),
                DVec3::new(1.0, -1.0, 0.0),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(-1.0, 1.0, 0.0),
            ),
            lit,
        );
        let t = 60f64.to_radians();
        let sun = Sun {
            direction_to_sun: DVec3::new(t.sin(), 0.0, t.cos()),
            intensity: 2.0,
            color: [1.0, 0.5, 0.25],
        };
        let scene = b.build(Lighting {
            sun: Some(sun),
            ambient_intensity: 0.1,
            ambient_color: [1.0; 3],
        });
        let r = Ray {
            origin: DVec3::new(0.0, 0.0, 3.0),
            direction: DVec3::NEG_Z,
        };
        let c = scene.shade(&r, &scene.intersect(&r).unwrap());
        for (k, col) in [1.0f32, 0.5, 0.25].iter().enumerate() {
            let expected = 0.8 * (2.0 * 0.5 * col + 0.1);
            assert!((c[k] - expected).abs() < 1e-6, "{c:?}");
        }
    }
}
