//! Fuzzes every scene reader (OBJ + MTL, MGF, VS3, VTK) with mutated seed inputs: no input may
//! panic, and none may take longer than a second. A short run here (`FUZZ_INPUTS`, default 2,000
//! per reader, seed `FUZZ_SEED`, default 1); the recorded campaigns of a million inputs per
//! reader are in FUZZING.md (`FUZZ_INPUTS=1000000 cargo test --test fuzz_readers -- --nocapture`).
//! A glTF target is one more name in `fuzz::READERS` and one arm in `fuzz::run_reader`.

mod fuzz;

use std::time::Duration;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn seed_corpora_are_read_without_errors() {
    for reader in fuzz::READERS {
        for (k, data) in fuzz::corpus(reader).iter().enumerate() {
            assert!(
                fuzz::run_reader(reader, data),
                "{reader} seed {k} is rejected"
            );
        }
    }
}

#[test]
fn readers_survive_mutated_inputs() {
    let inputs = env_u64("FUZZ_INPUTS", 2_000);
    let seed = env_u64("FUZZ_SEED", 1);
    let only = std::env::var("FUZZ_READER").ok();
    let mut failures = Vec::new();
    for reader in fuzz::READERS {
        if only.as_deref().is_some_and(|r| r != reader) {
            continue;
        }
        let r = fuzz::campaign(reader, seed, inputs, Duration::from_secs(1));
        println!(
            "fuzz {reader}: {} inputs in {:.1} s ({} parsed, {} errors), {} panics, {} over 1 s, \
             slowest {:.1} ms, peak RSS {:.0} MiB",
            r.inputs,
            r.elapsed.as_secs_f64(),
            r.accepted,
            r.inputs - r.accepted - r.panics.len() as u64,
            r.panics.len(),
            r.slow.len(),
            r.slowest.as_secs_f64() * 1e3,
            fuzz::peak_rss_mib().unwrap_or(f64::NAN),
        );
        for (index, msg) in r.panics.iter().take(5) {
            failures.push(format!(
                "{reader} input {index} (seed {seed}) panics: {msg}"
            ));
        }
        for (index, dt) in r.slow.iter().take(5) {
            failures.push(format!("{reader} input {index} (seed {seed}) took {dt:?}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Replays one input with the panic hook in place (so a finding shows where it panics):
/// `FUZZ_REPLAY=gltf:1:1584 cargo test --test fuzz_readers -- --ignored replay --nocapture`
/// (reader, seed, index, as a campaign's report names them).
#[test]
#[ignore = "a debugging tool: needs FUZZ_REPLAY=reader:seed:index"]
fn replay() {
    let spec = std::env::var("FUZZ_REPLAY").expect("FUZZ_REPLAY=reader:seed:index");
    let parts: Vec<&str> = spec.split(':').collect();
    assert_eq!(parts.len(), 3, "FUZZ_REPLAY=reader:seed:index, got {spec}");
    let (reader, seed, index) = (
        parts[0],
        parts[1].parse().expect("seed"),
        parts[2].parse().expect("index"),
    );
    let corpus = fuzz::corpus(reader);
    let data = fuzz::input(reader, &corpus, seed, index);
    println!("{} bytes: {:?}", data.len(), String::from_utf8_lossy(&data));
    println!("parsed: {}", fuzz::run_reader(reader, &data));
}
