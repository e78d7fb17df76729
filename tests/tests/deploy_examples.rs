//! The shipped cluster job files (`deploy/`) run as their schedulers would run them, with
//! `AIRCAP_GS=echo` standing in for the binary so the exact `aircap-gs` command line each task
//! would run comes back; every flag in it is then checked against the real binary's `--help`.
//! (`tests/tests/offline_fit.rs` runs the same Slurm scripts with the real binary on a real
//! session and checks the merge equals the single run.)

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use aircap_tests::{bin_path, workspace_root};

/// Runs a script (or `bash -c` text) with `env`; stdout, stderr, success.
fn bash(args: &[&str], env: &[(&str, String)]) -> (String, String, bool) {
    let mut c = Command::new("bash");
    c.args(args).current_dir(workspace_root()).env("AIRCAP_GS", "echo");
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("bash");
    (
        String::from_utf8_lossy(&o.stdout).trim().to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
        o.status.success(),
    )
}

/// The flags of an `aircap-gs` subcommand, from its `--help`.
fn flags_of(sub: &str) -> Vec<String> {
    let o = Command::new(bin_path("aircap-gs").unwrap())
        .args([sub, "--help"])
        .output()
        .unwrap();
    assert!(o.status.success());
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .filter(|w| w.starts_with("--"))
        .map(|w| w.trim_end_matches(',').to_string())
        .collect()
}

/// Every `--flag` of an echoed command line is one the binary has.
fn assert_flags_exist(line: &str) {
    let mut words = line.split_whitespace();
    let sub = words.next().expect("a subcommand");
    let known = flags_of(sub);
    for w in words.filter(|w| w.starts_with("--")) {
        assert!(known.iter().any(|k| k == w), "aircap-gs {sub} has no {w}: {line}");
    }
}

#[test]
fn slurm_array_tasks_run_the_shard_and_detection_commands() {
    let out = tempfile::tempdir().unwrap();
    let o = out.path().display().to_string();
    for (pass, want) in [("fit", "--out {o}/parts/3"), ("detect", "--detect-only")] {
        let (stdout, stderr, ok) = bash(
            &["deploy/slurm/fit-array.sbatch", "/data/s1", &o],
            &[
                ("AIRCAP_PASS", pass.to_string()),
                ("SLURM_ARRAY_TASK_ID", "3".into()),
                ("SLURM_ARRAY_TASK_COUNT", "8".into()),
                ("SLURM_SUBMIT_DIR", workspace_root().display().to_string()),
            ],
        );
        assert!(ok, "{pass}: {stderr}");
        assert!(stdout.starts_with("fit --quiet --session /data/s1"), "{stdout}");
        assert!(
            stdout.contains("--shard 3/8") && stdout.contains(&want.replace("{o}", &o)),
            "{stdout}"
        );
        assert!(stdout.contains(&format!("--cache-dir {o}/cache")), "{stdout}");
        assert_flags_exist(&stdout);
    }
    // Not run as an array job: a clear refusal, not a shard 0.
    let (_, stderr, ok) = bash(&["deploy/slurm/fit-array.sbatch", "/data/s1", &o], &[]);
    assert!(!ok && stderr.contains("array job"), "{stderr}");
    let (_, stderr, ok) = bash(
        &["deploy/slurm/fit-array.sbatch", "/data/s1", &o],
        &[
            ("AIRCAP_PASS", "render".into()),
            ("SLURM_ARRAY_TASK_ID", "1".into()),
            ("SLURM_ARRAY_TASK_COUNT", "2".into()),
        ],
    );
    assert!(!ok && stderr.contains("AIRCAP_PASS=render"), "{stderr}");
}

#[test]
fn the_merge_script_takes_every_part_and_refuses_none() {
    let out = tempfile::tempdir().unwrap();
    let o = out.path().display().to_string();
    let (_, stderr, ok) = bash(&["deploy/merge.sh", "/data/s1", &o], &[]);
    assert!(!ok && stderr.contains("no parts"), "{stderr}");
    for k in [1, 2, 4] {
        let d = out.path().join(format!("parts/{k}"));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("part.bin"), b"x").unwrap();
    }
    // A shard with nothing to do leaves an empty folder: not a part.
    std::fs::create_dir_all(out.path().join("parts/3")).unwrap();
    let (stdout, stderr, ok) = bash(&["deploy/slurm/merge.sbatch", "/data/s1", &o], &[]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.starts_with(&format!("merge --quiet --session /data/s1 --out {o}/fit")),
        "{stdout}"
    );
    assert_eq!(stdout.matches("part.bin").count(), 3, "{stdout}");
    assert_flags_exist(&stdout);
}

/// `- name: X` / `value: Y` pairs of a manifest's container env.
fn env_of(yaml: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut name = None;
    for l in yaml.lines().map(str::trim) {
        if let Some(n) = l.strip_prefix("- name: ") {
            name = Some(n.to_string());
        } else if let (Some(v), Some(n)) = (l.strip_prefix("value: "), name.take()) {
            out.insert(n, v.trim_matches('"').to_string());
        }
    }
    out
}

fn field(yaml: &str, key: &str) -> Option<String> {
    yaml.lines()
        .map(str::trim)
        .find_map(|l| l.strip_prefix(&format!("{key}: ")).map(str::to_string))
}

#[test]
fn kubernetes_jobs_run_the_shard_commands_with_consistent_counts() {
    let deploy = workspace_root().join("deploy");
    let out = tempfile::tempdir().unwrap();
    let o = out.path().display().to_string();
    for (file, want) in [
        ("kubernetes/detect-indexed-job.yaml", Some("--detect-only")),
        ("kubernetes/fit-indexed-job.yaml", Some("--out {o}/parts/3")),
        ("kubernetes/merge-job.yaml", None),
    ] {
        let yaml = std::fs::read_to_string(deploy.join(file)).unwrap();
        assert_eq!(field(&yaml, "kind").as_deref(), Some("Job"), "{file}");
        let env = env_of(&yaml);
        if want.is_some() {
            assert_eq!(field(&yaml, "completionMode").as_deref(), Some("Indexed"), "{file}");
            let n = field(&yaml, "completions").unwrap();
            assert_eq!(field(&yaml, "parallelism"), Some(n.clone()), "{file}");
            assert_eq!(
                env.get("AIRCAP_SHARDS"),
                Some(&n),
                "{file}: AIRCAP_SHARDS ≠ completions"
            );
        }
        // The container's command, run as the pod would (index 2 = shard 3), with the
        // image's /opt/aircap/deploy being this folder and the volume a temp folder.
        let script = yaml
            .lines()
            .map(str::trim)
            .find_map(|l| l.strip_prefix("- exec "))
            .unwrap_or_else(|| panic!("{file}: no `- exec` container argument"))
            .replace("/opt/aircap/deploy", &deploy.display().to_string());
        let script = format!("exec {script}");
        let mut vars: Vec<(&str, String)> = env.iter().map(|(k, v)| (k.as_str(), v.clone())).collect();
        vars.retain(|(k, _)| *k != "AIRCAP_OUT");
        vars.push(("AIRCAP_OUT", o.clone()));
        vars.push(("JOB_COMPLETION_INDEX", "2".into()));
        if want.is_none() {
            let d = out.path().join("parts/1");
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("part.bin"), b"x").unwrap();
        }
        let (stdout, stderr, ok) = bash(&["-c", &script], &vars);
        assert!(ok, "{file}: {stderr}");
        let session = &env["AIRCAP_SESSION"];
        match want {
            Some(w) => {
                let n = &env["AIRCAP_SHARDS"];
                assert!(stdout.contains(&format!("--shard 3/{n}")), "{file}: {stdout}");
                assert!(stdout.contains(&w.replace("{o}", &o)), "{file}: {stdout}");
            }
            None => assert!(
                stdout.starts_with("merge") && stdout.contains("part.bin"),
                "{file}: {stdout}"
            ),
        }
        assert!(stdout.contains(&format!("--session {session}")), "{file}: {stdout}");
        assert_flags_exist(&stdout);
    }
    assert!(Path::new(&deploy.join("README.md")).is_file());
}
