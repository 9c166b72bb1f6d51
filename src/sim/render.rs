//! Ray-cast renderer of synthetic homes: one parry3d BVH over every primitive, one ray per
//! pixel (`cast_ray_and_get_normal`), giving textured and simply shaded RGB, depth along the
//! optical axis and the id of the object each pixel sees. Buffers are reused across frames.
//!
//! Primary rays are coherent, so the BVH is walked once per 8x8 tile (against the tile's
//! frustum) rather than once per pixel; each pixel then tests the tile's few primitives in
//! order of distance and stops at the first box farther than its nearest hit.

use super::SimError;
use super::scene::Scene;
use super::shape::{Material, ParryShape};
use crate::geometry::camera::Pinhole;
use crate::geometry::image::{DepthImage, RgbImage};
use crate::geometry::math::{Iso3, Mat3, Point3, Real, Vec3};
use parry3d::bounding_volume::Aabb;
use parry3d::partitioning::{Bvh, BvhBuildStrategy, BvhNode};
use parry3d::query::{Ray, RayCast, RayIntersection};

/// Farthest distance a ray travels, metres (beyond any room).
pub const MAX_RANGE_M: Real = 30.0;

#[derive(Clone, Copy, Debug)]
struct Prim {
    object_id: u32,
    /// `map_from_shape` (parry3d's frame of the shape), split for the inner loop.
    rot: Mat3,
    inv_rot: Mat3,
    t: Vec3,
    /// The light direction in the shape frame (so shading needs no transform).
    light_local: Vec3,
    shape: ParryShape,
    material: Material,
}

impl Prim {
    fn new(object_id: u32, iso: Iso3, shape: ParryShape, material: Material, light: &Vec3) -> Self {
        let rot = iso.rotation.to_rotation_matrix().into_inner();
        let inv_rot = rot.transpose();
        Self {
            object_id,
            rot,
            inv_rot,
            t: iso.translation.vector,
            light_local: inv_rot * light,
            shape,
            material,
        }
    }

    /// The ray in the shape frame.
    #[inline]
    fn ray_in_shape(&self, ray: &Ray) -> Ray {
        Ray::new(
            Point3::from(self.inv_rot * (ray.origin.coords - self.t)),
            self.inv_rot * ray.dir,
        )
    }

    /// parry3d's `cast_local_ray_and_get_normal` on a ray already in the shape frame (the
    /// normal comes back in that frame too).
    #[inline]
    fn cast_local(&self, local: &Ray, max_toi: Real) -> Option<RayIntersection> {
        match &self.shape {
            ParryShape::Cuboid(s) => s.cast_local_ray_and_get_normal(local, max_toi, true),
            ParryShape::Cylinder(s) => s.cast_local_ray_and_get_normal(local, max_toi, true),
            ParryShape::Ball(s) => s.cast_local_ray_and_get_normal(local, max_toi, true),
            ParryShape::Capsule(s) => s.cast_local_ray_and_get_normal(local, max_toi, true),
            ParryShape::Cone(s) => s.cast_local_ray_and_get_normal(local, max_toi, true),
        }
    }

    /// A map-frame cast with the normal in the map frame.
    fn cast(&self, ray: &Ray, max_toi: Real) -> Option<RayIntersection> {
        let mut hit = self.cast_local(&self.ray_in_shape(ray), max_toi)?;
        hit.normal = self.rot * hit.normal;
        Some(hit)
    }
}

/// A ray with its inverse direction, for the slab test of BVH nodes (parry3d's generic
/// `Aabb::cast_local_ray` took 70 % of the render time; this test is a few multiplies).
struct SlabRay {
    origin: [Real; 3],
    inv_dir: [Real; 3],
}

impl SlabRay {
    fn new(ray: &Ray) -> Self {
        Self {
            origin: [ray.origin.x, ray.origin.y, ray.origin.z],
            inv_dir: [1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z],
        }
    }

    /// Distance at which the ray enters the node's box, `Real::MAX` if it misses it within
    /// `best`. Axis-parallel rays give infinities or NaN per axis, which `min`/`max` skip.
    #[inline]
    fn entry(&self, node: &BvhNode, best: Real) -> Real {
        self.entry_box(&node.mins(), &node.maxs(), best)
    }

    #[inline]
    fn entry_aabb(&self, aabb: &Aabb, best: Real) -> Real {
        self.entry_box(&aabb.mins, &aabb.maxs, best)
    }

    #[inline]
    fn entry_box(&self, lo: &Point3, hi: &Point3, best: Real) -> Real {
        if lo.x > hi.x {
            return Real::MAX;
        }
        let (mut t0, mut t1) = (0.0 as Real, best);
        for k in 0..3 {
            let a = (lo[k] - self.origin[k]) * self.inv_dir[k];
            let b = (hi[k] - self.origin[k]) * self.inv_dir[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 <= t1 { t0 } else { Real::MAX }
    }
}

/// The first surface a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub object_id: u32,
    /// Distance along the (unit) ray, metres.
    pub toi: Real,
    /// Unit surface normal in the map frame, facing the ray.
    pub normal: Vec3,
}

/// What a render computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderMode {
    /// Colour, depth and ids.
    Full,
    /// Depth and ids only (visibility checks).
    IdsOnly,
}

/// The images of one render, reused across frames (no allocation per pixel or per frame once
/// the size is set). `ids` holds the object id per pixel, 0 where the ray escapes.
#[derive(Clone, Debug, Default)]
pub struct RenderBuffers {
    pub rgb: RgbImage,
    pub depth: DepthImage,
    pub ids: Vec<u32>,
    rays_cam: Vec<Vec3>,
    rays_for: Option<Pinhole>,
    /// Per tile, (lower bound of the distance to the box, primitive), sorted.
    tile_items: Vec<(Real, u32)>,
    tile_offsets: Vec<usize>,
}

/// Tile edge of the per-tile culling, pixels.
const TILE: u32 = 8;
/// Boxes one ray may enter before it falls back to a plain BVH query.
const MAX_ENTERED: usize = 48;

impl RenderBuffers {
    /// Empty buffers; sized by the first render.
    pub fn new() -> Self {
        Self::default()
    }

    fn prepare(&mut self, cam: &Pinhole) {
        if self.rays_for.as_ref() != Some(cam) {
            self.rays_cam = (0..cam.height)
                .flat_map(|v| (0..cam.width).map(move |u| (u, v)))
                .map(|(u, v)| cam.ray(u as Real, v as Real))
                .collect();
            self.rays_for = Some(*cam);
        }
        let n = cam.width as usize * cam.height as usize;
        if self.ids.len() != n || self.rgb.width != cam.width || self.rgb.height != cam.height {
            self.rgb = RgbImage::new(cam.width, cam.height);
            self.depth = DepthImage::new(cam.width, cam.height);
            self.ids = vec![0; n];
        }
    }
}

/// A scene ready for ray casting.
#[derive(Clone, Debug)]
pub struct Renderer {
    prims: Vec<Prim>,
    aabbs: Vec<Aabb>,
    bvh: Bvh,
}

impl Renderer {
    /// Builds the BVH over every part of every object.
    pub fn new(scene: &Scene) -> Result<Self, SimError> {
        let light = Vec3::new(0.35, 0.25, 0.9).normalize();
        let mut prims = Vec::new();
        let mut leaves = Vec::new();
        for o in &scene.objects {
            for (map_from_part, part) in o.part_poses() {
                if !part.shape.is_valid() {
                    return Err(SimError::InvalidScene {
                        id: o.id,
                        reason: "shape with a non-positive or non-finite size".to_string(),
                    });
                }
                let iso = map_from_part * part.shape.parry_from_part();
                let shape = part.shape.to_parry();
                leaves.push(shape.as_dyn().compute_aabb(&iso));
                prims.push(Prim::new(o.id, iso, shape, part.material, &light));
            }
        }
        if prims.is_empty() {
            return Err(SimError::EmptyScene);
        }
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        Ok(Self {
            prims,
            aabbs: leaves,
            bvh,
        })
    }

    /// Number of primitives in the BVH.
    pub fn primitive_count(&self) -> usize {
        self.prims.len()
    }

    /// The nearest hit of a ray with a unit direction, within `max_toi` metres.
    pub fn cast(&self, origin: &Point3, dir: &Vec3, max_toi: Real) -> Option<Hit> {
        self.cast_prim(&Ray::new(*origin, *dir), max_toi)
            .map(|(i, hit)| self.hit_of(i, &hit, dir))
    }

    fn cast_prim(&self, ray: &Ray, max_toi: Real) -> Option<(usize, RayIntersection)> {
        let slab = SlabRay::new(ray);
        self.bvh
            .find_best(
                max_toi,
                |node: &BvhNode, best| slab.entry(node, best),
                |leaf, best| self.prims[leaf as usize].cast(ray, best),
            )
            .map(|(leaf, hit)| (leaf as usize, hit))
    }

    fn hit_of(&self, prim: usize, hit: &RayIntersection, dir: &Vec3) -> Hit {
        let n = hit.normal;
        let n = if n.dot(dir) > 0.0 { -n } else { n };
        let norm = n.norm();
        Hit {
            object_id: self.prims[prim].object_id,
            toi: hit.time_of_impact,
            normal: if norm > 1e-9 { n / norm } else { -dir },
        }
    }

    /// Colour of a hit at `p` with normal `n`, both in the shape frame: the part's texture
    /// at the hit point (coordinates on the face the normal points out of), lit by a fixed
    /// sky light so a surface looks the same from every view.
    #[inline]
    fn shade(prim: &Prim, p: &Point3, n: &Vec3) -> [u8; 3] {
        let (ax, ay, az) = (n.x.abs(), n.y.abs(), n.z.abs());
        let (s, t) = if ax >= ay && ax >= az {
            (p.y, p.z)
        } else if ay >= az {
            (p.x, p.z)
        } else {
            (p.x, p.y)
        };
        let c = prim.material.color_at(s, t);
        let light = 0.62 + 0.38 * n.dot(&prim.light_local).max(0.0);
        [
            (c[0] * light).clamp(0.0, 255.0) as u8,
            (c[1] * light).clamp(0.0, 255.0) as u8,
            (c[2] * light).clamp(0.0, 255.0) as u8,
        ]
    }

    /// Fills `out.tile_items` / `out.tile_offsets` with the primitives whose boxes meet each
    /// tile's frustum (a BVH walk per tile), nearest first.
    fn bin_tiles(&self, cam: &Pinhole, map_from_camera: &Iso3, out: &mut RenderBuffers) {
        let origin = Point3::from(map_from_camera.translation.vector);
        let rot = map_from_camera.rotation;
        let (tiles_x, tiles_y) = (cam.width.div_ceil(TILE), cam.height.div_ceil(TILE));
        out.tile_items.clear();
        out.tile_offsets.clear();
        out.tile_offsets.push(0);
        let forward = rot * Vec3::z();
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                // Pixel edges of the tile, as slopes x/z and y/z in the optical frame.
                let u0 = (tx * TILE) as Real - 0.5;
                let u1 = ((tx * TILE + TILE).min(cam.width)) as Real - 0.5;
                let v0 = (ty * TILE) as Real - 0.5;
                let v1 = ((ty * TILE + TILE).min(cam.height)) as Real - 0.5;
                let (a0, a1) = ((u0 - cam.cx) / cam.fx, (u1 - cam.cx) / cam.fx);
                let (b0, b1) = ((v0 - cam.cy) / cam.fy, (v1 - cam.cy) / cam.fy);
                // Inward normals of the four side planes and the image plane (through the
                // camera centre): a point p is inside when n . (p - origin) >= 0 for all.
                let planes = [
                    rot * Vec3::new(1.0, 0.0, -a0),
                    rot * Vec3::new(-1.0, 0.0, a1),
                    rot * Vec3::new(0.0, 1.0, -b0),
                    rot * Vec3::new(0.0, -1.0, b1),
                    forward,
                ];
                let start = out.tile_items.len();
                let outside = |lo: &Point3, hi: &Point3| {
                    planes.iter().any(|n| {
                        let pv = Vec3::new(
                            if n.x > 0.0 { hi.x } else { lo.x },
                            if n.y > 0.0 { hi.y } else { lo.y },
                            if n.z > 0.0 { hi.z } else { lo.z },
                        );
                        n.dot(&(pv - origin.coords)) < 0.0
                    })
                };
                for leaf in self.bvh.leaves(|node| {
                    node.mins().x <= node.maxs().x && !outside(&node.mins(), &node.maxs())
                }) {
                    let a = &self.aabbs[leaf as usize];
                    let nearest = origin.coords.sup(&a.mins.coords).inf(&a.maxs.coords);
                    out.tile_items
                        .push(((nearest - origin.coords).norm(), leaf));
                }
                out.tile_items[start..]
                    .sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                out.tile_offsets.push(out.tile_items.len());
            }
        }
    }

    /// Renders one view from `map_from_camera` (optical frame: x right, y down, z forward).
    /// Depth is along the optical axis in metres (0 where the ray escapes).
    pub fn render(
        &self,
        cam: &Pinhole,
        map_from_camera: &Iso3,
        mode: RenderMode,
        out: &mut RenderBuffers,
    ) {
        out.prepare(cam);
        self.bin_tiles(cam, map_from_camera, out);
        let origin = Point3::from(map_from_camera.translation.vector);
        let rot = map_from_camera.rotation.to_rotation_matrix();
        let tiles_x = cam.width.div_ceil(TILE) as usize;
        let w = cam.width as usize;
        // The tile's boxes a ray enters, nearest entry first (reused for every pixel).
        let mut entered = [(0.0 as Real, 0u32); MAX_ENTERED];
        for (i, ray_cam) in out.rays_cam.iter().enumerate() {
            let (u, v) = (i % w, i / w);
            let tile = (v / TILE as usize) * tiles_x + u / TILE as usize;
            let items = &out.tile_items[out.tile_offsets[tile]..out.tile_offsets[tile + 1]];
            let dir = rot * ray_cam;
            let ray = Ray::new(origin, dir);
            let slab = SlabRay::new(&ray);
            let mut n = 0;
            let mut overflow = false;
            for &(near, leaf) in items {
                if near >= MAX_RANGE_M {
                    break;
                }
                let t = slab.entry_aabb(&self.aabbs[leaf as usize], MAX_RANGE_M);
                if t < MAX_RANGE_M {
                    if n == MAX_ENTERED {
                        overflow = true;
                        break;
                    }
                    let mut k = n;
                    while k > 0 && entered[k - 1].0 > t {
                        entered[k] = entered[k - 1];
                        k -= 1;
                    }
                    entered[k] = (t, leaf);
                    n += 1;
                }
            }
            // Cast until the next box starts beyond the nearest hit (usually one cast).
            let mut best = MAX_RANGE_M;
            let mut found: Option<(usize, RayIntersection, Ray)> = None;
            if overflow {
                found = self.cast_prim(&ray, MAX_RANGE_M).map(|(pi, hit)| {
                    let local = self.prims[pi].ray_in_shape(&ray);
                    let local_hit = self.prims[pi]
                        .cast_local(&local, MAX_RANGE_M)
                        .unwrap_or(hit);
                    (pi, local_hit, local)
                });
            } else {
                for &(t, leaf) in &entered[..n] {
                    if t >= best {
                        break;
                    }
                    let prim = &self.prims[leaf as usize];
                    let local = prim.ray_in_shape(&ray);
                    if let Some(hit) = prim.cast_local(&local, best) {
                        best = hit.time_of_impact;
                        found = Some((leaf as usize, hit, local));
                    }
                }
            }
            match found {
                Some((pi, hit, local)) => {
                    let prim = &self.prims[pi];
                    out.ids[i] = prim.object_id;
                    out.depth.data[i] = hit.time_of_impact * ray_cam.z;
                    if mode == RenderMode::Full {
                        let p = local.origin + local.dir * hit.time_of_impact;
                        let nl = if hit.normal.dot(&local.dir) > 0.0 {
                            -hit.normal
                        } else {
                            hit.normal
                        };
                        let rgb = Self::shade(prim, &p, &nl);
                        out.rgb.data[3 * i..3 * i + 3].copy_from_slice(&rgb);
                    }
                }
                None => {
                    out.ids[i] = 0;
                    out.depth.data[i] = 0.0;
                    if mode == RenderMode::Full {
                        out.rgb.data[3 * i..3 * i + 3].copy_from_slice(&[0, 0, 0]);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Object, ObjectKind, Part, Relation, Room, SCENE_VERSION};
    use crate::sim::shape::{Pattern, Shape};
    use approx::assert_relative_eq;

    fn one_box_scene() -> Scene {
        let m = Material {
            base: [200, 0, 0],
            accent: [0, 0, 200],
            pattern: Pattern::Checker,
            scale_m: 0.1,
            salt: 1,
        };
        Scene {
            version: SCENE_VERSION,
            seed: 0,
            room: Room {
                size_x: 4.0,
                size_y: 4.0,
                height: 2.5,
            },
            objects: vec![Object {
                id: 7,
                class: "box".into(),
                kind: ObjectKind::Small,
                pose: Iso3::translation(0.0, 0.0, 2.0),
                parts: vec![Part {
                    shape: Shape::Box {
                        half_extents: [0.5, 0.5, 0.5],
                    },
                    pose: Iso3::identity(),
                    material: m,
                    front: false,
                }],
                parent: None,
                relation: Some(Relation::On),
                hidden: false,
                visible: true,
                front: None,
                surfaces: vec![],
            }],
        }
    }

    #[test]
    fn box_in_front_gives_exact_depth_and_ids() -> Result<(), SimError> {
        let r = Renderer::new(&one_box_scene())?;
        assert_eq!(r.primitive_count(), 1);
        let cam = Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 31.5,
            cy: 23.5,
            width: 64,
            height: 48,
        };
        let mut buf = RenderBuffers::new();
        r.render(&cam, &Iso3::identity(), RenderMode::Full, &mut buf);
        // The box face at z = 1.5 spans +-0.5 m, i.e. +-33 px around the centre: all pixels
        // hit it at depth exactly 1.5 m (depth is along the axis, not along the ray).
        assert!(buf.ids.iter().all(|&id| id == 7));
        for d in &buf.depth.data {
            assert_relative_eq!(*d, 1.5, epsilon = 1e-5);
        }
        // Checker texture: both colours appear.
        let reds = buf.rgb.data.chunks(3).filter(|c| c[0] > c[2]).count();
        assert!(reds > 100 && reds < 64 * 48 - 100, "{reds}");
        // Looking away: nothing.
        let away = Iso3::rotation(Vec3::y() * std::f32::consts::PI);
        r.render(&cam, &away, RenderMode::IdsOnly, &mut buf);
        assert!(buf.ids.iter().all(|&id| id == 0));
        assert!(buf.depth.data.iter().all(|&d| d == 0.0));
        let hit = r
            .cast(&Point3::new(0.0, 0.0, 0.0), &Vec3::z(), 10.0)
            .expect("hit");
        assert_relative_eq!(hit.normal, -Vec3::z(), epsilon = 1e-6);
        Ok(())
    }

    #[test]
    fn empty_scene_is_an_error() {
        let mut s = one_box_scene();
        s.objects.clear();
        assert!(matches!(Renderer::new(&s), Err(SimError::EmptyScene)));
    }
}
