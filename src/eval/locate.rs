//! `dovsg eval --locate`: grounding measured on synthetic homes (issue 14, "Done when").
//!
//! For each seed the harness synthesises the home and builds its memory from the scan (no
//! change level is applied). Then, for every expected true object `t` (visible, not hidden,
//! not structure) whose TRUE parent edge is `on` or `inside` an expected parent `p`, the phrase
//! `"<t.class> on the <p.class>"` (`in the` for inside) is grounded in the memory exactly as
//! `dovsg locate` does. The answer is correct when the mapped object returned is the one the
//! scorer's matching (`score::match_objects`, class + 0.15 m) pairs with `t`.
//!
//! A case is **ambiguous** when another expected true object has the same class, the same
//! relation and a parent of the same class ("the mug on the table" with two mugs on tables,
//! or one table holding two mugs): the phrase cannot name one object, whatever the map.
//! Every other case is **unambiguous**, and the figure is correct / unambiguous. `belong`
//! edges (parts: "the handle of the cabinet") are not phrased as on/in and are not cases.
//!
//! Failures are classified (first that applies): the true object is not mapped (mapping
//! missed it: no mapped object is matched to it), its parent is not mapped, grounding found
//! nothing (`not_found_object` / `not_found_reference`), the answer is a duplicate of the true
//! object, the memory's graph lacks the true edge (`missing_edge`), the answer is another
//! object of the same class (`wrong_same_class`), or of another class (`wrong_class`).

use crate::config::Config;
use crate::eval::harness::{EvalOptions, Step, evaluate_seed};
use crate::eval::score::{Matching, Truth, ratio};
use crate::geometry::math::Real;
use crate::jobs::JobError;
use crate::jobs::locate::{MemoryView, locate_in};
use crate::jobs::models::Models;
use crate::planning::grounding::{GraphRelation, Locate, NotFoundReason};
use crate::sim::{ObjectTruth, Relation};
use serde::Serialize;
use std::collections::BTreeMap;

/// Why a case failed (see the module docs for the order they are tested in).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocateFailure {
    ObjectNotMapped,
    ParentNotMapped,
    NotFoundObject,
    NotFoundReference,
    Duplicate,
    MissingEdge,
    WrongSameClass,
    WrongClass,
}

impl LocateFailure {
    pub fn name(self) -> &'static str {
        match self {
            LocateFailure::ObjectNotMapped => "object_not_mapped",
            LocateFailure::ParentNotMapped => "parent_not_mapped",
            LocateFailure::NotFoundObject => "not_found_object",
            LocateFailure::NotFoundReference => "not_found_reference",
            LocateFailure::Duplicate => "duplicate",
            LocateFailure::MissingEdge => "missing_edge",
            LocateFailure::WrongSameClass => "wrong_same_class",
            LocateFailure::WrongClass => "wrong_class",
        }
    }
}

/// One phrase asked of one memory.
#[derive(Clone, Debug, Serialize)]
pub struct LocateCase {
    pub seed: u64,
    pub phrase: String,
    pub true_id: u32,
    /// The mapped object matched to the true one, if any.
    pub expected: Option<u32>,
    /// The mapped object returned, if any.
    pub got: Option<u32>,
    pub got_class: Option<String>,
    pub via: Option<String>,
    pub ambiguous: bool,
    pub failure: Option<LocateFailure>,
}

/// One seed's tally.
#[derive(Clone, Debug, Serialize)]
pub struct LocateSeed {
    pub seed: u64,
    pub cases: usize,
    pub ambiguous: usize,
    pub correct: usize,
}

/// The whole measurement.
#[derive(Clone, Debug, Serialize)]
pub struct LocateEvalReport {
    pub text_model: String,
    pub seeds: Vec<LocateSeed>,
    /// Objects with an on/inside parent in the true graph, all seeds.
    pub cases: usize,
    pub ambiguous: usize,
    pub unambiguous: usize,
    pub correct: usize,
    /// correct / unambiguous (the figure).
    pub rate: Real,
    /// Unambiguous cases whose object and parent are both mapped, and the rate among them
    /// (grounding alone, mapping misses aside).
    pub mapped: usize,
    pub mapped_rate: Real,
    pub failures_by_class: BTreeMap<String, usize>,
    /// Every failed unambiguous case.
    pub failures: Vec<LocateCase>,
}

fn word(r: Relation) -> Option<&'static str> {
    match r {
        Relation::On => Some("on"),
        Relation::Inside => Some("in"),
        Relation::Belong => None,
    }
}

/// The cases of one truth: (object, parent, phrase, ambiguous).
pub fn cases(truth: &Truth<'_>) -> Vec<(ObjectTruth, ObjectTruth, String, bool)> {
    let expected = truth.expected();
    let by_id: BTreeMap<u32, &ObjectTruth> = expected.iter().map(|t| (t.id, t)).collect();
    let parent_of = |t: &ObjectTruth| -> Option<(&ObjectTruth, Relation)> {
        let p = by_id.get(&t.parent?)?;
        let r = t.relation?;
        word(r).map(|_| (*p, r))
    };
    let mut out = Vec::new();
    for t in &expected {
        let Some((p, r)) = parent_of(t) else {
            continue;
        };
        let ambiguous = expected.iter().any(|u| {
            u.id != t.id
                && u.class == t.class
                && parent_of(u).is_some_and(|(up, ur)| ur == r && up.class == p.class)
        });
        let phrase = format!("{} {} the {}", t.class, word(r).unwrap_or("on"), p.class);
        out.push((t.clone(), p.clone(), phrase, ambiguous));
    }
    out
}

fn mapped_id(matching: &Matching, true_id: u32) -> Option<u32> {
    matching
        .map_to_true
        .iter()
        .find(|(_, t)| **t == true_id)
        .map(|(m, _)| *m)
}

/// Grounds every case of one scored memory.
pub fn locate_cases(
    config: &Config,
    models: &Models,
    seed: u64,
    view: &MemoryView,
    truth: &Truth<'_>,
    matching: &Matching,
) -> Result<Vec<LocateCase>, JobError> {
    let mut out = Vec::new();
    for (t, p, phrase, ambiguous) in cases(truth) {
        let expected = mapped_id(matching, t.id);
        let parent = mapped_id(matching, p.id);
        let result = locate_in(config, view, models, &phrase)?;
        let (got, via, not_found) = match &result {
            Locate::Found(g) => (Some(g.object.id), g.via.clone(), None),
            Locate::NotFound { reason, .. } => (None, None, Some(*reason)),
        };
        let got_class = got.and_then(|id| {
            view.objects
                .iter()
                .find(|o| o.id == id)
                .map(|o| o.class.clone())
        });
        let want_rel = match t.relation {
            Some(Relation::Inside) => GraphRelation::Inside,
            _ => GraphRelation::On,
        };
        let has_edge = |child: u32, parent: u32| {
            view.edges.iter().any(|e| {
                e.child == child
                    && e.relation == want_rel
                    && (e.parent == Some(parent)
                        || e.parent.is_some_and(|q| {
                            view.edges.iter().any(|b| {
                                b.child == q
                                    && b.relation == GraphRelation::Belong
                                    && b.parent == Some(parent)
                            })
                        }))
            })
        };
        let failure = if got.is_some() && got == expected {
            None
        } else if expected.is_none() {
            Some(LocateFailure::ObjectNotMapped)
        } else if parent.is_none() {
            Some(LocateFailure::ParentNotMapped)
        } else if let Some(reason) = not_found {
            Some(match reason {
                NotFoundReason::NoObjectMatch => LocateFailure::NotFoundObject,
                NotFoundReason::NoReferenceMatch => LocateFailure::NotFoundReference,
            })
        } else if got.is_some_and(|g| matching.duplicates.contains(&g)) {
            Some(LocateFailure::Duplicate)
        } else if let (Some(e), Some(pm)) = (expected, parent)
            && !has_edge(e, pm)
        {
            Some(LocateFailure::MissingEdge)
        } else if got_class.as_deref() == Some(t.class.as_str()) {
            Some(LocateFailure::WrongSameClass)
        } else {
            Some(LocateFailure::WrongClass)
        };
        out.push(LocateCase {
            seed,
            phrase,
            true_id: t.id,
            expected,
            got,
            got_class,
            via,
            ambiguous,
            failure,
        });
    }
    Ok(out)
}

/// Runs the measurement over `opts.seeds` (`opts.levels` is ignored: only the scan is built).
pub fn evaluate_locate(config: &Config, opts: &EvalOptions) -> Result<LocateEvalReport, JobError> {
    let models = Models::load(config, opts.offline)?;
    let scan_only = EvalOptions {
        levels: Vec::new(),
        ..opts.clone()
    };
    let mut all = Vec::new();
    let mut seeds = Vec::new();
    for &seed in &opts.seeds {
        let mut cases = Vec::new();
        evaluate_seed(config, &scan_only, seed, &mut |step: &Step<'_>| {
            let view = MemoryView::load(step.memory)?;
            cases = locate_cases(config, &models, seed, &view, step.truth, step.matching)?;
            Ok(())
        })?;
        let unamb: Vec<&LocateCase> = cases.iter().filter(|c| !c.ambiguous).collect();
        seeds.push(LocateSeed {
            seed,
            cases: cases.len(),
            ambiguous: cases.len() - unamb.len(),
            correct: unamb.iter().filter(|c| c.failure.is_none()).count(),
        });
        tracing::info!(seed, cases = cases.len(), "locate cases scored");
        all.extend(cases);
    }
    let unamb: Vec<&LocateCase> = all.iter().filter(|c| !c.ambiguous).collect();
    let correct = unamb.iter().filter(|c| c.failure.is_none()).count();
    let mapped: Vec<&&LocateCase> = unamb
        .iter()
        .filter(|c| {
            !matches!(
                c.failure,
                Some(LocateFailure::ObjectNotMapped | LocateFailure::ParentNotMapped)
            )
        })
        .collect();
    let mut failures_by_class = BTreeMap::new();
    for f in unamb.iter().filter_map(|c| c.failure) {
        *failures_by_class.entry(f.name().to_string()).or_insert(0) += 1;
    }
    let report = LocateEvalReport {
        text_model: crate::perception::TextEmbedder::name(&models.text).to_string(),
        cases: all.len(),
        ambiguous: all.len() - unamb.len(),
        unambiguous: unamb.len(),
        correct,
        rate: ratio(correct, unamb.len()),
        mapped: mapped.len(),
        mapped_rate: ratio(correct, mapped.len()),
        failures_by_class,
        failures: unamb
            .iter()
            .filter(|c| c.failure.is_some())
            .map(|c| (*c).clone())
            .collect(),
        seeds,
    };
    super::harness::write_json_out(opts.json_out.as_deref(), &report)?;
    Ok(report)
}

impl crate::jobs::Report for LocateEvalReport {
    fn text(&self) -> String {
        let mut out = format!(
            "locate \"<class> on/in the <parent class>\" (text model: {})\n{:>5} {:>6} {:>6} {:>7} {:>8}\n",
            self.text_model, "seed", "cases", "ambig", "correct", "of unamb"
        );
        for s in &self.seeds {
            out += &format!(
                "{:>5} {:>6} {:>6} {:>7} {:>8}\n",
                s.seed,
                s.cases,
                s.ambiguous,
                s.correct,
                s.cases - s.ambiguous
            );
        }
        out += &format!(
            "unambiguous: {} / {} correct = {:.1} % ({} ambiguous left out); with object and parent mapped: {} / {} = {:.1} %\n",
            self.correct,
            self.unambiguous,
            100.0 * self.rate,
            self.ambiguous,
            self.correct,
            self.mapped,
            100.0 * self.mapped_rate
        );
        for (class, n) in &self.failures_by_class {
            out += &format!("  {class}: {n}\n");
        }
        for c in &self.failures {
            out += &format!(
                "  seed {} \"{}\": true #{} mapped {} got {} {} {}: {}\n",
                c.seed,
                c.phrase,
                c.true_id,
                c.expected.map_or("-".to_string(), |i| format!("#{i}")),
                c.got.map_or("-".to_string(), |i| format!("#{i}")),
                c.got_class.as_deref().unwrap_or(""),
                c.via.as_deref().unwrap_or(""),
                c.failure.map_or("", |f| f.name())
            );
        }
        out
    }
}
