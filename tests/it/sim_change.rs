//! Scene changes at the paper's three levels plus removal and nudge, on generated homes: what each
//! level does to the truth, that the home stays consistent, and the observation views.

use dovsg::config::SimConfig;
use dovsg::sim::record::{self, START_NS};
use dovsg::sim::{ChangeLevel, ChangeWhat, NoiseSelection, ObjectKind, Relation, SimError};

fn dist(a: Option<[f32; 3]>, b: Option<[f32; 3]>) -> f32 {
    let (a, b) = (a.expect("before"), b.expect("after"));
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn levels_follow_the_paper() -> Result<(), SimError> {
    let cfg = SimConfig {
        scan_frames: 120,
        ..SimConfig::default()
    };
    for seed in [1u64, 8] {
        let plan = record::plan(seed, &cfg)?;
        assert_eq!(plan.levels.len(), 5);
        let mut before = plan.scene.clone();
        let mut last_stamp = plan.scan.last().map(|v| v.stamp_ns).unwrap_or(START_NS);
        for level in &plan.levels {
            let after = &level.scene;
            assert!(
                after.physical_problems().is_empty(),
                "seed {seed} {:?}",
                level.level
            );
            assert!(!level.changes.is_empty());
            assert_eq!(level.views.len() % 9, 0, "nine wrist views per region");
            for v in &level.views {
                assert!(v.stamp_ns > last_stamp, "stamps increase");
                last_stamp = v.stamp_ns;
            }
            match level.level {
                ChangeLevel::Minor => {
                    let [c] = &level.changes[..] else {
                        panic!("one object moves")
                    };
                    assert_eq!(c.what, ChangeWhat::Moved);
                    assert_eq!(c.parent_before, c.parent_after, "same support");
                    let d = dist(c.centroid_before, c.centroid_after);
                    assert!(d > 0.02 && d < 0.2, "moved {d} m");
                }
                ChangeLevel::Appearance => {
                    for c in &level.changes {
                        match c.what {
                            ChangeWhat::Opened => {
                                let cab = after.object(c.object_id).expect("cabinet");
                                assert!(cab.front.is_some_and(|f| f.open));
                            }
                            ChangeWhat::Revealed => {
                                let o = after.object(c.object_id).expect("revealed");
                                assert!(!o.hidden && o.relation == Some(Relation::Inside));
                                assert!(before.object(c.object_id).is_some_and(|b| b.hidden));
                            }
                            ChangeWhat::Moved => {
                                // Only a part riding on the opened front moves, with it.
                                let o = after.object(c.object_id).expect("part");
                                assert_eq!(o.relation, Some(Relation::Belong));
                                let owner = o.parent.expect("a part has an owner");
                                assert!(
                                    level
                                        .changes
                                        .iter()
                                        .any(|x| x.object_id == owner
                                            && x.what == ChangeWhat::Opened)
                                );
                                assert_ne!(
                                    before.object(c.object_id).map(|b| b.pose),
                                    Some(o.pose)
                                );
                            }
                            ChangeWhat::Added => {
                                assert!(before.object(c.object_id).is_none(), "new id");
                                assert!(c.object_id >= before.next_id());
                                assert!(after.object(c.object_id).is_some_and(|o| o.visible));
                            }
                            other => panic!("appearance does not {other:?}"),
                        }
                    }
                }
                ChangeLevel::Shift => {
                    let [c] = &level.changes[..] else {
                        panic!("one object moves")
                    };
                    assert_ne!(c.parent_before, c.parent_after, "another support");
                    let d = dist(c.centroid_before, c.centroid_after);
                    assert!(d > 1.0, "shifted only {d} m");
                    assert_eq!(level.views.len(), 18, "old and new place observed");
                }
                ChangeLevel::Nudge => {
                    let [c] = &level.changes[..] else {
                        panic!("one object moves")
                    };
                    assert_eq!(c.what, ChangeWhat::Moved);
                    assert_eq!(c.parent_before, c.parent_after, "same support");
                    let d = dist(c.centroid_before, c.centroid_after);
                    assert!((0.05..0.15).contains(&d), "nudged {d} m");
                }
                ChangeLevel::Removal => {
                    let [c] = &level.changes[..] else {
                        panic!("one object goes")
                    };
                    assert_eq!(c.what, ChangeWhat::Removed);
                    assert!(after.object(c.object_id).is_none());
                    assert!(before.object(c.object_id).is_some());
                }
            }
            // Objects no change names keep their pose (except what rides on an opened front).
            let named: Vec<u32> = level.changes.iter().map(|c| c.object_id).collect();
            for o in &before.objects {
                if named.contains(&o.id) || o.parent.is_some_and(|p| named.contains(&p)) {
                    continue;
                }
                let a = after.object(o.id).expect("unchanged objects stay");
                assert_eq!(a.pose, o.pose, "object {} moved silently", o.id);
            }
            before = after.clone();
        }
        let small_after = before
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Small)
            .count();
        let small_before = plan
            .scene
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Small)
            .count();
        assert_eq!(small_after, small_before, "one added, one removed");
    }
    Ok(())
}

#[test]
fn a_small_recording_in_memory() -> Result<(), SimError> {
    let cfg = SimConfig {
        scan_frames: 24,
        image_width: 160,
        image_height: 120,
        fx_px: 96.0,
        fy_px: 96.0,
        min_mask_px: 4,
        ..SimConfig::default()
    };
    let rec = record::record(2, &cfg, NoiseSelection::all(), false)?;
    assert_eq!(rec.scan.len(), 24);
    assert_eq!(rec.levels.len(), 5);
    for f in rec
        .scan
        .iter()
        .chain(rec.levels.iter().flat_map(|l| &l.frames))
    {
        assert_eq!((f.rgb.width, f.rgb.height), (160, 120));
        assert_eq!(f.depth.data.len(), 160 * 120);
        assert_eq!(f.mask.data.len(), 160 * 120);
        for d in &f.detections {
            assert!(d.id != 0 && d.score >= 0.25 && d.score < 1.0);
        }
    }
    assert!(
        rec.scan
            .iter()
            .any(|f| f.detections.iter().any(|d| d.class_name == "floor"))
    );
    assert!(
        rec.scan
            .iter()
            .all(|f| f.detections.iter().all(|d| d.class_name != "ceiling"))
    );
    let period = rec.scan[1].stamp_ns - rec.scan[0].stamp_ns;
    assert_eq!(period, 66_666_667, "15 Hz");
    for (l, lp) in rec.levels.iter().zip(ChangeLevel::ALL) {
        assert_eq!(l.level, lp);
        assert!(!l.frames.is_empty());
    }
    Ok(())
}
