//! Sparse voxel grid keyed by integer coordinates (how objects store their points: 1 cm voxels
//! with averaged colour and an observation count), and voxel downsampling of point clouds.
//!
//! Keys are voxel centres, not corners: `key = floor(p / s + 0.5)` and `centre = key * s`, both
//! computed in `f64` so `f32` rounding never moves a point across a voxel boundary (the key is
//! evaluated as `floor((p + s/2) / s)`, Open3D's arithmetic, so the two agree even for a
//! point exactly on a voxel face).

use super::GeometryError;
use super::boxes::Aabb;
use super::cloud::PointCloud;
use super::math::{Point3, Real, Vec3};
use super::normals::DEFAULT_NORMAL;
use rustc_hash::FxHashMap;

/// Integer voxel coordinates (x, y, z).
pub type VoxelKey = [i32; 3];

/// Keys span `[-KEY_LIMIT, KEY_LIMIT)` on each axis (21 bits, packed into one `u64`): about
/// +-10 km at 1 cm voxels.
pub const KEY_LIMIT: i64 = 1 << 20;
const KEY_BITS: u32 = 21;
const KEY_MASK: u64 = (1 << KEY_BITS) - 1;

/// Packs a key into a `u64` whose integer order is the lexicographic (x, y, z) order.
#[inline]
fn pack(k: VoxelKey) -> u64 {
    let c = |v: i32| ((v as i64 + KEY_LIMIT) as u64) & KEY_MASK;
    (c(k[0]) << (2 * KEY_BITS)) | (c(k[1]) << KEY_BITS) | c(k[2])
}

#[inline]
fn unpack(p: u64) -> VoxelKey {
    let c = |v: u64| ((v & KEY_MASK) as i64 - KEY_LIMIT) as i32;
    [c(p >> (2 * KEY_BITS)), c(p >> KEY_BITS), c(p)]
}

/// One axis of a key; `Err` when outside the key range.
#[inline]
fn key_axis(c: Real, voxel_size: f64) -> Result<i64, GeometryError> {
    // Evaluated as Open3D does for a grid whose minimum corner is the origin,
    // (p - (0 - s/2)) / s, so both bin a point lying exactly on a voxel face alike.
    let v = (c as f64 + voxel_size * 0.5) / voxel_size;
    if v >= -(KEY_LIMIT as f64) && v < KEY_LIMIT as f64 {
        // floor() by truncation (exact in this range): f64::floor is a libm call on the
        // x86-64 baseline, and this runs once per axis per point.
        let t = v as i64;
        Ok(if (t as f64) > v { t - 1 } else { t })
    } else {
        Err(GeometryError::VoxelKeyOutOfRange {
            coordinate: c as f64,
            voxel_size,
            limit: KEY_LIMIT,
        })
    }
}

/// The key of the voxel containing `p`: `Ok(None)` for a non-finite point (it belongs to no
/// voxel), an error when the point is beyond the key range.
#[inline]
pub fn voxel_key(p: &Point3, voxel_size: f64) -> Result<Option<VoxelKey>, GeometryError> {
    if !super::is_finite_point(p) {
        return Ok(None);
    }
    Ok(Some([
        key_axis(p.x, voxel_size)? as i32,
        key_axis(p.y, voxel_size)? as i32,
        key_axis(p.z, voxel_size)? as i32,
    ]))
}

#[inline]
fn packed_key(p: &Point3, voxel_size: f64) -> Result<Option<u64>, GeometryError> {
    Ok(voxel_key(p, voxel_size)?.map(pack))
}

/// The centre of voxel `key`.
pub fn voxel_centre(key: VoxelKey, voxel_size: f64) -> Point3 {
    Point3::new(
        (key[0] as f64 * voxel_size) as Real,
        (key[1] as f64 * voxel_size) as Real,
        (key[2] as f64 * voxel_size) as Real,
    )
}

/// What a voxel remembers: the mean colour of the points that fell in it and how many there
/// were (the weight of the voxel when grids are merged).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Voxel {
    /// Mean RGB in [0, 1].
    pub rgb: [Real; 3],
    /// Points averaged into this voxel.
    pub count: u32,
}

impl Voxel {
    /// Adds one point's colour to the running mean.
    #[inline]
    fn add(&mut self, rgb: [Real; 3]) {
        self.count = self.count.saturating_add(1);
        let w = 1.0 / self.count as Real;
        for (m, c) in self.rgb.iter_mut().zip(rgb) {
            *m += (c - *m) * w;
        }
    }

    /// Weighted mean of two voxels.
    fn combine(&mut self, other: &Voxel) {
        let (a, b) = (self.count as f64, other.count as f64);
        let n = a + b;
        if n == 0.0 {
            return;
        }
        for (m, c) in self.rgb.iter_mut().zip(other.rgb) {
            *m = ((*m as f64 * a + c as f64 * b) / n) as Real;
        }
        self.count = self.count.saturating_add(other.count);
    }
}

/// A sparse voxel grid. Iteration helpers whose names do not say `unsorted` return voxels in
/// key order, so outputs are deterministic.
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelGrid {
    voxel_size: Real,
    voxels: FxHashMap<u64, Voxel>,
}

impl VoxelGrid {
    /// An empty grid of voxel edge `voxel_size` metres.
    pub fn new(voxel_size: Real) -> Result<Self, GeometryError> {
        super::check_positive("voxel_size_m", voxel_size as f64)?;
        Ok(Self {
            voxel_size,
            voxels: FxHashMap::default(),
        })
    }

    /// A grid holding every finite point of `cloud`.
    pub fn from_cloud(cloud: &PointCloud, voxel_size: Real) -> Result<Self, GeometryError> {
        let mut g = Self::new(voxel_size)?;
        g.insert_cloud(cloud)?;
        Ok(g)
    }

    /// Voxel edge, metres.
    pub fn voxel_size(&self) -> Real {
        self.voxel_size
    }

    fn size_f64(&self) -> f64 {
        self.voxel_size as f64
    }

    /// Key of the voxel containing `p` (see [`voxel_key`]).
    pub fn key_of(&self, p: &Point3) -> Result<Option<VoxelKey>, GeometryError> {
        voxel_key(p, self.size_f64())
    }

    /// Centre of voxel `key`.
    pub fn centre(&self, key: VoxelKey) -> Point3 {
        voxel_centre(key, self.size_f64())
    }

    /// Adds a point with colour; returns `false` (and changes nothing) for a non-finite point.
    pub fn insert(&mut self, p: &Point3, rgb: [Real; 3]) -> Result<bool, GeometryError> {
        let Some(k) = packed_key(p, self.size_f64())? else {
            return Ok(false);
        };
        self.voxels
            .entry(k)
            .or_insert(Voxel {
                rgb: [0.0; 3],
                count: 0,
            })
            .add(rgb);
        Ok(true)
    }

    /// Adds every finite point of `cloud`; returns how many were added. On an out-of-range
    /// point nothing of the cloud is added.
    pub fn insert_cloud(&mut self, cloud: &PointCloud) -> Result<usize, GeometryError> {
        let s = self.size_f64();
        let mut keys = Vec::with_capacity(cloud.len());
        for (i, p) in cloud.positions.iter().enumerate() {
            if let Some(k) = packed_key(p, s)? {
                keys.push((k, i));
            }
        }
        for &(k, i) in &keys {
            let rgb = cloud.colors.get(i).copied().unwrap_or([0.5; 3]);
            self.voxels
                .entry(k)
                .or_insert(Voxel {
                    rgb: [0.0; 3],
                    count: 0,
                })
                .add(rgb);
        }
        Ok(keys.len())
    }

    /// Adds `other`'s voxels: shared voxels average their colours weighted by counts.
    pub fn merge(&mut self, other: &VoxelGrid) -> Result<(), GeometryError> {
        if self.voxel_size != other.voxel_size {
            return Err(GeometryError::VoxelSizeMismatch {
                left: self.voxel_size,
                right: other.voxel_size,
            });
        }
        for (k, v) in &other.voxels {
            match self.voxels.get_mut(k) {
                Some(mine) => mine.combine(v),
                None => {
                    self.voxels.insert(*k, *v);
                }
            }
        }
        Ok(())
    }

    /// Number of occupied voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// True when no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Sum of the counts of all voxels.
    pub fn total_count(&self) -> u64 {
        self.voxels.values().map(|v| v.count as u64).sum()
    }

    /// The voxel at `key`, if occupied.
    pub fn get(&self, key: VoxelKey) -> Option<&Voxel> {
        self.voxels.get(&pack(key))
    }

    /// True when `key` is occupied.
    pub fn contains(&self, key: VoxelKey) -> bool {
        self.voxels.contains_key(&pack(key))
    }

    /// True when the voxel containing `p` is occupied (false for non-finite or out-of-range
    /// points, which no voxel contains).
    pub fn contains_point(&self, p: &Point3) -> bool {
        matches!(packed_key(p, self.size_f64()), Ok(Some(k)) if self.voxels.contains_key(&k))
    }

    /// Removes and returns the voxel at `key`.
    pub fn remove(&mut self, key: VoxelKey) -> Option<Voxel> {
        self.voxels.remove(&pack(key))
    }

    /// Keeps only the voxels for which `keep(key, voxel)` is true.
    pub fn retain(&mut self, mut keep: impl FnMut(VoxelKey, &Voxel) -> bool) {
        self.voxels.retain(|k, v| keep(unpack(*k), v));
    }

    /// Occupied voxels in hash order (cheap; do not let this order reach an output).
    pub fn iter_unsorted(&self) -> impl Iterator<Item = (VoxelKey, &Voxel)> + '_ {
        self.voxels.iter().map(|(k, v)| (unpack(*k), v))
    }

    fn packed_sorted(&self) -> Vec<(u64, Voxel)> {
        let mut v: Vec<(u64, Voxel)> = self.voxels.iter().map(|(k, v)| (*k, *v)).collect();
        v.sort_unstable_by_key(|(k, _)| *k);
        v
    }

    /// Occupied voxels in key order (x, then y, then z).
    pub fn sorted(&self) -> Vec<(VoxelKey, Voxel)> {
        self.packed_sorted()
            .into_iter()
            .map(|(k, v)| (unpack(k), v))
            .collect()
    }

    /// Keys of the occupied voxels in key order.
    pub fn keys_sorted(&self) -> Vec<VoxelKey> {
        let mut v: Vec<u64> = self.voxels.keys().copied().collect();
        v.sort_unstable();
        v.into_iter().map(unpack).collect()
    }

    /// Centres of the occupied voxels in key order.
    pub fn centres_sorted(&self) -> Vec<Point3> {
        self.keys_sorted()
            .into_iter()
            .map(|k| self.centre(k))
            .collect()
    }

    /// The grid as a cloud: one point per voxel at its centre with its mean colour, in key
    /// order.
    pub fn to_cloud(&self) -> PointCloud {
        let sorted = self.packed_sorted();
        let mut cloud = PointCloud::with_capacity(sorted.len());
        for (k, v) in sorted {
            cloud.positions.push(self.centre(unpack(k)));
            cloud.colors.push(v.rgb);
        }
        cloud
    }

    /// The box covered by the occupied voxels (centres +- half a voxel); `None` when empty.
    pub fn aabb(&self) -> Option<Aabb> {
        let mut it = self.voxels.keys().map(|k| unpack(*k));
        let first = it.next()?;
        let (lo, hi) = it.fold((first, first), |(mut lo, mut hi), k| {
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
            (lo, hi)
        });
        let half = Vec3::repeat(self.voxel_size * 0.5);
        Some(Aabb {
            min: self.centre(lo) - half,
            max: self.centre(hi) + half,
        })
    }
}

/// Voxel downsampling: one point per occupied voxel at the mean of its points, with their
/// mean colour (and normalised mean normal when the cloud has normals), in key order.
/// Non-finite points are dropped. Occupied voxels and means are the same as Open3D's
/// `voxel_down_sample` whenever the cloud's minimum corner lies on a voxel centre (Open3D
/// anchors its grid at `min_bound - s/2`, this grid at the origin); each voxel sums its
/// points in input order, as Open3D does.
///
/// Sort-based grouping: (key, index) pairs are radix-sorted on a compact key (the voxel's
/// rank in the cloud's key box), then each run of equal keys is summed. The loads of the
/// summing pass are independent of each other, so they overlap in memory, unlike the
/// dependent chain of a hash-map probe per point (measured 25-40 % slower on the 1 M-point
/// bench set). A cloud whose key box exceeds 2^32 voxels falls back to a comparison sort.
pub fn voxel_downsample(cloud: &PointCloud, voxel_size: f64) -> Result<PointCloud, GeometryError> {
    super::check_positive("voxel_size_m", voxel_size)?;
    let n = cloud.len();
    if n > u32::MAX as usize {
        return Err(GeometryError::TooManyPoints {
            count: n,
            max: u32::MAX as usize,
        });
    }
    let mut keys: Vec<Option<VoxelKey>> = Vec::with_capacity(n);
    let (mut lo, mut hi) = ([i32::MAX; 3], [i32::MIN; 3]);
    for p in &cloud.positions {
        let k = voxel_key(p, voxel_size)?;
        if let Some(k) = k {
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
        }
        keys.push(k);
    }
    let span = |a: usize| (hi[a] as i64 - lo[a] as i64 + 1).max(1) as u64;
    let cells = span(0).saturating_mul(span(1)).saturating_mul(span(2));
    let mut out = PointCloud::with_capacity(n / 4);
    let mut normals = cloud.normals.as_ref().map(|_| Vec::with_capacity(n / 4));
    let mut emit = |mean: VoxelMean| {
        out.positions.push(mean.position);
        out.colors.push(mean.rgb);
        if let Some(ns) = normals.as_mut() {
            ns.push(mean.normal);
        }
    };
    if cells <= 1 << 32 {
        // Compact key: rank of the voxel in the key box, lexicographic like the keys.
        let (sy, sz) = (span(1), span(2));
        let mut pairs: Vec<u64> = keys
            .iter()
            .enumerate()
            .filter_map(|(i, k)| {
                k.map(|k| {
                    let r = |a: usize| (k[a] as i64 - lo[a] as i64) as u64;
                    (((r(0) * sy + r(1)) * sz + r(2)) << 32) | i as u64
                })
            })
            .collect();
        drop(keys);
        let key_bits = 64 - (cells - 1).leading_zeros();
        radix_sort_high(&mut pairs, key_bits);
        for run in pairs.chunk_by(|a, b| a >> 32 == b >> 32) {
            emit(voxel_mean(cloud, run.iter().map(|&x| x as u32 as usize)));
        }
    } else {
        let mut pairs: Vec<(u64, u32)> = keys
            .iter()
            .enumerate()
            .filter_map(|(i, k)| k.map(|k| (pack(k), i as u32)))
            .collect();
        drop(keys);
        pairs.sort_unstable();
        for run in pairs.chunk_by(|a, b| a.0 == b.0) {
            emit(voxel_mean(cloud, run.iter().map(|&(_, i)| i as usize)));
        }
    }
    out.normals = normals;
    Ok(out)
}

/// Mean position, colour and normal of the points of one voxel.
struct VoxelMean {
    position: Point3,
    rgb: [Real; 3],
    normal: Vec3,
}

/// Sums in `f64`, in the order given (input order: the sorts are stable).
#[inline]
fn voxel_mean(cloud: &PointCloud, run: impl Iterator<Item = usize>) -> VoxelMean {
    let (mut c, mut pos, mut rgb, mut nrm) = (0u32, [0.0f64; 3], [0.0f64; 3], Vec3::zeros());
    for i in run {
        c += 1;
        let p = &cloud.positions[i];
        pos[0] += p.x as f64;
        pos[1] += p.y as f64;
        pos[2] += p.z as f64;
        if let Some(col) = cloud.colors.get(i) {
            rgb[0] += col[0] as f64;
            rgb[1] += col[1] as f64;
            rgb[2] += col[2] as f64;
        }
        if let Some(nv) = cloud.normals.as_ref().and_then(|ns| ns.get(i)) {
            nrm += nv;
        }
    }
    let inv = 1.0 / c.max(1) as f64;
    let m = |v: f64| (v * inv) as Real;
    let norm = nrm.norm();
    VoxelMean {
        position: Point3::new(m(pos[0]), m(pos[1]), m(pos[2])),
        rgb: [m(rgb[0]), m(rgb[1]), m(rgb[2])],
        normal: if norm > 0.0 && norm.is_finite() {
            nrm / norm
        } else {
            DEFAULT_NORMAL
        },
    }
}

/// Stable LSD radix sort of `v` by bits `32 .. 32 + key_bits` (the low 32 bits ride along),
/// in passes of at most 11 bits.
fn radix_sort_high(v: &mut Vec<u64>, key_bits: u32) {
    if v.len() < 2 || key_bits == 0 {
        return;
    }
    let passes = key_bits.div_ceil(11);
    let bits = key_bits.div_ceil(passes);
    let mask = (1u64 << bits) - 1;
    let mut tmp = vec![0u64; v.len()];
    let mut counts = vec![0usize; 1 << bits];
    for pass in 0..passes {
        let shift = 32 + pass * bits;
        counts.fill(0);
        for &x in v.iter() {
            counts[((x >> shift) & mask) as usize] += 1;
        }
        let mut sum = 0;
        for c in counts.iter_mut() {
            let here = *c;
            *c = sum;
            sum += here;
        }
        for &x in v.iter() {
            let b = ((x >> shift) & mask) as usize;
            tmp[counts[b]] = x;
            counts[b] += 1;
        }
        std::mem::swap(v, &mut tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_centred() -> Result<(), GeometryError> {
        let s = 0.01;
        assert_eq!(voxel_key(&Point3::new(0.0, 0.0, 0.0), s)?, Some([0, 0, 0]));
        assert_eq!(
            voxel_key(&Point3::new(0.0049, -0.0049, 0.0051), s)?,
            Some([0, 0, 1])
        );
        assert_eq!(
            voxel_key(&Point3::new(-0.0051, 0.0149, 1.0), s)?,
            Some([-1, 1, 100])
        );
        assert_eq!(voxel_centre([-1, 1, 100], s), Point3::new(-0.01, 0.01, 1.0));
        assert_eq!(voxel_key(&Point3::new(f32::NAN, 0.0, 0.0), s)?, None);
        assert!(matches!(
            voxel_key(&Point3::new(1e5, 0.0, 0.0), s),
            Err(GeometryError::VoxelKeyOutOfRange { .. })
        ));
        // Packing keeps lexicographic order and round-trips at the range ends.
        for k in [[-(1 << 20), 0, (1 << 20) - 1], [5, -7, 9], [0, 0, 0]] {
            assert_eq!(unpack(pack(k)), k);
        }
        assert!(pack([0, 5, 9]) < pack([1, -5, -9]));
        assert!(pack([0, -1, 9]) < pack([0, 0, -9]));
        Ok(())
    }

    #[test]
    fn grid_averages_colours_and_counts() -> Result<(), GeometryError> {
        let mut g = VoxelGrid::new(0.1)?;
        assert!(g.insert(&Point3::new(0.01, 0.0, 0.0), [1.0, 0.0, 0.0])?);
        assert!(g.insert(&Point3::new(-0.02, 0.04, 0.0), [0.0, 1.0, 0.0])?);
        assert!(g.insert(&Point3::new(0.3, 0.0, 0.0), [0.2, 0.2, 0.2])?);
        assert!(!g.insert(&Point3::new(f32::NAN, 0.0, 0.0), [0.0; 3])?);
        assert_eq!(g.len(), 2);
        assert_eq!(g.total_count(), 3);
        let v = g.get([0, 0, 0]).expect("occupied");
        assert_eq!(v.count, 2);
        assert!((v.rgb[0] - 0.5).abs() < 1e-6 && (v.rgb[1] - 0.5).abs() < 1e-6);
        assert_eq!(g.keys_sorted(), vec![[0, 0, 0], [3, 0, 0]]);
        let c = g.centres_sorted();
        assert!((c[1] - Point3::new(0.3, 0.0, 0.0)).norm() < 1e-6);
        assert!(g.contains_point(&Point3::new(0.34, 0.0, 0.049)));
        assert!(!g.contains_point(&Point3::new(0.36, 0.0, 0.0)));
        let b = g.aabb().expect("non-empty");
        assert!((b.min - Point3::new(-0.05, -0.05, -0.05)).norm() < 1e-6);
        assert!((b.max - Point3::new(0.35, 0.05, 0.05)).norm() < 1e-6);
        let cloud = g.to_cloud();
        assert_eq!(cloud.len(), 2);
        assert_eq!(cloud.colors[1], [0.2, 0.2, 0.2]);
        assert_eq!(g.remove([3, 0, 0]).map(|v| v.count), Some(1));
        assert!(!g.contains([3, 0, 0]));
        Ok(())
    }

    #[test]
    fn merge_weights_by_count() -> Result<(), GeometryError> {
        let mut a = VoxelGrid::new(0.01)?;
        let mut b = VoxelGrid::new(0.01)?;
        for _ in 0..3 {
            a.insert(&Point3::origin(), [1.0, 1.0, 1.0])?;
        }
        b.insert(&Point3::origin(), [0.0, 0.0, 0.0])?;
        b.insert(&Point3::new(0.05, 0.0, 0.0), [0.5, 0.5, 0.5])?;
        a.merge(&b)?;
        assert_eq!(a.len(), 2);
        let v = a.get([0, 0, 0]).expect("shared");
        assert_eq!(v.count, 4);
        assert!((v.rgb[0] - 0.75).abs() < 1e-6);
        let c = VoxelGrid::new(0.02)?;
        assert!(matches!(
            a.merge(&c),
            Err(GeometryError::VoxelSizeMismatch { .. })
        ));
        a.retain(|k, _| k[0] == 0);
        assert_eq!(a.sorted().len(), 1);
        Ok(())
    }

    #[test]
    fn downsample_known_answer() -> Result<(), GeometryError> {
        let mut cloud = PointCloud::new();
        cloud.push(Point3::new(0.0, 0.0, 0.0), [0.0, 0.0, 0.0]);
        cloud.push(Point3::new(0.004, 0.002, 0.0), [1.0, 0.0, 0.0]);
        cloud.push(Point3::new(0.02, 0.0, 0.0), [0.0, 1.0, 0.0]);
        cloud.push(Point3::new(-0.01, 0.0, 0.0), [0.0, 0.0, 1.0]);
        cloud.push(Point3::new(f32::NAN, 0.0, 0.0), [1.0, 1.0, 1.0]);
        let d = voxel_downsample(&cloud, 0.01)?;
        assert_eq!(d.len(), 3);
        // Key order: x = -1, 0, 2.
        assert_eq!(d.positions[0], Point3::new(-0.01, 0.0, 0.0));
        assert!((d.positions[1] - Point3::new(0.002, 0.001, 0.0)).norm() < 1e-7);
        assert_eq!(d.colors[1], [0.5, 0.0, 0.0]);
        assert_eq!(d.positions[2], Point3::new(0.02, 0.0, 0.0));
        assert!(d.normals.is_none());
        Ok(())
    }

    /// The plain one-map downsampling the bucketed one must reproduce exactly.
    fn reference_downsample(cloud: &PointCloud, s: f64) -> Vec<(VoxelKey, Point3, [Real; 3])> {
        let mut map: std::collections::BTreeMap<VoxelKey, (u32, [f64; 6])> = Default::default();
        for (p, c) in cloud.positions.iter().zip(&cloud.colors) {
            if let Ok(Some(k)) = voxel_key(p, s) {
                let e = map.entry(k).or_insert((0, [0.0; 6]));
                e.0 += 1;
                let v = [p.x, p.y, p.z, c[0], c[1], c[2]];
                for (sum, x) in e.1.iter_mut().zip(v) {
                    *sum += x as f64;
                }
            }
        }
        map.into_iter()
            .map(|(k, (n, v))| {
                let m = |d: usize| (v[d] / n as f64) as Real;
                (k, Point3::new(m(0), m(1), m(2)), [m(3), m(4), m(5)])
            })
            .collect()
    }

    #[test]
    fn downsample_matches_reference_on_random_clouds() -> Result<(), GeometryError> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for (n, span) in [(50_000, 0.5f32), (30_000, 3.0), (10, 100.0)] {
            let mut cloud = PointCloud::new();
            for _ in 0..n {
                let p = Point3::new(
                    rng.random_range(-span..span),
                    rng.random_range(-span..span),
                    rng.random_range(0.0..span),
                );
                cloud.push(p, [rng.random(), rng.random(), rng.random()]);
            }
            let d = voxel_downsample(&cloud, 0.01)?;
            let r = reference_downsample(&cloud, 0.01);
            assert_eq!(d.len(), r.len());
            for (i, (k, p, c)) in r.iter().enumerate() {
                assert_eq!(voxel_key(&d.positions[i], 0.01)?, Some(*k));
                assert_eq!(d.positions[i], *p);
                assert_eq!(d.colors[i], *c);
            }
        }
        Ok(())
    }

    #[test]
    fn radix_sort_is_a_stable_sort() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for bits in [1u32, 9, 20, 32] {
            let mut v: Vec<u64> = (0..5000u64)
                .map(|i| ((rng.random::<u64>() & ((1u64 << bits) - 1)) << 32) | i)
                .collect();
            let mut expect = v.clone();
            expect.sort_by_key(|x| x >> 32);
            radix_sort_high(&mut v, bits);
            assert_eq!(v, expect, "{bits} bits");
        }
    }

    #[test]
    fn downsample_degenerate_inputs() -> Result<(), GeometryError> {
        assert!(voxel_downsample(&PointCloud::new(), 0.01)?.is_empty());
        let one = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0)]);
        assert_eq!(voxel_downsample(&one, 0.01)?.positions, one.positions);
        let mut same = PointCloud::from_positions(vec![Point3::new(0.5, 0.5, 0.5); 100]);
        same.normals = Some(vec![Vec3::x(); 100]);
        let d = voxel_downsample(&same, 0.01)?;
        assert_eq!(d.len(), 1);
        assert_eq!(d.normals, Some(vec![Vec3::x()]));
        assert!(voxel_downsample(&one, 0.0).is_err());
        assert!(voxel_downsample(&one, f64::NAN).is_err());
        let far = PointCloud::from_positions(vec![Point3::new(0.0, 2e4, 0.0)]);
        assert!(voxel_downsample(&far, 0.01).is_err());
        assert!(VoxelGrid::new(-1.0).is_err());
        Ok(())
    }
}
