//! Opens arbitrary bytes as a memory folder's `memory.sqlite` (a file damaged on disk, another
//! program's file, a half-copied folder) and reads everything a command reads: the schema
//! check, the integrity check, the history, every version's map and graph, the keyframe index
//! and the recorded parameters. Errors are the expected outcome; panics, hangs and unbounded
//! allocations are bugs. With `DOVSG_FUZZ_WRITE_STORE_SEED=FILE` set, the binary writes its seed
//! (a small real store) to FILE and exits instead (`make_corpus.sh` does this).
#![no_main]

use dovsg::geometry::math::{Iso3, Vec3};
use dovsg::memory::map::ObjectMap;
use dovsg::memory::object::{MapObject, Voxel};
use dovsg::memory::scene_graph::{Edge, Relation, SceneGraph};
use dovsg::store::{Store, VersionKind};
use libfuzzer_sys::fuzz_target;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

/// One folder per fuzzing process, on tmpfs where there is one: the file is rewritten for
/// every input.
fn folder() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let dir = base.join(format!("dovsg-fuzz-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("fuzz folder");
        dir
    })
}

fuzz_target!(
    init: {
        if let Ok(out) = std::env::var("DOVSG_FUZZ_WRITE_STORE_SEED") {
            if let Err(e) = write_seed(&out) {
                eprintln!("make the store seed: {e}");
                std::process::exit(1);
            }
            std::process::exit(0);
        }
    },
    |data: &[u8]| {
        let dir = folder();
        for leftover in ["memory.sqlite-journal", "memory.sqlite-wal", "memory.sqlite-shm"] {
            let _ = std::fs::remove_file(dir.join(leftover));
        }
        std::fs::write(Store::file_in(dir), data).expect("write the fuzz input");
        let Ok(store) = Store::open(dir) else {
            return;
        };
        let _ = store.check_integrity();
        let _ = store.meta("world_frame");
        let _ = store.head();
        if let Ok(versions) = store.versions() {
            for v in versions.iter().take(64) {
                let _ = store.load(Some(v.version));
            }
        }
        let _ = store.load(None);
        let _ = store.keyframes();
    }
);

fn object(id: u32, class: &str, x0: i32, n: i32) -> MapObject {
    MapObject {
        id,
        class: class.to_string(),
        class_votes: BTreeMap::from([(class.to_string(), 3)]),
        voxels: (x0..x0 + n)
            .map(|x| {
                (
                    [x, -x, 2 * x],
                    Voxel {
                        rgb: [x as u8, 9, 200],
                        count: 2,
                    },
                )
            })
            .collect(),
        image_feature: vec![0.5, -0.5, 0.25],
        text_feature: vec![0.6, 0.8],
        n_detections: 3,
        score_sum: 2.5,
    }
}

/// The seed: a real store with two versions (a build and an update that moved one object) and
/// edges of all three relations, written by the crate's own store code.
fn write_seed(out: &str) -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("dovsg-store-seed-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut map = ObjectMap::new(0.01);
    map.floor_alignment = Iso3::new(Vec3::new(0.0, 0.0, -0.01), Vec3::zeros());
    for (class, x0, n) in [
        ("table", 0, 40),
        ("mug", 100, 8),
        ("drawer", 200, 6),
        ("pen", 300, 4),
    ] {
        let id = map.next_id;
        map.next_id += 1;
        map.objects.insert(id, object(id, class, x0, n));
    }
    let mut graph = SceneGraph::default();
    for (child, parent, relation) in [
        (1, None, Relation::On),
        (2, Some(1), Relation::On),
        (3, Some(1), Relation::Belong),
        (4, Some(3), Relation::Inside),
    ] {
        graph.edges.insert(
            child,
            Edge {
                child,
                parent,
                relation,
                confidence: 0.9,
            },
        );
    }
    let mut store = Store::open_or_create(&dir)?;
    store.set_meta("world_frame", "map")?;
    let v1 = store.commit(VersionKind::Build, None, &map, &graph, "scan.mcap", 1, "{}")?;
    map.objects.insert(2, object(2, "mug", 120, 8));
    store.commit(
        VersionKind::Update,
        Some(v1),
        &map,
        &graph,
        "obs.mcap",
        2,
        "{}",
    )?;
    drop(store);
    std::fs::copy(Store::file_in(&dir), &out)?;
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
