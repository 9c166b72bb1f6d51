//! Footprints for the "on" relation: rasterised xy occupancy of an object, and the support
//! surfaces of a possible parent as convex hulls of the connected pieces of a height band.
//!
//! Why hulls of connected pieces: the part of a table directly under a mug is never seen (the
//! mug hides it), so the table's raw occupancy has a hole exactly where the mug stands and a
//! plain occupancy overlap would be near zero. The convex hull of each connected piece of the
//! table's top fills such holes, yet two separate pieces (two shelf boards side by side, a
//! chair seat and its back) are never bridged.

use crate::geometry::math::Real;
use crate::geometry::voxel::VoxelKey;
use std::collections::{BTreeMap, BTreeSet};

/// A set of xy cells (voxel columns) an object covers, sorted.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Footprint {
    pub cells: Vec<[i32; 2]>,
}

impl Footprint {
    /// The distinct xy columns of a set of voxels.
    pub fn of_keys(keys: &[VoxelKey]) -> Self {
        let set: BTreeSet<[i32; 2]> = keys.iter().map(|k| [k[0], k[1]]).collect();
        Self {
            cells: set.into_iter().collect(),
        }
    }

    /// Number of cells.
    pub fn area_cells(&self) -> usize {
        self.cells.len()
    }
}

/// A convex polygon on the integer cell grid, counter-clockwise, or a degenerate one (a point
/// or a segment) when its piece is collinear.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CellHull {
    pub vertices: Vec<[i32; 2]>,
}

fn cross(o: [i32; 2], a: [i32; 2], b: [i32; 2]) -> i64 {
    (a[0] as i64 - o[0] as i64) * (b[1] as i64 - o[1] as i64)
        - (a[1] as i64 - o[1] as i64) * (b[0] as i64 - o[0] as i64)
}

impl CellHull {
    /// Andrew's monotone chain over distinct cells (collinear points dropped).
    pub fn of_cells(cells: &[[i32; 2]]) -> Option<Self> {
        let mut pts: Vec<[i32; 2]> = cells.to_vec();
        pts.sort_unstable();
        pts.dedup();
        if pts.is_empty() {
            return None;
        }
        if pts.len() < 3 {
            return Some(Self { vertices: pts });
        }
        let mut lower: Vec<[i32; 2]> = Vec::with_capacity(pts.len());
        for &p in &pts {
            while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0
            {
                lower.pop();
            }
            lower.push(p);
        }
        let mut upper: Vec<[i32; 2]> = Vec::with_capacity(pts.len());
        for &p in pts.iter().rev() {
            while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0
            {
                upper.pop();
            }
            upper.push(p);
        }
        lower.pop();
        upper.pop();
        lower.extend(upper);
        Some(Self { vertices: lower })
    }

    /// True when the cell lies in the hull or on its boundary.
    pub fn contains(&self, p: [i32; 2]) -> bool {
        match self.vertices.len() {
            0 => false,
            1 => self.vertices[0] == p,
            2 => {
                let (a, b) = (self.vertices[0], self.vertices[1]);
                cross(a, b, p) == 0
                    && p[0] >= a[0].min(b[0])
                    && p[0] <= a[0].max(b[0])
                    && p[1] >= a[1].min(b[1])
                    && p[1] <= a[1].max(b[1])
            }
            n => (0..n).all(|i| cross(self.vertices[i], self.vertices[(i + 1) % n], p) >= 0),
        }
    }
}

/// The voxels of a possible support, organised by height so any band can be cut quickly.
#[derive(Clone, Debug)]
pub struct SupportSurfaces {
    /// z layer -> xy cells of that layer.
    layers: BTreeMap<i32, Vec<[i32; 2]>>,
}

impl SupportSurfaces {
    /// Indexes an object's voxels by layer.
    pub fn new(keys: &[VoxelKey], _voxel_size: Real) -> Self {
        let mut layers: BTreeMap<i32, Vec<[i32; 2]>> = BTreeMap::new();
        for k in keys {
            layers.entry(k[2]).or_default().push([k[0], k[1]]);
        }
        Self { layers }
    }

    /// Cuts the band of voxels whose centres lie in [band_lo, band_hi] metres, splits it into
    /// 8-connected pieces, and measures which share of `footprint` the pieces' hulls cover.
    /// Returns the top of the band's voxels (metres) and that share, or `None` if the band is
    /// empty or the pieces do not reach the footprint at all.
    pub fn best_under(
        &self,
        footprint: &Footprint,
        band_lo: Real,
        band_hi: Real,
        s: Real,
    ) -> Option<(Real, Real)> {
        if footprint.cells.is_empty() {
            return None;
        }
        let (top, pieces) = self.band_pieces(band_lo, band_hi, s)?;
        let hulls: Vec<CellHull> = pieces
            .iter()
            .filter_map(|piece| CellHull::of_cells(piece))
            .collect();
        let covered = footprint
            .cells
            .iter()
            .filter(|c| hulls.iter().any(|h| h.contains(**c)))
            .count();
        if covered == 0 {
            return None;
        }
        Some((top, covered as Real / footprint.cells.len() as Real))
    }

    /// The top of the band [band_lo, band_hi] (metres) and the cell count of its largest
    /// 8-connected piece (a board, as against the strips that side panels or legs leave in it),
    /// or `None` when the band is empty.
    pub fn widest_piece(&self, band_lo: Real, band_hi: Real, s: Real) -> Option<(Real, usize)> {
        let (top, pieces) = self.band_pieces(band_lo, band_hi, s)?;
        Some((top, pieces.iter().map(Vec::len).max()?))
    }

    /// The top (metres) of the band of voxels whose centres lie in [band_lo, band_hi] metres,
    /// and the band's 8-connected pieces of xy cells; `None` when the band is empty.
    fn band_pieces(
        &self,
        band_lo: Real,
        band_hi: Real,
        s: Real,
    ) -> Option<(Real, Vec<Vec<[i32; 2]>>)> {
        let lo = (band_lo / s).ceil() as i32;
        let hi = (band_hi / s).floor() as i32;
        if lo > hi {
            return None;
        }
        let mut cells: BTreeSet<[i32; 2]> = BTreeSet::new();
        let mut top_layer = None;
        for (&z, layer) in self.layers.range(lo..=hi) {
            cells.extend(layer.iter().copied());
            top_layer = Some(z);
        }
        Some(((top_layer? as Real + 0.5) * s, connected_pieces(&cells)))
    }
}

/// 8-connected components of a cell set, each sorted, in order of their smallest cell.
pub fn connected_pieces(cells: &BTreeSet<[i32; 2]>) -> Vec<Vec<[i32; 2]>> {
    let mut seen: BTreeSet<[i32; 2]> = BTreeSet::new();
    let mut pieces = Vec::new();
    for &start in cells {
        if seen.contains(&start) {
            continue;
        }
        let mut piece = Vec::new();
        let mut stack = vec![start];
        seen.insert(start);
        while let Some(c) = stack.pop() {
            piece.push(c);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let n = [c[0] + dx, c[1] + dy];
                    if cells.contains(&n) && seen.insert(n) {
                        stack.push(n);
                    }
                }
            }
        }
        piece.sort_unstable();
        pieces.push(piece);
    }
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_square_with_hole_covers_the_hole() {
        let mut cells = Vec::new();
        for x in 0..10 {
            for y in 0..10 {
                if !(3..6).contains(&x) || !(3..6).contains(&y) {
                    cells.push([x, y]);
                }
            }
        }
        let hull = CellHull::of_cells(&cells).expect("non-empty");
        assert_eq!(hull.vertices, vec![[0, 0], [9, 0], [9, 9], [0, 9]]);
        assert!(hull.contains([4, 4]));
        assert!(hull.contains([9, 5]));
        assert!(!hull.contains([10, 5]));
    }

    #[test]
    fn degenerate_hulls() {
        assert_eq!(CellHull::of_cells(&[]), None);
        let point = CellHull::of_cells(&[[2, 3], [2, 3]]).expect("one");
        assert!(point.contains([2, 3]) && !point.contains([2, 4]));
        let seg = CellHull::of_cells(&[[0, 0], [4, 0], [2, 0]]).expect("segment");
        assert_eq!(seg.vertices.len(), 2);
        assert!(seg.contains([3, 0]) && !seg.contains([3, 1]) && !seg.contains([5, 0]));
    }

    #[test]
    fn pieces_are_not_bridged() {
        let cells: BTreeSet<[i32; 2]> = [[0, 0], [1, 1], [5, 5], [6, 5]].into_iter().collect();
        let pieces = connected_pieces(&cells);
        assert_eq!(pieces, vec![vec![[0, 0], [1, 1]], vec![[5, 5], [6, 5]]]);
    }

    #[test]
    fn support_band_measures_overlap_under_a_hole() {
        // A 20x20 table top at layer 70 with a 4x4 hole where a mug hides it.
        let mut keys = Vec::new();
        for x in 0..20 {
            for y in 0..20 {
                if !(8..12).contains(&x) || !(8..12).contains(&y) {
                    keys.push([x, y, 70]);
                }
            }
        }
        let surfaces = SupportSurfaces::new(&keys, 0.01);
        let mug = Footprint {
            cells: (8..12).flat_map(|x| (8..12).map(move |y| [x, y])).collect(),
        };
        let (top, overlap) = surfaces.best_under(&mug, 0.66, 0.73, 0.01).expect("under");
        assert!((top - 0.705).abs() < 1e-5);
        assert_eq!(overlap, 1.0);
        // A footprint half over the edge is half covered.
        let edge = Footprint {
            cells: (18..22).flat_map(|x| (0..2).map(move |y| [x, y])).collect(),
        };
        let (_, half) = surfaces.best_under(&edge, 0.66, 0.73, 0.01).expect("under");
        assert_eq!(half, 0.5);
        // A band above the table holds nothing.
        assert_eq!(surfaces.best_under(&mug, 0.8, 0.9, 0.01), None);
    }
}
