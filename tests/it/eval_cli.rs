//! `dovsg eval` end to end on two seeds (issue 11): the strict change scores, per seed and
//! level, pinned in `tests/data/eval/pinned.json`. A change to mapping or updating that moves
//! any figure fails here; when the move is wanted, re-pin with `DOVSG_BLESS=1 cargo test
//! eval_cli` and say why in the commit.

use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

const PINNED: &str = "tests/data/eval/pinned.json";

/// Rounded so that a last-bit difference in a mean does not count.
fn r3(v: &Value) -> Value {
    v.as_f64()
        .map_or(Value::Null, |x| json!((x * 1000.0).round() / 1000.0))
}

/// The figures of a report that must not move: no timings, floats to 3 decimals.
fn figures(report: &Value) -> Value {
    let seeds: Vec<Value> = report["seeds"]
        .as_array()
        .map(|a| a.as_slice())
        .unwrap_or_default()
        .iter()
        .map(|s| {
            let levels: Vec<Value> = s["levels"]
                .as_array()
                .map(|a| a.as_slice())
                .unwrap_or_default()
                .iter()
                .map(|l| {
                    let faults: Vec<Value> = l["changes"]["wrong"]
                        .as_array()
                        .map(|a| a.as_slice())
                        .unwrap_or_default()
                        .iter()
                        .map(|w| json!([w["object_id"], w["what"], w["fault"]]))
                        .collect();
                    json!({
                        "level": l["level"],
                        "scda": r3(&l["changes"]["scda"]),
                        "by_kind": l["changes"]["by_kind"],
                        "wrong": faults,
                        "invented": l["changes"]["invented"],
                        "stale_copies": l["changes"]["stale_copies"],
                        "sga": l["scores"]["graph"]["sga"],
                        "local_sga": l["local_sga"],
                        "recall": r3(&l["scores"]["objects"]["recall"]),
                        "precision": r3(&l["scores"]["objects"]["precision"]),
                        "refused": l["refused"],
                    })
                })
                .collect();
            json!({
                "seed": s["seed"],
                "scan_recall": r3(&s["scan"]["objects"]["recall"]),
                "scan_precision": r3(&s["scan"]["objects"]["precision"]),
                "scan_sga": s["scan"]["graph"]["sga"],
                "levels": levels,
            })
        })
        .collect();
    json!({ "seeds": seeds })
}

#[test]
fn eval_on_two_seeds_gives_the_pinned_scores() -> Result<(), Box<dyn std::error::Error>> {
    let dir = tempfile::tempdir()?;
    let report_path = dir.path().join("report.json");
    let out = Command::new(env!("CARGO_BIN_EXE_dovsg"))
        .args([
            "eval",
            "--seeds",
            "1,2",
            "--frames",
            "60",
            "--offline",
            "--quiet",
            // Two seeds on two threads: the pins were made one seed after the other.
            "--jobs",
            "2",
        ])
        .arg("--work")
        .arg(dir.path().join("work"))
        .arg("--json-out")
        .arg(&report_path)
        .output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The table names every change kind column and the strict extras.
    for word in ["SCDA", "moved", "invented", "stale"] {
        assert!(stdout.contains(word), "no {word:?} in\n{stdout}");
    }
    let report: Value = serde_json::from_str(&std::fs::read_to_string(&report_path)?)?;
    let got = figures(&report);
    let pinned = Path::new(env!("CARGO_MANIFEST_DIR")).join(PINNED);
    if std::env::var_os("DOVSG_BLESS").is_some() {
        std::fs::write(&pinned, serde_json::to_string_pretty(&got)? + "\n")?;
    }
    let want: Value = serde_json::from_str(&std::fs::read_to_string(&pinned)?)?;
    assert_eq!(
        got,
        want,
        "eval moved from {PINNED}:\n{}",
        serde_json::to_string_pretty(&got)?
    );
    // Ids in the table are ids, not wrapped integers or debug tuples.
    assert!(!stdout.contains("4294967"), "{stdout}");
    assert!(!stdout.contains("Some("), "{stdout}");
    Ok(())
}
