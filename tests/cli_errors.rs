//! Bad-input suite (issue 8): runs the `needleplan` binary on malformed, truncated and
//! hostile inputs for every subcommand and checks that each fails loudly and cleanly —
//! exactly one `error: ` line on stderr naming the problem, a non-zero exit code, no
//! panic, and no half-written file left in the output folder.

mod cli_common;

use std::path::Path;

use cli_common::{expect_error, no_partial, run_in, Fixture};
use needleplan::volume::{nifti_io, phantom};

fn put_i16(b: &mut [u8], off: usize, v: i16) {
    b[off..off + 2].copy_from_slice(&v.to_le_bytes());
}
fn put_f32(b: &mut [u8], off: usize, v: f32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}

// NIfTI-1 header offsets.
const DIM: usize = 40;
const DATATYPE: usize = 70;
const BITPIX: usize = 72;
const PIXDIM: usize = 76;
const VOX_OFFSET: usize = 108;
const QFORM: usize = 252;
const SFORM: usize = 254;
const SROW_X: usize = 280;

/// Every subcommand that reads a scenario's volume, with `scn` as the scenario.
fn volume_commands<'a>(scn: &'a str, out: &'a str) -> Vec<Vec<&'a str>> {
    vec![
        vec!["scenario", "--check", scn],
        vec!["fields", "--backend", "cpu", "-s", scn, "--out", out],
        vec!["plan", "-s", scn, "--entry=-30,10,60", "--out", out],
        vec![
            "sweep",
            "--backend",
            "cpu",
            "-s",
            scn,
            "--out",
            out,
            "--no-figures",
        ],
    ]
}

/// Checks that a broken volume `file` is refused by every subcommand that reads it,
/// naming the file and `what`.
fn refuse_volume(fx: &Fixture, file: &str, what: &str) {
    let name = Path::new(file)
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let scn = fx.scenario(&format!("{name}.toml"), &name, "");
    let out = fx.s(&format!("out_{name}"));
    for args in volume_commands(&scn, &out) {
        let o = run_in(fx.path(), &args, &[]);
        let line = expect_error(&o, &[&name]);
        // The problem itself, not just the file name, must be in the message.
        let rest = line.replace(file, "").to_lowercase();
        assert!(
            rest.contains(&what.to_lowercase()),
            "{name}: {what:?} not in {line}"
        );
        eprintln!("{} {name}: {line}", args[0]);
        no_partial(Path::new(&out));
    }
}

#[test]
fn nifti_hostile_headers_are_refused() {
    let fx = Fixture::new();
    let cases: Vec<(String, &str)> = vec![
        // Dimensions larger than the data the file holds.
        (
            fx.patched("lying.nii", |b| put_i16(b, DIM + 2, 200)),
            "truncated",
        ),
        // Absurd dimensions: refused before allocating.
        (
            fx.patched("huge.nii", |b| {
                for a in 1..=3 {
                    put_i16(b, DIM + 2 * a, 32000);
                }
            }),
            "refusing to allocate",
        ),
        // Large but under the voxel limit, with almost no data: found truncated while
        // reading in bounded chunks, never allocated up front.
        (
            fx.patched("bigdims.nii", |b| {
                for a in 1..=3 {
                    put_i16(b, DIM + 2 * a, 1000);
                }
            }),
            "truncated",
        ),
        (
            fx.patched("negdim.nii", |b| put_i16(b, DIM + 2, -5)),
            "dimension 1",
        ),
        (
            fx.patched("nanspacing.nii", |b| {
                put_i16(b, SFORM, 0);
                put_i16(b, QFORM, 0);
                put_f32(b, PIXDIM + 4, f32::NAN);
            }),
            "pixdim[1]",
        ),
        (
            fx.patched("zerospacing.nii", |b| {
                put_i16(b, SFORM, 0);
                put_i16(b, QFORM, 1);
                put_f32(b, PIXDIM + 8, 0.0);
            }),
            "pixdim[2]",
        ),
        (
            fx.patched("negspacing.nii", |b| {
                put_i16(b, SFORM, 0);
                put_i16(b, QFORM, 0);
                put_f32(b, PIXDIM + 12, -2.0);
            }),
            "pixdim[3]",
        ),
        // sform present but all zero: no spacing at all.
        (
            fx.patched("zeroaffine.nii", |b| {
                put_i16(b, SFORM, 1);
                for k in 0..12 {
                    put_f32(b, SROW_X + 4 * k, 0.0);
                }
            }),
            "spacing",
        ),
        // sform with two parallel columns: a singular voxel-to-world affine.
        (
            fx.patched("singular.nii", |b| {
                put_i16(b, SFORM, 1);
                let rows = [
                    [2.0, 2.0, 0.0, -90.0],
                    [0.0, 0.0, 2.0, -126.0],
                    [2.0, 2.0, 0.0, -72.0],
                ];
                for (r, row) in rows.iter().enumerate() {
                    for (c, v) in row.iter().enumerate() {
                        put_f32(b, SROW_X + 16 * r + 4 * c, *v);
                    }
                }
            }),
            "singular",
        ),
        (
            fx.patched("nanaffine.nii", |b| {
                put_i16(b, SFORM, 1);
                put_f32(b, SROW_X, f32::NAN);
            }),
            "affine",
        ),
        (
            fx.patched("complex.nii", |b| {
                put_i16(b, DATATYPE, 32);
                put_i16(b, BITPIX, 64);
            }),
            "unsupported datatype",
        ),
        (
            fx.patched("rgb.nii", |b| {
                put_i16(b, DATATYPE, 128);
                put_i16(b, BITPIX, 24);
            }),
            "unsupported datatype",
        ),
        (
            fx.patched("badcode.nii", |b| put_i16(b, DATATYPE, 1234)),
            "datatype",
        ),
        (
            fx.patched("bitpix.nii", |b| put_i16(b, BITPIX, 13)),
            "bitpix",
        ),
        (
            fx.patched("voxoffset.nii", |b| put_f32(b, VOX_OFFSET, 1.0e9)),
            "vox_offset",
        ),
        (
            fx.patched("voxoffsetnan.nii", |b| put_f32(b, VOX_OFFSET, f32::NAN)),
            "vox_offset",
        ),
        (fx.patched("magic.nii", |b| b[344] = b'x'), "magic"),
        (fx.patched("short.nii", |b| b.truncate(200)), "truncated"),
        (
            fx.patched("halfdata.nii", |b| b.truncate(b.len() / 2)),
            "truncated",
        ),
        (fx.patched("empty.nii", |b| b.clear()), "truncated"),
        // gzip magic followed by garbage, and a real gzip stream cut short.
        (
            fx.patched("garbage.nii.gz", |b| {
                b.clear();
                b.extend_from_slice(&[0x1f, 0x8b, 8, 0]);
                b.extend((0..5000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8));
            }),
            "decompress",
        ),
    ];
    // A genuine .nii.gz, cut in the middle of its compressed stream.
    let gz = fx.p("cut.nii.gz");
    nifti_io::write_labels(&gz, &phantom::generate(2.0)).unwrap();
    let mut b = std::fs::read(&gz).unwrap();
    b.truncate(b.len() / 2);
    std::fs::write(&gz, b).unwrap();
    let mut cases = cases;
    cases.push((gz.display().to_string(), "decompress"));
    for (file, what) in &cases {
        refuse_volume(&fx, file, what);
    }
    // A missing file.
    refuse_volume(&fx, &fx.s("missing.nii"), "no such file");
}

#[test]
fn scenario_errors_name_the_key_or_label() {
    let fx = Fixture::new();
    let out = fx.s("out");
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            fx.default_scenario("unknown.toml", "vol.nii", |t| {
                t.replace("kappa_max = 0.025", "kappa_max = 0.025\nkappa_maxx = 1.0")
            }),
            vec!["kappa_maxx"],
        ),
        (
            fx.default_scenario("wrongtype.toml", "vol.nii", |t| {
                t.replace("iterations = 1000", "iterations = \"many\"")
            }),
            vec!["iterations"],
        ),
        (
            fx.default_scenario("syntax.toml", "vol.nii", |t| {
                t.replace("[needle]", "[needle")
            }),
            vec!["syntax.toml"],
        ),
        (
            fx.default_scenario("kappa0.toml", "vol.nii", |t| {
                t.replace("kappa_max = 0.025", "kappa_max = 0.0")
            }),
            vec!["kappa_max"],
        ),
        (
            fx.default_scenario("kappaneg.toml", "vol.nii", |t| {
                t.replace("kappa_max = 0.025", "kappa_max = -0.1")
            }),
            vec!["kappa_max"],
        ),
        (
            fx.default_scenario("rc.toml", "vol.nii", |t| {
                t.replace("r_c = 2.0", "r_c = 20.0")
            }),
            vec!["r_c"],
        ),
        (
            fx.default_scenario("n0.toml", "vol.nii", |t| {
                t.replace("iterations = 1000", "iterations = 0")
            }),
            vec!["iterations"],
        ),
        (
            fx.default_scenario("nolabel.toml", "vol.nii", |t| {
                t.replace("label = 4", "label = 99")
            }),
            vec!["99"],
        ),
        (
            fx.default_scenario("inobstacle.toml", "vol.nii", |t| {
                t.replace("label = 4", "label = 3")
            }),
            vec!["3"],
        ),
        (
            fx.default_scenario("noentry.toml", "vol.nii", |t| {
                t.replace("min_z_mm = 10.0", "min_z_mm = 500.0")
            }),
            vec!["entr"],
        ),
        (fx.s("nosuch.toml"), vec!["nosuch.toml"]),
    ];
    for (scn, needles) in &cases {
        let name = Path::new(scn)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        // Errors found in the file itself are caught by every subcommand; the ones that
        // need the volume or the entry search only where those are used.
        let cmds: Vec<Vec<&str>> = match name.as_str() {
            "noentry.toml" => vec![volume_commands(scn, &out)[3].clone()],
            _ => volume_commands(scn, &out),
        };
        for args in cmds {
            let o = run_in(fx.path(), &args, &[]);
            let line = expect_error(&o, needles);
            eprintln!("{} {name}: {line}", args[0]);
            no_partial(Path::new(&out));
        }
    }
    // N = 0 and a zero thread count from the command line.
    for args in [
        vec![
            "sweep",
            "--backend",
            "cpu",
            "--iterations",
            "0",
            "--out",
            &out,
        ],
        vec![
            "plan",
            "--iterations",
            "0",
            "--entry=-30,10,60",
            "--out",
            &out,
        ],
    ] {
        let o = run_in(fx.path(), &args, &[]);
        expect_error(&o, &["iterations"]);
    }
    // An entry point outside the volume is an error, not a silently infeasible plan.
    let o = run_in(
        fx.path(),
        &[
            "plan",
            "--entry=500,0,0",
            "--iterations",
            "20",
            "--out",
            &out,
        ],
        &[],
    );
    expect_error(&o, &["--entry", "outside the volume"]);
    let o = run_in(fx.path(), &["sweep", "--threads", "0", "--out", &out], &[]);
    expect_error(&o, &["--threads"]);
}

#[test]
fn unwritable_output_is_refused() {
    let fx = Fixture::new();
    std::fs::write(fx.p("afile"), b"x").unwrap();
    let under = fx.s("afile/out");
    let cmds: Vec<Vec<&str>> = vec![
        vec!["phantom", "--out", "afile/p.nii.gz"],
        vec!["fields", "--backend", "cpu", "--out", &under],
        vec![
            "plan",
            "--entry=-30,10,60",
            "--iterations",
            "50",
            "--out",
            &under,
        ],
        vec!["sweep", "--backend", "cpu", "--out", &under, "--no-figures"],
        vec!["merge", "--out", &under, "--no-figures", "afile"],
    ];
    for args in cmds {
        let o = run_in(fx.path(), &args, &[]);
        let line = expect_error(&o, &["afile"]);
        eprintln!("{}: {line}", args[0]);
        // The OS cause appears once, not twice.
        let cause = "Not a directory";
        assert!(line.matches(cause).count() <= 1, "cause repeated: {line}");
    }
    let o = run_in(fx.path(), &["phantom", "--out", "p.txt"], &[]);
    expect_error(&o, &["p.txt"]);
    no_partial(fx.path());
}

#[test]
fn second_run_into_a_locked_dir_is_refused() {
    let fx = Fixture::new();
    let out = fx.p("busy");
    std::fs::create_dir_all(&out).unwrap();
    // A live pid holds the lock: this test's own process.
    std::fs::write(
        out.join(".needleplan.lock"),
        format!("{}\n", std::process::id()),
    )
    .unwrap();
    let o_s = out.display().to_string();
    for args in [
        vec!["sweep", "--backend", "cpu", "--out", &o_s, "--no-figures"],
        vec!["fields", "--backend", "cpu", "--out", &o_s],
        vec![
            "plan",
            "--entry=-30,10,60",
            "--iterations",
            "50",
            "--out",
            &o_s,
        ],
        vec!["merge", "--out", &o_s, "--no-figures", &o_s],
    ] {
        let o = run_in(fx.path(), &args, &[]);
        let line = expect_error(&o, &["busy", "in use"]);
        eprintln!("{}: {line}", args[0]);
    }
    // The lock is left alone and nothing else was written.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec![".needleplan.lock".to_string()]);
}

#[test]
fn merge_of_bad_shards_is_refused() {
    let fx = Fixture::new();
    let out = fx.s("merged");
    // Not a shard folder at all.
    let o = run_in(
        fx.path(),
        &["merge", "--out", &out, "--no-figures", "nowhere"],
        &[],
    );
    expect_error(&o, &["nowhere"]);
    // A manifest that is not JSON.
    std::fs::create_dir_all(fx.p("junk")).unwrap();
    std::fs::write(fx.p("junk/manifest.json"), b"{ not json").unwrap();
    let o = run_in(
        fx.path(),
        &["merge", "--out", &out, "--no-figures", "junk"],
        &[],
    );
    expect_error(&o, &["junk", "manifest.json"]);
    no_partial(Path::new(&out));
}

#[test]
fn study_and_targets_bad_input_is_refused() {
    let fx = Fixture::new();
    let out = fx.s("study_out");
    let scn = fx.scenario("ok.toml", "vol.nii", "");
    for (vary, needles) in [
        ("needle.kappa=0.1", vec!["needle.kappa", "not a key"]),
        ("name=1", vec!["name", "numeric"]),
        ("cost.a2=0.5", vec!["cost.a1"]),
        ("needle.kappa_max=0.1:0.2", vec!["START:STOP:COUNT"]),
        ("needle.kappa_max=0.01,-1", vec!["kappa_max"]),
        ("planner.iterations=10.5", vec!["whole numbers"]),
    ] {
        let o = run_in(
            fx.path(),
            &[
                "study",
                "-s",
                &scn,
                "--backend",
                "cpu",
                "--out",
                &out,
                "--vary",
                vary,
            ],
            &[],
        );
        expect_error(&o, &needles);
        // Refused before any work: nothing written.
        assert!(!Path::new(&out).exists(), "{vary}: {out} was created");
    }
    let two = "targets_min_separation_mm = 20.0\n[[targets]]\nname = \"a\"\nlabel = 4\nside = \"left\"\n[[targets]]\nname = \"a\"\nlabel = 4\nside = \"right\"\n";
    let cases = [
        (
            fx.scenario("dup.toml", "vol.nii", two),
            vec!["\"a\"", "twice"],
        ),
        (
            fx.scenario(
                "slash.toml",
                "vol.nii",
                "[[targets]]\nname = \"../x\"\nlabel = 4\nside = \"left\"\n",
            ),
            vec!["../x"],
        ),
        (
            fx.scenario(
                "absent.toml",
                "vol.nii",
                "[[targets]]\nname = \"x\"\nlabel = 77\nside = \"left\"\n",
            ),
            vec!["\"x\"", "77"],
        ),
        (
            fx.scenario("sep.toml", "vol.nii", "targets_min_separation_mm = 20.0\n"),
            vec!["targets_min_separation_mm"],
        ),
    ];
    for (file, needles) in cases {
        let o = run_in(
            fx.path(),
            &[
                "sweep",
                "--backend",
                "cpu",
                "-s",
                &file,
                "--out",
                &out,
                "--no-figures",
            ],
            &[],
        );
        expect_error(&o, &needles);
        no_partial(Path::new(&out));
    }
    // One-target commands refuse a scenario with [[targets]], naming it.
    let multi = fx.scenario(
        "multi.toml",
        "vol.nii",
        "[[targets]]\nname = \"l\"\nlabel = 4\nside = \"left\"\n",
    );
    let o = run_in(
        fx.path(),
        &["plan", "-s", &multi, "--entry=-30,10,60", "--out", &out],
        &[],
    );
    expect_error(&o, &["[[targets]]"]);
    let o = run_in(
        fx.path(),
        &[
            "sweep",
            "--backend",
            "cpu",
            "-s",
            &multi,
            "--out",
            &out,
            "--shard",
            "0/2",
        ],
        &[],
    );
    expect_error(&o, &["--shard", "[[targets]]"]);
}
