//! Sections of the object memory: association and fusion (Eq. 3-7), the scene graph, and
//! the dynamic update (Eq. 8-12).

use super::{ConfigError, in_range, invalid, positive};
use serde::{Deserialize, Serialize};

/// Association of detections with objects and fusion (paper III-B, Eq. 3-7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssociationConfig {
    /// ω_g of Eq. 6 (geometric similarity weight).
    pub w_geo: f32,
    /// ω_v of Eq. 6 (visual similarity weight).
    pub w_vis: f32,
    /// ω_t of Eq. 6 (text similarity weight).
    pub w_text: f32,
    /// δ_sim: a detection joins its best object when Eq. 6 reaches this, else it starts one.
    pub delta_sim: f32,
    /// δ_nn of Eq. 3: a detection voxel overlaps an object with a voxel this close, metres.
    pub delta_nn_m: f32,
    /// The merge pass fuses two objects whose Eq. 6 similarity exceeds this.
    pub merge_similarity: f32,
    /// The merge pass also fuses two objects of one class when this share of the smaller one's
    /// voxels lies inside the larger one's box (a part of it seen later from another side,
    /// sharing no voxel with it). 0 turns this off.
    pub merge_nested_share: f32,
    /// The merge pass also fuses two objects of one class whose voxels come within this
    /// distance of each other (touch or nearly touch), metres, unless some keyframe showed
    /// them as two detections at once (then they are two things side by side, like two
    /// cabinets). The back of a chair pushed under a table shows above the top as a strip,
    /// which a toy on the table splits into pieces that different views see (seed 9: two
    /// strips 1 cm apart, each an extra chair). Two objects that were both mapped before an
    /// update never fuse this way during it. 0 turns this off.
    pub merge_touch_m: f32,
    /// The column rule: the merge pass also fuses two objects of one class one above the
    /// other, at most this far apart up and across, metres, when the keyframes saw through at
    /// most `merge_column_max_free_share` of the gap between them (more than
    /// `merge_column_free_margin_m` of free depth in front of the surface they saw), unless a
    /// keyframe showed them as two detections at once or both were mapped before an update. A
    /// chair whose back shows only its top edge maps as that edge and its seat, up to 0.4 m
    /// apart. Not in the paper. 0 turns this off.
    pub merge_column_gap_m: f32,
    /// ... the largest share of the gap's samples some keyframe saw through ...
    pub merge_column_max_free_share: f32,
    /// ... a sample counts as seen through when the nearest depth of its pooled block lies
    /// this far beyond it, metres ...
    pub merge_column_free_margin_m: f32,
    /// ... with each keyframe's depth pooled to blocks of this many pixels (nearest depth
    /// kept: pooling only ever hides space), to keep about 77 KB per 640 x 480 keyframe.
    pub merge_column_depth_pool_px: u32,
    /// Run the merge pass every this many keyframes (and once at the end of the scan).
    pub merge_every_keyframes: u32,
    /// Re-run DBSCAN denoising on every object every this many keyframes.
    pub denoise_every_keyframes: u32,
    /// A detection is associated (or two objects merged) only when the raw cosine of their
    /// text features reaches this (-1 = off, as DovSG). Not in the paper: with normalised
    /// cosines Eq. 6 reaches δ_sim 0.75 from full geometric overlap alone (0.5 + 0.4·0.5 +
    /// 0.1·0.5), so a pen lying on a table joins the table and its votes can relabel it.
    /// 0.65 keeps near-synonyms together (MiniLM: mug·cup 0.71) and separates the rest
    /// (cabinet·drawer 0.59, shelf·table 0.47); exact class-name features give 1 or 0.
    pub min_text_cosine: f32,
    /// Label history: a detection (or an object, in the merge pass) that lies on an object
    /// with at least this share of its voxels (Eq. 3; 0 turns the rule off) ...
    pub relabel_min_overlap: f32,
    /// ... and covers at least this share of that object's voxels is the same thing seen
    /// under another label: it passes the text gate (`min_text_cosine`), Eq. 6 decides, and
    /// the object's class stays the majority of its votes. A detector that now and then calls
    /// a table a cabinet otherwise starts a second object on every table it confuses (with
    /// label noise, most extra scan objects). A pen on a table lies on it but covers a sliver
    /// of it, and keeps its own object. In the merge pass the share is waived when the larger
    /// object's votes already hold the smaller one's class.
    pub relabel_min_share: f32,
    /// ... while the less voted of the two classes keeps at most this share of their votes
    /// together. A detector confuses a class now and then (a few votes in twenty); an object
    /// that under-segmented masks fused with its neighbour keeps drawing its own label, and
    /// stays its own object (a mug beside a box, ten votes each).
    pub relabel_max_vote_share: f32,
    /// Objects with fewer voxels are dropped at the end of a build.
    pub min_voxels: u32,
    /// Objects with fewer fused detections are dropped at the end of a scan.
    pub min_detections: u32,
    /// ... or this many, for an object that lies on no other object (less than
    /// `lone_max_overlap` of its voxels within δ_nn of another's). A scan passes a plate on
    /// the floor in two keyframes (seeds 2, 8, 17, 101, 103, 110: small objects on the floor
    /// or low shelves never mapped); two detections lying on a table are more likely the
    /// table under a wrong label. Equal to `min_detections` turns this off.
    pub min_detections_lone: u32,
    /// See `min_detections_lone`.
    pub lone_max_overlap: f32,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            w_geo: 0.5,
            w_vis: 0.4,
            w_text: 0.1,
            delta_sim: 0.75,
            delta_nn_m: 0.01,
            merge_similarity: 0.8,
            merge_nested_share: 0.9,
            merge_touch_m: 0.05,
            merge_column_gap_m: 0.45,
            merge_column_max_free_share: 0.1,
            merge_column_free_margin_m: 0.03,
            merge_column_depth_pool_px: 4,
            merge_every_keyframes: 20,
            denoise_every_keyframes: 20,
            min_text_cosine: 0.65,
            relabel_min_overlap: 0.8,
            relabel_min_share: 0.3,
            relabel_max_vote_share: 0.25,
            min_voxels: 10,
            min_detections: 3,
            min_detections_lone: 2,
            lone_max_overlap: 0.5,
        }
    }
}

impl AssociationConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range("association.w_geo", self.w_geo, 0.0, 1.0)?;
        in_range("association.w_vis", self.w_vis, 0.0, 1.0)?;
        in_range("association.w_text", self.w_text, 0.0, 1.0)?;
        let sum = self.w_geo + self.w_vis + self.w_text;
        if (sum - 1.0).abs() > 1e-4 {
            return Err(invalid(
                "association.w_text",
                format!(
                    "association weights w_geo + w_vis + w_text must sum to 1 (they sum to {sum})"
                ),
            ));
        }
        in_range("association.delta_sim", self.delta_sim, 0.0, 1.0)?;
        in_range(
            "association.min_text_cosine",
            self.min_text_cosine,
            -1.0,
            1.0,
        )?;
        in_range(
            "association.relabel_min_overlap",
            self.relabel_min_overlap,
            0.0,
            1.0,
        )?;
        in_range(
            "association.relabel_min_share",
            self.relabel_min_share,
            0.0,
            1.0,
        )?;
        in_range(
            "association.relabel_max_vote_share",
            self.relabel_max_vote_share,
            0.0,
            1.0,
        )?;
        positive("association.delta_nn_m", self.delta_nn_m)?;
        in_range(
            "association.merge_similarity",
            self.merge_similarity,
            0.0,
            1.0,
        )?;
        in_range(
            "association.merge_nested_share",
            self.merge_nested_share,
            0.0,
            1.0,
        )?;
        in_range("association.merge_touch_m", self.merge_touch_m, 0.0, 0.5)?;
        in_range(
            "association.merge_column_gap_m",
            self.merge_column_gap_m,
            0.0,
            2.0,
        )?;
        in_range(
            "association.merge_column_max_free_share",
            self.merge_column_max_free_share,
            0.0,
            1.0,
        )?;
        positive(
            "association.merge_column_free_margin_m",
            self.merge_column_free_margin_m,
        )?;
        in_range(
            "association.merge_column_depth_pool_px",
            self.merge_column_depth_pool_px,
            1.0,
            64.0,
        )?;
        in_range(
            "association.merge_every_keyframes",
            self.merge_every_keyframes,
            1.0,
            1e6,
        )?;
        in_range(
            "association.denoise_every_keyframes",
            self.denoise_every_keyframes,
            1.0,
            1e6,
        )?;
        in_range("association.min_detections", self.min_detections, 1.0, 1e6)?;
        if self.min_detections_lone < 1 || self.min_detections_lone > self.min_detections {
            return Err(invalid(
                "association.min_detections_lone",
                format!(
                    "must lie in 1..=association.min_detections ({}), got {}",
                    self.min_detections, self.min_detections_lone
                ),
            ));
        }
        in_range(
            "association.lone_max_overlap",
            self.lone_max_overlap,
            0.0,
            1.0,
        )?;
        Ok(())
    }
}

/// Scene-graph relations (paper III-C; DESIGN §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneGraphConfig {
    /// An object whose lowest point is below this height (metres) is on the floor.
    pub on_floor_max_z_m: f32,
    /// "A on B" needs area(A ∩ B) / area(A) above this (footprints in xy).
    pub on_min_overlap: f32,
    /// An object with no support found under it is on the floor (confidence 0.5): its contact
    /// with the floor was hidden (a chair under a table). `false` leaves it without an edge.
    pub unsupported_on_floor: bool,
    /// Support surfaces are cut from B's voxels from this far below A's lowest point (metres).
    pub support_band_below_m: f32,
    /// ... up to this far above it (tolerates noisy contact), metres.
    pub support_band_above_m: f32,
    /// Not in the paper: when the band holds no support, it is cut again from this far below
    /// A's lowest point (metres; no deeper search when at most `support_band_below_m`). No view sees the underside of an object: a fruit seen from
    /// above shows its upper half, one on a low shelf board only what the board's front lets
    /// through, so its lowest voxel lies 5-6 cm over the surface it rests on.
    pub support_band_hidden_below_m: f32,
    /// Classes that are parts of another object ("belong").
    pub part_classes: Vec<String>,
    /// A part belongs to the object with most voxels within this radius, metres.
    pub belong_radius_m: f32,
    /// "A inside C" needs more than this fraction of A's voxels inside C's convex hull.
    pub inside_min_fraction: f32,
    /// ... and A's top voxel this far under C's top surface (C's highest voxel layer once the
    /// 1 % of its voxels that depth noise scatters above it are left out), metres. Not in the
    /// paper: a pen or phone lying on a cabinet sinks into the two voxel layers a noisy top
    /// becomes, and into the hull that stray voxels above it span.
    pub inside_below_top_m: f32,
    /// Classes that are containers even without a part child.
    pub container_classes: Vec<String>,
}

impl Default for SceneGraphConfig {
    fn default() -> Self {
        Self {
            on_floor_max_z_m: 0.15,
            on_min_overlap: 0.6,
            unsupported_on_floor: true,
            support_band_below_m: 0.05,
            support_band_above_m: 0.02,
            support_band_hidden_below_m: 0.1,
            part_classes: vec!["handle".to_string()],
            belong_radius_m: 0.1,
            inside_min_fraction: 0.95,
            inside_below_top_m: 0.02,
            container_classes: ["cabinet", "drawer", "fridge"].map(String::from).to_vec(),
        }
    }
}

impl SceneGraphConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        in_range(
            "scene_graph.on_floor_max_z_m",
            self.on_floor_max_z_m,
            0.0,
            2.0,
        )?;
        in_range("scene_graph.on_min_overlap", self.on_min_overlap, 0.0, 1.0)?;
        in_range(
            "scene_graph.support_band_below_m",
            self.support_band_below_m,
            0.0,
            1.0,
        )?;
        in_range(
            "scene_graph.support_band_above_m",
            self.support_band_above_m,
            0.0,
            1.0,
        )?;
        in_range(
            "scene_graph.support_band_hidden_below_m",
            self.support_band_hidden_below_m,
            0.0,
            1.0,
        )?;
        positive("scene_graph.belong_radius_m", self.belong_radius_m)?;
        in_range(
            "scene_graph.inside_min_fraction",
            self.inside_min_fraction,
            0.0,
            1.0,
        )?;
        in_range(
            "scene_graph.inside_below_top_m",
            self.inside_below_top_m,
            0.0,
            1.0,
        )?;
        if let Some(c) = self.part_classes.iter().find(|c| c.trim().is_empty()) {
            return Err(invalid(
                "scene_graph.part_classes",
                format!("empty class name {c:?}"),
            ));
        }
        if let Some(c) = self
            .container_classes
            .iter()
            .find(|c| self.part_classes.contains(c))
        {
            return Err(invalid(
                "scene_graph.container_classes",
                format!("{c:?} is also a part class"),
            ));
        }
        Ok(())
    }
}

/// Dynamic update: obsolete-voxel removal (Eq. 8-12) and the guards that keep a wrong bag or
/// pose from wiping the memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UpdateConfig {
    /// δ_z: a voxel is obsolete when the observed surface lies this far behind it, metres.
    pub delta_z_m: f32,
    /// δ'_z: ... or this far behind it with a colour difference above `delta_c`, metres.
    pub delta_z_color_m: f32,
    /// δ_c: colour difference (Euclidean, RGB in [0, 1]) for the second rule.
    pub delta_c: f32,
    /// An object losing more than this fraction of its voxels is removed.
    pub remove_object_fraction: f32,
    /// New objects found by an update need this many detections (the scan needs
    /// `association.min_detections`).
    pub min_detections: u32,
    /// Refuse an update whose depth contradicts more than this fraction of the mapped voxels
    /// it sees (a wrong pose or another home; a real change contradicts only the moved parts).
    pub max_contradicted_fraction: f32,
    /// Refuse an update that would remove more than this fraction of the map's voxels.
    pub max_removed_fraction: f32,
    /// Pixels of margin around a voxel's projected footprint searched for the observed depth
    /// (the visibility test: a voxel is contradicted only if every nearby pixel sees behind it).
    pub window_margin_px: u32,
    /// Let a voxel's own footprint overrule the margin at a depth edge: when every pixel of
    /// the voxel's projected cube (no margin) sees more than `delta_z_m` behind it, the voxel
    /// is contradicted even though a nearer surface lies in the margin. The margin shields a
    /// silhouette voxel from sub-pixel error; it also shields the stale half of an object
    /// that moved by less than its size, which borders the object's new place in the image.
    /// Off by default: measured on seeds 9, 17 and 101..120 it fixed two moves and lost seed
    /// 17's handle on an opened door (README, "How an update changes the memory").
    pub footprint_see_through: bool,
    /// The footprint rule reads only voxels whose stored surface (the normal of their
    /// object's voxels around them) is seen at most this far from head on, degrees: past a
    /// face seen edge on, the footprint sees what lies behind its outer voxel layer.
    pub footprint_max_incidence_deg: f32,
    /// A new object of the same class as a removed one takes back its id (it moved) when their
    /// visual + text similarity (Eq. 6 without geometry, in [0, 1]) reaches this.
    pub reidentify_similarity: f32,
    /// `graph --diff` and the demo call an object moved only when its centroid shifted more
    /// than this, metres ...
    pub report_moved_shift_m: f32,
    /// ... and it lost at least this share of its earlier voxels (newly seen sides of an
    /// unchanged object add voxels and shift the centroid, but take none away). Measured on
    /// the demo's home: a cabinet whose door opened lost 20-30 % (it changed, it did not
    /// move), a plate moved 8 cm on its table 40-50 % (its flat surface overlaps itself).
    pub report_moved_vanished_share: f32,
    /// Parts follow their parent (a handle on an opened door): the parent must have lost at
    /// least this many voxels for its front's motion to be estimated.
    pub part_follow_min_front_voxels: u32,
    /// A moved front voxel counts as landing on newly seen surface within this, metres.
    pub part_follow_tolerance_m: f32,
    /// Share of the lost front the best door turn or drawer slide must land on newly seen
    /// surface to be believed.
    pub part_follow_min_support: f32,
    /// Largest door turn searched, degrees.
    pub part_follow_max_angle_deg: f32,
    /// Longest drawer slide searched, metres.
    pub part_follow_max_travel_m: f32,
    /// A part rides on the front when one of its voxels lies this close to the front's lost
    /// voxels, metres.
    pub part_ride_distance_m: f32,
    /// A new detection of the part's class this close to where the carried part lands (centroid
    /// distance, metres) is the part itself, re-observed: it takes the part's id.
    pub part_follow_match_m: f32,
    /// A stored voxel that this many new views see unoccluded, with detections in each but no
    /// mask of its object's class over it, is absent (a flat object that left a table: Eq. 12
    /// cannot see through a phone's thickness). 0 turns the rule off.
    pub absence_min_views: u32,
    /// A view shows a voxel's place in plain view (for absence) when the observed surface lies
    /// no more than this in front of it, metres. Tighter than `delta_z_m`: a part seen from
    /// behind its 2 cm door is hidden, not absent.
    pub absence_occlusion_m: f32,
    /// An object is removed, too, when the voxels it keeps span less than this share of its
    /// extent along some axis (what remains is too small to be the object; 0 turns it off).
    pub remove_min_extent_share: f32,
    /// An axis counts as shrunk only when its span lost more than this, metres: a layer of
    /// voxels at each face is the map's own quantisation, not the object leaving.
    pub remove_extent_slack_m: f32,
    /// An object resting on another (`on` / `inside` a parent object) is removed, too, when the
    /// views saw at least `remove_seen_min_share` of its voxels and contradicted at least this
    /// share of those they saw: it left as a whole, though its back stayed hidden.
    pub remove_seen_contradicted_fraction: f32,
    /// See `remove_seen_contradicted_fraction`: the share of its voxels the views must see.
    pub remove_seen_min_share: f32,
}

impl Default for UpdateConfig {
    fn default() -> Self {
        Self {
            delta_z_m: 0.02,
            delta_z_color_m: 0.01,
            delta_c: 0.1,
            remove_object_fraction: 0.5,
            min_detections: 2,
            max_contradicted_fraction: 0.5,
            max_removed_fraction: 0.3,
            window_margin_px: 1,
            footprint_see_through: false,
            footprint_max_incidence_deg: 75.0,
            reidentify_similarity: 0.9,
            report_moved_shift_m: 0.05,
            report_moved_vanished_share: 0.35,
            part_follow_min_front_voxels: 50,
            part_follow_tolerance_m: 0.02,
            part_follow_min_support: 0.6,
            part_follow_max_angle_deg: 120.0,
            part_follow_max_travel_m: 0.6,
            part_ride_distance_m: 0.05,
            part_follow_match_m: 0.1,
            absence_min_views: 2,
            absence_occlusion_m: 0.01,
            remove_min_extent_share: 0.7,
            remove_extent_slack_m: 0.02,
            remove_seen_contradicted_fraction: 0.8,
            remove_seen_min_share: 0.3,
        }
    }
}

impl UpdateConfig {
    /// The rule a diff reports moves by.
    pub fn moved_rule(&self) -> crate::memory::graph_json::MovedRule {
        crate::memory::graph_json::MovedRule {
            min_shift_m: self.report_moved_shift_m,
            min_vanished_share: self.report_moved_vanished_share,
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("update.delta_z_m", self.delta_z_m)?;
        positive("update.delta_z_color_m", self.delta_z_color_m)?;
        if self.delta_z_color_m > self.delta_z_m {
            return Err(invalid(
                "update.delta_z_color_m",
                format!(
                    "{} must not exceed update.delta_z_m = {} (the colour rule is the finer one)",
                    self.delta_z_color_m, self.delta_z_m
                ),
            ));
        }
        in_range("update.delta_c", self.delta_c, 0.0, 1.8)?;
        in_range(
            "update.remove_object_fraction",
            self.remove_object_fraction,
            0.0,
            1.0,
        )?;
        in_range("update.min_detections", self.min_detections, 1.0, 1000.0)?;
        in_range(
            "update.max_contradicted_fraction",
            self.max_contradicted_fraction,
            0.0,
            1.0,
        )?;
        in_range(
            "update.max_removed_fraction",
            self.max_removed_fraction,
            0.0,
            1.0,
        )?;
        in_range("update.window_margin_px", self.window_margin_px, 0.0, 20.0)?;
        in_range(
            "update.footprint_max_incidence_deg",
            self.footprint_max_incidence_deg,
            0.0,
            89.0,
        )?;
        in_range(
            "update.reidentify_similarity",
            self.reidentify_similarity,
            0.0,
            1.0,
        )?;
        positive("update.report_moved_shift_m", self.report_moved_shift_m)?;
        in_range(
            "update.report_moved_vanished_share",
            self.report_moved_vanished_share,
            0.0,
            1.0,
        )?;
        in_range(
            "update.part_follow_min_front_voxels",
            self.part_follow_min_front_voxels,
            1.0,
            1e6,
        )?;
        positive(
            "update.part_follow_tolerance_m",
            self.part_follow_tolerance_m,
        )?;
        in_range(
            "update.part_follow_min_support",
            self.part_follow_min_support,
            0.0,
            1.0,
        )?;
        in_range(
            "update.part_follow_max_angle_deg",
            self.part_follow_max_angle_deg,
            5.0,
            180.0,
        )?;
        positive(
            "update.part_follow_max_travel_m",
            self.part_follow_max_travel_m,
        )?;
        positive("update.part_ride_distance_m", self.part_ride_distance_m)?;
        positive("update.part_follow_match_m", self.part_follow_match_m)?;
        in_range(
            "update.absence_min_views",
            self.absence_min_views,
            0.0,
            1000.0,
        )?;
        positive("update.absence_occlusion_m", self.absence_occlusion_m)?;
        in_range(
            "update.remove_extent_slack_m",
            self.remove_extent_slack_m,
            0.0,
            1.0,
        )?;
        in_range(
            "update.remove_seen_contradicted_fraction",
            self.remove_seen_contradicted_fraction,
            0.0,
            1.0,
        )?;
        in_range(
            "update.remove_seen_min_share",
            self.remove_seen_min_share,
            0.0,
            1.0,
        )?;
        Ok(())
    }
}
