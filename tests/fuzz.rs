//! Fuzzing of every decoder reachable from the network or a file, on stable Rust.
//!
//! `cargo fuzz` needs nightly; this is a small mutation fuzzer instead ([`engine`]): byte-level
//! and structure-aware mutations (protobuf varints, CDR lengths, NaN and infinity floats,
//! splices), guided by outcomes: an input reaching a new error path joins the pool. Every
//! execution is checked for a panic, a run over 2 s and an allocation over 64 MiB.
//!
//! - `corpus_inputs_stay_harmless` (CI): every file in `tests/fuzz_corpus/<target>/`.
//! - `short_campaign_finds_nothing` (CI): 300 seeded executions a target.
//! - `campaign` (ignored): `EGOMAP_FUZZ_SECS=60 cargo test --release --all-features campaign --
//!   --ignored --nocapture` fuzzes each target for that long, prints executions per target and
//!   writes the new interesting inputs (`EGOMAP_FUZZ_SAVE=1`) and any finding to the corpus.

mod alloc;
mod engine;
mod seeds;
mod targets;

use std::path::PathBuf;
use std::time::Duration;

use engine::{Finding, campaign, execute};
use targets::targets;

pub fn corpus_dir(target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_corpus")
        .join(target)
}

fn hex_name(bytes: &[u8]) -> String {
    // FNV-1a: a stable file name per input.
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
}

#[test]
fn seeds_are_accepted() {
    for target in &targets() {
        for seed in (target.seeds)() {
            let outcome =
                execute(target, &seed).unwrap_or_else(|f| panic!("{}: {f:?}", target.name));
            assert!(
                outcome.starts_with("ok"),
                "{}: a seed must be valid input, got `{outcome}`",
                target.name
            );
        }
    }
}

#[test]
fn corpus_inputs_stay_harmless() {
    if std::env::var_os("EGOMAP_FUZZ_TRAP").is_some() {
        alloc::TRAP.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    let mut total = 0;
    for target in &targets() {
        let Ok(entries) = std::fs::read_dir(corpus_dir(target.name)) else {
            continue;
        };
        for entry in entries {
            let path = entry.expect("corpus entry").path();
            let input = std::fs::read(&path).expect("corpus file");
            if let Err(finding) = execute(target, &input) {
                panic!("{}: {finding:?}", path.display());
            }
            total += 1;
        }
    }
    println!("fuzz corpus: {total} inputs, all harmless");
    assert!(
        total > 0,
        "the corpus is empty: run the campaign with EGOMAP_FUZZ_SAVE=1"
    );
}

fn report_findings(name: &str, findings: &[(Vec<u8>, Finding)], save: bool) {
    for (input, finding) in findings {
        if save {
            let dir = corpus_dir(name);
            std::fs::create_dir_all(&dir).expect("corpus dir");
            let path = dir.join(format!("finding-{}", hex_name(input)));
            std::fs::write(&path, input).expect("write finding");
            println!("{name}: {finding:?}, saved as {}", path.display());
        } else {
            println!("{name}: {finding:?} on {} bytes", input.len());
        }
    }
}

#[test]
fn short_campaign_finds_nothing() {
    let mut failures = Vec::new();
    for (i, target) in targets().iter().enumerate() {
        let report = campaign(target, 7 + i as u64, 300, Duration::from_secs(10));
        report_findings(target.name, &report.findings, false);
        if !report.findings.is_empty() {
            failures.push(target.name);
        }
    }
    assert!(failures.is_empty(), "findings in {failures:?}");
}

#[test]
#[ignore = "a fuzzing campaign: EGOMAP_FUZZ_SECS per target"]
fn campaign_per_target() {
    let secs: f64 = std::env::var("EGOMAP_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let seed: u64 = std::env::var("EGOMAP_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let save = std::env::var("EGOMAP_FUZZ_SAVE").is_ok_and(|v| v == "1");
    let only = std::env::var("EGOMAP_FUZZ_TARGET").ok();
    let mut found = 0;
    for target in targets()
        .iter()
        .filter(|t| only.as_deref().is_none_or(|o| o == t.name))
    {
        let report = campaign(target, seed, u64::MAX, Duration::from_secs_f64(secs));
        println!(
            "{:16} {:>9} execs in {:>6.1} s ({:>7.0}/s), {:>3} outcomes, {} findings",
            target.name,
            report.execs,
            report.elapsed.as_secs_f64(),
            report.execs as f64 / report.elapsed.as_secs_f64(),
            report.outcomes.len(),
            report.findings.len()
        );
        report_findings(target.name, &report.findings, true);
        found += report.findings.len();
        if save {
            let dir = corpus_dir(target.name);
            std::fs::create_dir_all(&dir).expect("corpus dir");
            for input in &report.interesting {
                std::fs::write(dir.join(hex_name(input)), input).expect("write corpus input");
            }
        }
    }
    assert_eq!(found, 0, "findings were saved to tests/fuzz_corpus");
}

#[test]
#[ignore = "a measurement: the slowest requests the default limits allow"]
fn worst_case_requests_under_default_limits() {
    use egomap::server::handlers::Request;
    use egomap::server::{Endpoint, QueryLimits};
    use egomap::wire::proto;
    let limits = QueryLimits::default();
    let state = targets::published_room();
    let zigzag: Vec<f64> = (0..limits.max_path_waypoints)
        .flat_map(|i| {
            if i % 2 == 0 {
                [-40.0, -40.0, -10.0]
            } else {
                [40.0, 40.0, 10.0]
            }
        })
        .collect();
    let n = limits.max_batch_points;
    let cases = [
        (
            "path zigzag",
            Endpoint::Path,
            Request::message(&proto::PathRequest {
                waypoints_xyz: zigzag,
                radius_m: limits.max_nearest_radius_m,
                unknown: 0,
            }),
        ),
        (
            "ray batch",
            Endpoint::Ray,
            Request::message(&proto::RayBatchRequest {
                origins_xyz: vec![0.0; 3 * n],
                directions_xyz: [1.0, 0.3, 0.1].repeat(n),
                max_range_m: limits.max_ray_range_m,
                unknown: 0,
            }),
        ),
        (
            "nearest batch",
            Endpoint::Nearest,
            Request::message(&proto::NearestBatchRequest {
                points_xyz: [30.0, 30.0, 30.0].repeat(n),
                max_distance_m: Some(limits.max_nearest_radius_m),
            }),
        ),
        (
            "box",
            Endpoint::Box,
            Request::params("min_x=-500;min_y=-500;min_z=-500;max_x=500;max_y=500;max_z=500"),
        ),
    ];
    for (name, endpoint, request) in cases {
        let started = std::time::Instant::now();
        let answer = egomap::server::handlers::answer(endpoint, state, &limits, &request);
        println!(
            "{name:14} {:8.1} ms  {}",
            started.elapsed().as_secs_f64() * 1e3,
            answer.map_or_else(|e| e.message, |a| format!("{} bytes", a.bytes.len()))
        );
    }
}

#[cfg(feature = "mcap")]
#[test]
fn regression_mcap_record_length_claim_allocates_no_gib() {
    // Found by the campaign: a 1 GiB record length in a small file made the reader allocate the
    // whole record-length limit (1 GiB); the limit now follows the file size.
    let input = std::fs::read(corpus_dir("mcap").join("regression-record-length-1gib")).unwrap();
    let mcap = targets().into_iter().find(|t| t.name == "mcap").unwrap();
    assert!(input.len() < 1 << 16);
    if let Err(finding) = execute(&mcap, &input) {
        panic!("{finding:?}");
    }
}

#[cfg(feature = "mcap")]
#[test]
fn regression_mcap_schema_string_length_is_checked_before_allocating() {
    // Found by the campaign: a Header or Schema record whose string length is near 2^32 made the
    // `mcap` crate reserve up to 3.4 GB before finding the record short (an abort on a small
    // robot). Our reader now checks every length prefix against the record's bytes first.
    use egomap::io::mcap::read::{McapReadError, ReadOptions, RecordingReader};
    let findings = [
        "finding-4115a4444836ff34",
        "finding-a3e147ff321b9454",
        "finding-a63f60656d0c0ba0",
        "finding-f6d3f13bc310567c",
    ];
    for name in findings {
        let input = std::fs::read(corpus_dir("mcap").join(name)).unwrap();
        alloc::reset();
        let mut reader = RecordingReader::with_source_len(
            std::io::Cursor::new(&input),
            std::path::Path::new(name),
            ReadOptions::default(),
            input.len() as u64,
        );
        let records = reader.by_ref().count();
        let largest = alloc::largest();
        let warning = reader.warning();
        println!("{name}: {records} records, largest allocation {largest} B, {warning:?}");
        assert!(
            matches!(warning, Some(McapReadError::BadLength { source, .. })
                if source.length > input.len() as u64),
            "{name}: expected a length warning, got {warning:?}"
        );
        assert!(largest < 4 << 20, "{name}: allocated {largest} bytes");
    }
}

/// The damaged MCAP files of issue 18 in the corpus (the flipped zstd byte is built from the
/// seed recording by [`flipped_zstd_byte`]).
#[cfg(feature = "mcap")]
pub const ISSUE_18_MCAP: [&str; 6] = [
    "regression-issue18-opcode-01-length-1e12",
    "regression-issue18-opcode-05-length-2pow40",
    "regression-issue18-opcode-06-length-2pow40",
    "regression-issue18-opcode-7f-length-2pow40",
    "regression-issue18-magic-then-random",
    "regression-issue18-cut-at-100-bytes",
];

/// The seed recording with one byte flipped in the middle of its first chunk's zstd data.
#[cfg(feature = "mcap")]
fn flipped_zstd_byte() -> Vec<u8> {
    let mut file = seeds::mcap().remove(0);
    let le64 = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    let mut at = 8;
    while file[at] != 0x06 {
        at += 9 + le64(&file, at + 1) as usize;
    }
    // Chunk body: start and end time, uncompressed size, CRC, compression, compressed size.
    let body = at + 9;
    let name_len = u32::from_le_bytes(file[body + 28..body + 32].try_into().unwrap()) as usize;
    assert_eq!(&file[body + 32..body + 32 + name_len], b"zstd");
    let data = body + 32 + name_len + 8;
    let size = le64(&file, body + 32 + name_len) as usize;
    file[data + size / 2] ^= 0xff;
    file
}

#[cfg(feature = "mcap")]
#[test]
fn regression_issue18_damaged_mcap_files_warn_in_every_read_path() {
    // Issue 18 item 1: a flipped byte in the first chunk's zstd data panicked the ground-truth
    // pre-pass (`capacity overflow`); a record length of 10^12 (opcode 0x01) or 2^40 (0x05,
    // 0x06, unknown) and random bytes after the magic aborted it on a huge allocation, and a
    // cut at 100 bytes was reported as a length limit instead of a truncation. Every read path
    // (scans, ground truth, topics) now warns with nothing invented and allocates no more than
    // the fuzz bound (64 MiB) at once.
    use egomap::io::mcap::ground_truth_from;
    let flipped = flipped_zstd_byte();
    if std::env::var_os("EGOMAP_FUZZ_SAVE").is_some() {
        std::fs::write(
            corpus_dir("mcap").join("regression-issue18-flipped-zstd-byte"),
            &flipped,
        )
        .unwrap();
    }
    let mut inputs = vec![("flipped zstd byte".to_owned(), flipped)];
    for name in ISSUE_18_MCAP {
        inputs.push((
            name.into(),
            std::fs::read(corpus_dir("mcap").join(name)).unwrap(),
        ));
    }
    let mcap = targets().into_iter().find(|t| t.name == "mcap").unwrap();
    for (name, input) in &inputs {
        let outcome = execute(&mcap, input).unwrap_or_else(|f| panic!("{name}: {f:?}"));
        println!("{name}: {outcome}");
        assert!(
            outcome.starts_with("damaged after 0 ok 0 bad"),
            "{name}: {outcome}"
        );
        let path = std::path::Path::new(name);
        let truth = ground_truth_from(std::io::Cursor::new(input), path, input.len() as u64);
        assert!(truth.poses.is_empty(), "{name}");
        let warning = truth
            .warning
            .unwrap_or_else(|| panic!("{name}: no warning"));
        if name.contains("cut-at-100") || name.contains("length") {
            assert!(
                warning.to_string().contains("truncated"),
                "{name}: {warning}"
            );
        }
    }
}
