//! Runs of the `needleplan` binary that must succeed and stay traceable (issue 8):
//! manifests in every output folder, the CPU fallback when there is no GPU adapter, and
//! a stopped sweep resumed to the same results as an uninterrupted one.

mod cli_common;

use std::path::Path;

use cli_common::{expect_error, run_in, stderr, Fixture};
use sha2::{Digest, Sha256};

/// A scenario on the fixture's phantom volume, with a coarse entry stride and few RRT*
/// iterations so the runs take about a second.
fn quick_scenario(fx: &Fixture) -> String {
    fx.default_scenario("quick.toml", "vol.nii", |t| {
        t.replace("stride = 1", "stride = 2")
            .replace("iterations = 1000", "iterations = 100")
            .replace("seed = 0", "seed = 11")
    })
}

fn manifest(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest.json");
    serde_json::from_str(&text).expect("manifest.json is JSON")
}

fn sha256_hex(path: &Path) -> String {
    let d = Sha256::digest(std::fs::read(path).unwrap());
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks the fields every manifest must carry.
fn check_manifest(m: &serde_json::Value, subcommand: &str, fx: &Fixture, seed: u64) {
    assert_eq!(m["subcommand"], subcommand);
    assert_eq!(m["needleplan_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(m["seed"], seed);
    let inputs = m["inputs"].as_array().unwrap();
    assert_eq!(inputs.len(), 1, "{inputs:?}");
    assert!(inputs[0]["path"].as_str().unwrap().ends_with("vol.nii"));
    assert_eq!(inputs[0]["sha256"], sha256_hex(&fx.p("vol.nii")));
    // The scenario as resolved: every default spelled out, and it parses back.
    let scn = m["scenario"].as_str().unwrap();
    for key in [
        "kappa_max",
        "epsilon_d",
        "r_c",
        "iterations",
        "cone_samples",
    ] {
        assert!(scn.contains(key), "resolved scenario lacks {key}");
    }
    let back = needleplan::Scenario::from_toml(scn, Path::new(m["scenario_dir"].as_str().unwrap()))
        .expect("the manifest's scenario parses");
    assert_eq!(back.to_toml(), scn);
    let cmd: Vec<&str> = m["command_line"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(cmd.contains(&subcommand), "{cmd:?}");
    let (s, f) = (
        m["started_utc"].as_str().unwrap(),
        m["finished_utc"].as_str().unwrap(),
    );
    assert!(s.ends_with('Z') && f.ends_with('Z') && s <= f, "{s} {f}");
    assert!(m["wall_seconds"].as_f64().unwrap() >= 0.0);
    assert!(!m["compute_device"].as_str().unwrap().is_empty());
}

#[test]
fn fields_and_plan_write_manifests() {
    let fx = Fixture::new();
    let scn = quick_scenario(&fx);
    let out = fx.s("fields");
    let o = run_in(
        fx.path(),
        &["fields", "--backend", "cpu", "-s", &scn, "--out", &out],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m = manifest(Path::new(&out));
    check_manifest(&m, "fields", &fx, 11);
    assert_eq!(m["backend"], "cpu");
    assert!(m["compute_device"].as_str().unwrap().starts_with("CPU"));
    assert!(
        !Path::new(&out).join(".needleplan.lock").exists(),
        "lock released"
    );

    let out = fx.s("plan");
    let o = run_in(
        fx.path(),
        &[
            "plan",
            "-s",
            &scn,
            "--entry=-30,10,60",
            "--seed",
            "5",
            "--iterations",
            "60",
            "--out",
            &out,
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m = manifest(Path::new(&out));
    check_manifest(&m, "plan", &fx, 5);
    assert_eq!(m["iterations"], 60);
    assert!(Path::new(&out).join("path.json").exists());

    let out = fx.s("sweep");
    let o = run_in(
        fx.path(),
        &[
            "sweep",
            "--backend",
            "cpu",
            "-s",
            &scn,
            "--no-figures",
            "--out",
            &out,
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    check_manifest(&manifest(Path::new(&out)), "sweep", &fx, 11);
}

#[test]
fn no_adapter_auto_falls_back_and_gpu_fails() {
    let fx = Fixture::new();
    let scn = quick_scenario(&fx);
    let env = [("NEEDLEPLAN_ADAPTER", "no-such-adapter")];
    for sub in ["fields", "sweep"] {
        let out = fx.s(&format!("auto_{sub}"));
        let mut args = vec![sub, "--backend", "auto", "-s", &scn, "--out", &out];
        if sub == "sweep" {
            args.push("--no-figures");
        }
        let o = run_in(fx.path(), &args, &env);
        let err = stderr(&o);
        assert!(
            o.status.success(),
            "{sub} auto without adapter failed:\n{err}"
        );
        let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
        assert_eq!(warnings.len(), 1, "{sub}: want one warning line:\n{err}");
        assert!(
            warnings[0].contains("CPU") && warnings[0].contains("adapter"),
            "{}",
            warnings[0]
        );
        let m = manifest(Path::new(&out));
        assert!(
            m["compute_device"].as_str().unwrap().starts_with("CPU"),
            "{m}"
        );

        let out = fx.s(&format!("gpu_{sub}"));
        let mut args = vec![sub, "--backend", "gpu", "-s", &scn, "--out", &out];
        if sub == "sweep" {
            args.push("--no-figures");
        }
        let o = run_in(fx.path(), &args, &env);
        let line = expect_error(&o, &["GPU", "adapter", "install"]);
        eprintln!("{sub} --backend gpu: {line}");
    }
}

#[test]
fn stopped_and_resumed_sweep_matches_an_uninterrupted_one() {
    let fx = Fixture::new();
    let scn = quick_scenario(&fx);
    let (full, part) = (fx.s("full"), fx.s("part"));
    let sweep = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "sweep",
            "--backend",
            "cpu",
            "-s",
            &scn,
            "--no-figures",
            "--out",
            out,
        ];
        args.extend_from_slice(extra);
        let o = run_in(fx.path(), &args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        (String::from_utf8_lossy(&o.stdout).into_owned(), stderr(&o))
    };
    // The summary lines count each method's feasible entries, the map search's too.
    let (out, _) = sweep(&full, &[]);
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(Path::new(&full).join("summary.json")).unwrap())
            .unwrap();
    let map = summary["feasible_map"]
        .as_u64()
        .expect("summary.json has feasible_map");
    let line = out
        .lines()
        .find(|l| l.starts_with("feasible, map search:"))
        .unwrap_or_else(|| panic!("no \"feasible, map search\" line in:\n{out}"));
    assert!(
        line.contains(&format!(" {map} (")),
        "{line} (feasible_map = {map})"
    );
    let rrt = out
        .lines()
        .position(|l| l.starts_with("feasible, RRT*"))
        .unwrap();
    assert_eq!(out.lines().nth(rrt + 1), Some(line), "beside the RRT* line");
    let (_, err) = sweep(&part, &["--stop-after", "100", "--threads", "1"]);
    assert!(err.contains("continue with --resume"), "{err}");
    assert!(!Path::new(&part).join("results.csv").exists());
    let m = manifest(Path::new(&part));
    assert!(m["finished_utc"].is_null(), "a stopped run is not finished");
    let (_, err) = sweep(&part, &["--resume"]);
    assert!(err.contains("resumed: 100 entries"), "{err}");
    let a = std::fs::read(Path::new(&full).join("results.csv")).unwrap();
    let b = std::fs::read(Path::new(&part).join("results.csv")).unwrap();
    assert!(a.len() > 100, "results.csv has rows");
    assert!(
        a == b,
        "resumed results.csv differs from the uninterrupted run"
    );
}
