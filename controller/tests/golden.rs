//! Every shipped scenario, with and without `--filter`, run by `controller simulate --no-timing`
//! with the paper's fixed step timing, writes exactly the files whose digests are checked in (`tests/golden/digests.txt`): a
//! restructuring that changes a bit of any output, plots included, fails here.
//!
//! After a deliberate change of behaviour, `FOOTFALL_BLESS=1 cargo test --release -p controller
//! --test integration golden::` rewrites the digests; the commit then says why they changed.

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// FNV-1a, 64 bit: enough to tell two outputs apart (not a security hash).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The shipped configuration with the paper's schedule: fixed step timing
/// (`step_timing.adapt = false`), re-planning once per sample (`timing.replan_period = T`), the
/// behaviour the digests hold.
fn fixed_timing_config(out: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::repo().join("config/hrp2.toml")).unwrap();
    let mut value: toml::Value = toml::from_str(&text).unwrap();
    value["step_timing"]["adapt"] = toml::Value::Boolean(false);
    value["timing"]["replan_period"] = value["timing"]["sample_period"].clone();
    let path = out.with_extension("toml");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    std::fs::write(&path, toml::to_string(&value).unwrap()).unwrap();
    path
}

/// Runs one scenario into `out` and returns `file -> digest`.
fn digests(scenario: &str, filter: bool, out: &Path) -> BTreeMap<String, String> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_controller"));
    cmd.current_dir(common::repo()).arg("simulate").arg(format!("config/scenarios/{scenario}.toml"));
    cmd.args(["--quiet", "--no-timing", "--config"]).arg(fixed_timing_config(out)).arg("--out").arg(out);
    if filter {
        cmd.arg("--filter");
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{scenario}: {}", String::from_utf8_lossy(&o.stderr));
    let mut map = BTreeMap::new();
    for e in std::fs::read_dir(out).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        map.insert(name, format!("{:016x}", fnv1a(&std::fs::read(&p).unwrap())));
    }
    map
}

#[test]
fn shipped_scenarios_write_the_checked_in_outputs() {
    let dir = std::env::temp_dir().join(format!("footfall-golden-{}", std::process::id()));
    let mut lines = Vec::new();
    for name in common::scenario_names() {
        for filter in [false, true] {
            let mode = if filter { "filter" } else { "plain" };
            for (file, digest) in digests(&name, filter, &dir.join(format!("{name}-{mode}"))) {
                lines.push(format!("{name} {mode} {file} {digest}"));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let path = common::repo().join("controller/tests/golden/digests.txt");
    let actual = lines.join("\n") + "\n";
    if std::env::var_os("FOOTFALL_BLESS").is_some() {
        std::fs::write(&path, &actual).unwrap();
        return;
    }
    let expected = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (bless with FOOTFALL_BLESS=1)", path.display()));
    let differ: Vec<_> = expected
        .lines()
        .zip(actual.lines())
        .filter(|(a, b)| a != b)
        .map(|(a, b)| format!("  expected {a}\n  got      {b}"))
        .collect();
    assert!(
        differ.is_empty() && expected.lines().count() == actual.lines().count(),
        "outputs changed:\n{}",
        differ.join("\n")
    );
}
