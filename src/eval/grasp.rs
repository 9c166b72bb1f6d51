//! `dovsg eval --grasp` (issue 16 "Measured"): per synthetic home, the memory built from the
//! scan, then for every visible small object a grasp planned on the memory with the base at
//! the navigation goal beside it, checked in the simulator against the TRUE geometry: the
//! gripper closes until a finger touches the object; both fingers must then touch it and no
//! link may touch anything else, at the grasp pose open or at any step of the closing.

use crate::config::Config;
use crate::eval::score::{MATCH_DISTANCE_M, Truth, match_objects, ratio};
use crate::geometry::math::Real;
use crate::jobs::grasp::{
    GraspFilters, MemoryVoxels, base_beside, filters_of, map_from_link_base, plan_grasp_of,
    start_pose,
};
use crate::jobs::{JobError, Report};
use crate::manipulation::{ArmModel, GraspKind};
use crate::memory::graph_json::SceneGraphJson;
use crate::robot::sim_gripper::{CloseOutcome, TrueWorld, simulate_close};
use crate::sim::NoiseSelection;
use crate::sim::scene::ObjectKind;
use crate::store::Store;
use serde::Serialize;
use std::path::PathBuf;

/// What `eval --grasp` runs.
#[derive(Clone, Debug)]
pub struct GraspEvalOptions {
    pub seeds: Vec<u64>,
    pub noise: NoiseSelection,
    /// Scratch folder (one `grasp-seed-N` sub-folder per seed).
    pub work: PathBuf,
    pub frames: Option<u32>,
    pub quiet: bool,
    pub json_out: Option<PathBuf>,
}

impl From<CloseOutcome> for Outcome {
    fn from(c: CloseOutcome) -> Self {
        match c {
            CloseOutcome::Closes => Outcome::Closes,
            CloseOutcome::OpenContact => Outcome::OpenContact,
            CloseOutcome::ClosesOnNothing => Outcome::ClosesOnNothing,
            CloseOutcome::OneFinger => Outcome::OneFinger,
            CloseOutcome::ClosedContact => Outcome::ClosedContact,
        }
    }
}

/// What happened to one true small object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// No memory object matches it.
    NotMapped,
    /// No navigation goal beside it.
    NoBase,
    /// Every candidate was filtered out.
    NoGrasp,
    /// The grasp closes on the object in the simulator.
    Closes,
    /// The open gripper at the grasp pose touches something (the true geometry).
    OpenContact,
    /// Closing, no finger meets the object.
    ClosesOnNothing,
    /// Closing, one finger touches and the other is farther than the tolerance.
    OneFinger,
    /// At the closing contact a link touches something other than the object.
    ClosedContact,
}

/// One true small object.
#[derive(Clone, Debug, Serialize)]
pub struct ObjectGraspResult {
    pub true_id: u32,
    pub class: String,
    pub map_id: Option<u32>,
    pub outcome: Outcome,
    pub kind: Option<&'static str>,
    pub cost: Option<f64>,
    /// What the open or closed gripper touched (object id, 0 none), for failures.
    pub touched: Option<u32>,
    /// How many candidates each of the planner's filters removed (objects with a base).
    pub filters: Option<GraspFilters>,
    /// Why no grasp was found, by the filter that removed most of the tried candidates.
    pub no_grasp_reason: Option<&'static str>,
    /// The link that touched something (open or closing contact), for failures.
    pub touching_link: Option<String>,
    /// Whether what the gripper touched is the target's support (its parent in the truth).
    pub touched_support: Option<bool>,
    /// The narrowest horizontal width of the target's largest part in the true geometry,
    /// metres.
    pub min_width_m: Option<Real>,
    /// `min_width_m` is within the gripper's opening: a grasp of the whole object exists in
    /// principle. Objects wider in every horizontal direction are counted as too large.
    pub fits_opening: bool,
}

/// One home.
#[derive(Clone, Debug, Serialize)]
pub struct SeedGraspResult {
    pub seed: u64,
    pub objects: Vec<ObjectGraspResult>,
}

/// The measurement.
#[derive(Clone, Debug, Serialize)]
pub struct GraspEvalReport {
    pub noise: String,
    pub frames: Option<u32>,
    pub seeds: Vec<SeedGraspResult>,
    /// Visible small objects (the scan loop sees them).
    pub small_objects: usize,
    /// ... matched by a memory object.
    pub mapped: usize,
    /// ... with a navigation goal beside them.
    pub with_base: usize,
    /// ... with a collision-free grasp on the memory.
    pub with_grasp: usize,
    /// ... whose grasp closes on the object against the true geometry.
    pub closes: usize,
    /// with_grasp / mapped.
    pub grasp_share: Real,
    /// closes / mapped.
    pub closes_share: Real,
    /// closes / with_grasp.
    pub closes_given_grasp: Real,
    /// Mapped objects wider than the opening in every horizontal direction (true geometry).
    pub too_large: usize,
    /// Mapped objects that fit the opening, and of these: with a grasp, closing.
    pub fitting: usize,
    pub fitting_with_grasp: usize,
    pub fitting_closes: usize,
    /// fitting_with_grasp / fitting, fitting_closes / fitting.
    pub fitting_grasp_share: Real,
    pub fitting_closes_share: Real,
    /// Mapped objects by failure category (see [`category`]), sorted by name.
    pub failures: Vec<(String, usize)>,
}

/// The filter that removed most candidates of a failed plan.
fn no_grasp_reason(f: &GraspFilters) -> &'static str {
    if f.tried == 0 {
        return if f.removed_slip > 0 {
            "slip"
        } else {
            "opening"
        };
    }
    let reasons = [
        (f.removed_ik, "ik"),
        (f.removed_collision, "collision"),
        (f.removed_object, "object_contact"),
        (f.removed_closing, "closing"),
    ];
    reasons
        .iter()
        .max_by_key(|(n, _)| *n)
        .map_or("none", |(_, r)| *r)
}

/// The failure category of one object, for the report's breakdown: `closes`, `no_base`,
/// `too_large` (no grasp, and the true object is wider than the opening in every horizontal
/// direction), `no_grasp:<filter>`, `open_contact:<support|target|other>`,
/// `closed_contact:<support|other>`, `one_finger`, `closes_on_nothing`.
pub fn category(o: &ObjectGraspResult) -> String {
    let touched = || match (o.touched_support, o.touched == Some(o.true_id)) {
        (_, true) => "target",
        (Some(true), _) => "support",
        _ => "other",
    };
    match o.outcome {
        Outcome::NotMapped => "not_mapped".to_string(),
        Outcome::NoBase => "no_base".to_string(),
        Outcome::NoGrasp if !o.fits_opening => "too_large".to_string(),
        Outcome::NoGrasp => format!("no_grasp:{}", o.no_grasp_reason.unwrap_or("none")),
        Outcome::Closes => "closes".to_string(),
        Outcome::OpenContact => format!("open_contact:{}", touched()),
        Outcome::ClosedContact => format!("closed_contact:{}", touched()),
        Outcome::OneFinger => "one_finger".to_string(),
        Outcome::ClosesOnNothing => "closes_on_nothing".to_string(),
    }
}

fn kind_name(k: GraspKind) -> &'static str {
    match k {
        GraspKind::TopDown => "top_down",
        GraspKind::Side => "side",
        GraspKind::Antipodal => "antipodal",
        GraspKind::External => "external",
    }
}

/// One home: synthesise, build the memory (exact class-name text features), grasp each
/// visible small object.
pub fn evaluate_grasp_seed(
    config: &Config,
    opts: &GraspEvalOptions,
    seed: u64,
) -> Result<SeedGraspResult, JobError> {
    let dir = opts.work.join(format!("grasp-seed-{seed}"));
    // Exact class-name text features.
    let home = super::harness::scanned_home(
        config,
        &dir,
        seed,
        opts.frames,
        opts.noise,
        true,
        opts.quiet,
    )?;
    let (memory, scene) = (home.memory, home.scene);
    let store = Store::open(&memory)?;
    let (map, graph) = store.load(None)?;
    let doc = SceneGraphJson::new(1, 0, &map, &graph);
    let matching = match_objects(&doc, &Truth::volumetric(&scene), MATCH_DISTANCE_M);
    let true_to_map: std::collections::BTreeMap<u32, u32> =
        matching.map_to_true.iter().map(|(m, t)| (*t, *m)).collect();
    let mem = MemoryVoxels::new(&map);
    let keyframes = store.keyframes()?;
    let grid = mem
        .nav_grid(config, &keyframes)
        .map_err(|reason| crate::jobs::grasp::GraspJobError::Navigation { id: 0, reason })?;
    let start = start_pose(&grid, &keyframes);
    let arm = ArmModel::xarm6()?;
    let world = TrueWorld::new(&scene);
    let mut objects = Vec::new();
    let small: Vec<_> = scene
        .objects
        .iter()
        .filter(|o| o.kind == ObjectKind::Small && o.visible && !o.hidden)
        .collect();
    // Planning a grasp takes up to a few seconds an object (IK and the closing sweeps).
    let bar = crate::jobs::progress_bar(small.len() as u64, "grasping", opts.quiet);
    for o in small {
        bar.inc(1);
        let mut r = ObjectGraspResult {
            true_id: o.id,
            class: o.class.clone(),
            map_id: true_to_map.get(&o.id).copied(),
            outcome: Outcome::NotMapped,
            kind: None,
            cost: None,
            touched: None,
            filters: None,
            no_grasp_reason: None,
            touching_link: None,
            touched_support: None,
            min_width_m: world.min_horizontal_width(o.id),
            fits_opening: false,
        };
        r.fits_opening = r
            .min_width_m
            .is_some_and(|w| f64::from(w) <= config.manipulation.grasp.max_opening_m);
        let Some(map_id) = r.map_id else {
            objects.push(r);
            continue;
        };
        let base = start.and_then(|s| base_beside(&mem, &grid, s, map_id, config).ok());
        let Some(base) = base else {
            r.outcome = Outcome::NoBase;
            objects.push(r);
            continue;
        };
        let map_from_base = map_from_link_base(&base, config);
        let report = plan_grasp_of(config, &arm, &mem, map_id, &map_from_base)?;
        let filters = filters_of(&report);
        r.filters = Some(filters.clone());
        let Some(g) = report.best else {
            r.outcome = Outcome::NoGrasp;
            r.no_grasp_reason = Some(no_grasp_reason(&filters));
            objects.push(r);
            continue;
        };
        let closed = simulate_close(&arm, &world, &g.joints, &map_from_base, o.id);
        let (outcome, touched, link) = (Outcome::from(closed.outcome), closed.touched, closed.link);
        r.outcome = outcome;
        r.touched = touched;
        r.touching_link = link.map(|l| arm.link_name(l).to_string());
        r.touched_support = touched.map(|t| o.parent == Some(t));
        r.kind = Some(kind_name(g.candidate.kind));
        r.cost = Some(g.cost);
        tracing::info!(seed, id = o.id, class = %o.class, ?outcome, "grasp checked");
        objects.push(r);
    }
    bar.finish_and_clear();
    Ok(SeedGraspResult { seed, objects })
}

/// Runs the measurement over all seeds.
pub fn evaluate_grasps(
    config: &Config,
    opts: &GraspEvalOptions,
) -> Result<GraspEvalReport, JobError> {
    let mut seeds = Vec::new();
    for &seed in &opts.seeds {
        seeds.push(evaluate_grasp_seed(config, opts, seed)?);
    }
    let all: Vec<&ObjectGraspResult> = seeds.iter().flat_map(|s| s.objects.iter()).collect();
    let count = |f: &dyn Fn(Outcome) -> bool| all.iter().filter(|o| f(o.outcome)).count();
    let mapped = count(&|o| o != Outcome::NotMapped);
    let with_base = count(&|o| !matches!(o, Outcome::NotMapped | Outcome::NoBase));
    let with_grasp =
        count(&|o| !matches!(o, Outcome::NotMapped | Outcome::NoBase | Outcome::NoGrasp));
    let closes = count(&|o| o == Outcome::Closes);
    let mapped_objects: Vec<&ObjectGraspResult> = all
        .iter()
        .copied()
        .filter(|o| o.outcome != Outcome::NotMapped)
        .collect();
    let fit: Vec<&ObjectGraspResult> = mapped_objects
        .iter()
        .copied()
        .filter(|o| o.fits_opening)
        .collect();
    let fitting_with_grasp = fit
        .iter()
        .filter(|o| !matches!(o.outcome, Outcome::NoBase | Outcome::NoGrasp))
        .count();
    let fitting_closes = fit.iter().filter(|o| o.outcome == Outcome::Closes).count();
    let mut failures: std::collections::BTreeMap<String, usize> = Default::default();
    for o in &mapped_objects {
        if o.outcome != Outcome::Closes {
            *failures.entry(category(o)).or_default() += 1;
        }
    }
    let report = GraspEvalReport {
        noise: if opts.noise == NoiseSelection::none() {
            "none".to_string()
        } else {
            "some".to_string()
        },
        frames: opts.frames,
        small_objects: all.len(),
        mapped,
        with_base,
        with_grasp,
        closes,
        grasp_share: ratio(with_grasp, mapped),
        closes_share: ratio(closes, mapped),
        closes_given_grasp: ratio(closes, with_grasp),
        too_large: mapped_objects.len() - fit.len(),
        fitting: fit.len(),
        fitting_with_grasp,
        fitting_closes,
        fitting_grasp_share: ratio(fitting_with_grasp, fit.len()),
        fitting_closes_share: ratio(fitting_closes, fit.len()),
        failures: failures.into_iter().collect(),
        seeds,
    };
    super::harness::write_json_out(opts.json_out.as_deref(), &report)?;
    Ok(report)
}

impl Report for GraspEvalReport {
    fn text(&self) -> String {
        let mut out = format!(
            "grasps on the memory, checked against the true geometry (noise {})\n",
            self.noise
        );
        out += &format!(
            "{:>5} {:>6} {:>6} {:>6} {:>6} {:>6}\n",
            "seed", "small", "mapped", "base", "grasp", "closes"
        );
        for s in &self.seeds {
            let n = |f: &dyn Fn(Outcome) -> bool| s.objects.iter().filter(|o| f(o.outcome)).count();
            out += &format!(
                "{:>5} {:>6} {:>6} {:>6} {:>6} {:>6}\n",
                s.seed,
                s.objects.len(),
                n(&|o| o != Outcome::NotMapped),
                n(&|o| !matches!(o, Outcome::NotMapped | Outcome::NoBase)),
                n(&|o| !matches!(o, Outcome::NotMapped | Outcome::NoBase | Outcome::NoGrasp)),
                n(&|o| o == Outcome::Closes),
            );
        }
        out += &format!(
            "small objects {}, mapped {}, with a base {}, with a collision-free grasp {} ({:.1} % of mapped), closing on the object {} ({:.1} % of mapped, {:.1} % of grasps)\n",
            self.small_objects,
            self.mapped,
            self.with_base,
            self.with_grasp,
            100.0 * self.grasp_share,
            self.closes,
            100.0 * self.closes_share,
            100.0 * self.closes_given_grasp
        );
        out += &format!(
            "too large (largest part wider than the opening in every horizontal direction) {}; of the {} that fit: with a collision-free grasp {} ({:.1} %), closing on the object {} ({:.1} %)\n",
            self.too_large,
            self.fitting,
            self.fitting_with_grasp,
            100.0 * self.fitting_grasp_share,
            self.fitting_closes,
            100.0 * self.fitting_closes_share
        );
        out += "failures by category (mapped objects):\n";
        for (c, n) in &self.failures {
            out += &format!("  {c}: {n}\n");
        }
        for s in &self.seeds {
            for o in &s.objects {
                if !matches!(o.outcome, Outcome::Closes | Outcome::NotMapped) {
                    out += &format!(
                        "  seed {} #{} {} ({} wide): {}{}\n",
                        s.seed,
                        o.true_id,
                        o.class,
                        o.min_width_m
                            .map_or_else(|| "?".to_string(), |w| format!("{w:.3} m")),
                        category(o),
                        match (o.touched, &o.touching_link) {
                            (Some(t), Some(l)) => format!(" ({l} touches #{t})"),
                            _ => String::new(),
                        }
                    );
                }
            }
        }
        out
    }
}
