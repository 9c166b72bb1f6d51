//! `dovsg demo`: the whole long-term loop on a built-in synthetic home. It synthesises the
//! home, builds the memory from the scan, applies the paper's three change levels one after
//! another, and prints for each step the scene-graph diff and the scores against the truth.
//! Every step's `scene_graph.json` is written into the output folder, and its pictures
//! (`dovsg report`: map, graph, page) into a folder named like it (`03-shift/report.html`),
//! drawn against the step before.

use super::JobError;
use crate::config::Config;
use crate::eval::harness::{EvalOptions, SeedResult, Step, evaluate_seed};
use crate::memory::graph_json::{GraphDiff, SceneGraphJson, vanished_shares};
use crate::memory::map::ObjectMap;
use crate::sim::{ChangeLevel, NoiseSelection};
use crate::store::Store;
use std::path::PathBuf;

/// What `demo` is asked to do.
#[derive(Clone, Debug)]
pub struct DemoOptions {
    pub seed: u64,
    pub out: PathBuf,
    pub offline: bool,
    pub noise: NoiseSelection,
    pub frames: Option<u32>,
}

/// Runs the demo, printing each step on stdout as it completes.
pub fn run_demo(config: &Config, opts: &DemoOptions) -> Result<SeedResult, JobError> {
    let mut config = config.clone();
    if opts.offline {
        println!("text features: offline (exact class names, no model)");
    } else {
        println!("{}", super::models::ensure_text_model(&mut config)?);
    }
    std::fs::create_dir_all(&opts.out).map_err(super::write_error(&opts.out))?;
    let eval = EvalOptions {
        seeds: vec![opts.seed],
        noise: opts.noise,
        levels: vec![
            ChangeLevel::Minor,
            ChangeLevel::Appearance,
            ChangeLevel::Shift,
        ],
        work: opts.out.join("work"),
        frames: opts.frames,
        offline: opts.offline,
        quiet: false,
        json_out: None,
        jobs: 1,
    };
    let bar = super::progress_bar(4, "demo", false);
    let mut previous: Option<(SceneGraphJson, ObjectMap)> = None;
    let rule = config.update.moved_rule();
    let mut index = 0;
    let out = opts.out.clone();
    let result = evaluate_seed(&config, &eval, opts.seed, &mut |step: &Step<'_>| {
        bar.inc(1);
        let path = out.join(format!("{index:02}-{}-scene_graph.json", step.name));
        let pictures = out.join(format!("{index:02}-{}", step.name));
        index += 1;
        std::fs::write(&path, step.doc.to_json_pretty()).map_err(super::write_error(&path))?;
        let (map, _) = Store::open(step.memory)?.load(None)?;
        let o = &step.scores.objects;
        let g = &step.scores.graph;
        let mut notes = vec![format!(
            "objects: recall {:.3}, precision {:.3}, duplicates {}; graph: edges P {:.3} R {:.3}, exact (SGA) {}",
            o.recall, o.precision, o.duplicates, g.edge_precision, g.edge_recall, g.sga
        )];
        if let Some(c) = step.changes {
            notes.push(format!(
                "changes right (SCDA): {:.0} %, invented objects {}",
                100.0 * c.scda,
                c.invented.len()
            ));
        }
        let report = super::report::report(
            &config,
            &super::report::ReportOptions {
                memory: step.memory.to_path_buf(),
                out: pictures.clone(),
                version: Some(step.doc.version),
                diff_from: previous.as_ref().map(|(before, _)| before.version),
                colour: crate::report::ColourBy::Object,
                moved: rule,
                notes,
                quiet: true,
            },
        )?;
        bar.suspend(|| {
            println!("\n== {} (memory version {})", step.name, step.doc.version);
            match &previous {
                None => println!("{} objects, {} edges", step.doc.objects.len(), step.doc.edges.len()),
                Some((before, before_map)) => print!(
                    "{}",
                    GraphDiff::between(before, step.doc, &rule, &vanished_shares(before_map, &map))
                        .to_text()
                ),
            }
            println!(
                "objects: recall {:.3} precision {:.3} duplicates {} | graph: edges P {:.3} R {:.3}, exact (SGA) {}",
                o.recall, o.precision, o.duplicates, g.edge_precision, g.edge_recall, g.sga
            );
            if let Some(c) = step.changes {
                let kinds: Vec<String> = c
                    .by_kind
                    .iter()
                    .map(|(kind, t)| format!("{kind} {}/{}", t.correct, t.total))
                    .collect();
                println!(
                    "changes right (SCDA): {:.0} % ({}; invented objects {})",
                    100.0 * c.scda,
                    kinds.join(", "),
                    c.invented.len()
                );
                for w in &c.wrong {
                    println!("  wrong: {w}");
                }
            }
            println!("wrote {}", path.display());
            if let Some(page) = report.files.last() {
                println!("wrote {}", page.display());
            }
        });
        previous = Some((step.doc.clone(), map));
        Ok(())
    })?;
    bar.finish_and_clear();
    Ok(result)
}
