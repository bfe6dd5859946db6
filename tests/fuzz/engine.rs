//! A small coverage-less mutation fuzzer on stable Rust: byte-level and structure-aware
//! mutations of a pool of inputs, outcome-guided (an input whose outcome, the error message with
//! its numbers removed, was never seen joins the pool), checking every execution for a panic, a
//! slow run and a huge allocation.

use std::collections::BTreeSet;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::alloc;

/// Inputs never grow beyond this (bytes).
pub const MAX_INPUT: usize = 1 << 16;
/// One execution slower than this is a finding (a hang in the making).
pub const SLOW: Duration = Duration::from_secs(2);
/// One allocation larger than this from an input of at most [`MAX_INPUT`] bytes is a finding.
pub const HUGE_ALLOCATION: usize = 64 << 20;

/// A decoder under test: runs on bytes and names the outcome (`ok` or the error's kind).
pub struct Target {
    /// Also the folder of its corpus under `tests/fuzz_corpus/`.
    pub name: &'static str,
    /// Decodes (and converts, and answers) `input`; returns a short outcome description.
    pub run: fn(&[u8]) -> String,
    /// Valid inputs to start from.
    pub seeds: fn() -> Vec<Vec<u8>>,
}

/// What is wrong with one execution.
#[derive(Clone, Debug, PartialEq)]
pub enum Finding {
    /// The decoder panicked (the message).
    Panic(String),
    /// It took longer than [`SLOW`].
    Slow(Duration),
    /// It allocated this many bytes at once.
    HugeAllocation(usize),
}

/// Runs `target` once on `input`: its outcome, or what is wrong.
pub fn execute(target: &Target, input: &[u8]) -> Result<String, Finding> {
    alloc::reset();
    let started = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| (target.run)(input)));
    let elapsed = started.elapsed();
    let outcome = result.map_err(|panic| {
        let message = panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
            .unwrap_or_default();
        Finding::Panic(message)
    })?;
    if elapsed > SLOW {
        return Err(Finding::Slow(elapsed));
    }
    let largest = alloc::largest();
    if largest > HUGE_ALLOCATION {
        return Err(Finding::HugeAllocation(largest));
    }
    Ok(outcome)
}

/// An outcome class: the message without numbers and without what it quotes (`` `...` ``), cut
/// to its start, so `cut at byte 17` and `cut at byte 18` are one class, and so are two unknown
/// parameter names.
pub fn outcome_class(outcome: &str) -> String {
    let mut class = String::new();
    let mut quoted = false;
    for c in outcome.chars() {
        match c {
            '`' | '"' | '\'' => quoted = !quoted,
            _ if quoted || c.is_ascii_digit() => {}
            _ => class.push(c),
        }
    }
    class.chars().take(48).collect()
}

/// Most inputs a campaign keeps as interesting (the pool and the saved corpus).
pub const MAX_INTERESTING: usize = 48;

/// What a campaign did.
#[derive(Debug, Default)]
pub struct Report {
    /// Executions.
    pub execs: u64,
    /// Wall time.
    pub elapsed: Duration,
    /// Distinct outcome classes reached.
    pub outcomes: BTreeSet<String>,
    /// Inputs that found a new outcome (the interesting ones, for the corpus).
    pub interesting: Vec<Vec<u8>>,
    /// Inputs with a finding, and the finding.
    pub findings: Vec<(Vec<u8>, Finding)>,
}

/// Fuzzes `target` from its seeds for at most `max_execs` executions and `budget` of time.
pub fn campaign(target: &Target, seed: u64, max_execs: u64, budget: Duration) -> Report {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pool = (target.seeds)();
    let mut report = Report::default();
    let started = Instant::now();
    for input in pool.clone() {
        observe(target, input, &mut report, &mut pool);
    }
    while report.execs < max_execs && started.elapsed() < budget {
        let parent = &pool[rng.random_range(0..pool.len())];
        let other = &pool[rng.random_range(0..pool.len())];
        let child = mutate(&mut rng, parent, other);
        observe(target, child, &mut report, &mut pool);
    }
    report.elapsed = started.elapsed();
    report
}

fn observe(target: &Target, input: Vec<u8>, report: &mut Report, pool: &mut Vec<Vec<u8>>) {
    report.execs += 1;
    match execute(target, &input) {
        Ok(outcome) => {
            let new = report.outcomes.insert(outcome_class(&outcome));
            if new && report.interesting.len() < MAX_INTERESTING {
                report.interesting.push(input.clone());
                pool.push(input);
            }
        }
        Err(finding) => report.findings.push((input, finding)),
    }
}

/// Values that break length and index arithmetic.
const INTERESTING_U32: [u32; 10] = [
    0,
    1,
    2,
    3,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
];

/// One to four mutations of `input` (`other` is the splice partner).
pub fn mutate(rng: &mut ChaCha8Rng, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        mutate_once(rng, &mut out, other);
    }
    out.truncate(MAX_INPUT);
    out
}

fn mutate_once(rng: &mut ChaCha8Rng, out: &mut Vec<u8>, other: &[u8]) {
    let len = out.len();
    let at = |rng: &mut ChaCha8Rng| rng.random_range(0..=len);
    match rng.random_range(0..11) {
        0 if len > 0 => {
            let i = rng.random_range(0..len);
            out[i] ^= 1 << rng.random_range(0..8);
        }
        1 if len > 0 => {
            let i = rng.random_range(0..len);
            out[i] = rng.random();
        }
        2 if len >= 4 => {
            let i = rng.random_range(0..=len - 4);
            let v = INTERESTING_U32[rng.random_range(0..INTERESTING_U32.len())];
            let bytes = if rng.random() {
                v.to_le_bytes()
            } else {
                v.to_be_bytes()
            };
            out[i..i + 4].copy_from_slice(&bytes);
        }
        3 if len >= 8 => {
            let i = rng.random_range(0..=len - 8);
            let v = [f64::NAN, f64::INFINITY, -1e300, 1e300, -0.0][rng.random_range(0..5)];
            out[i..i + 8].copy_from_slice(&v.to_le_bytes());
        }
        4 if len >= 4 => {
            let i = rng.random_range(0..=len - 4);
            let v = [f32::NAN, f32::INFINITY, -1e30, 1e30][rng.random_range(0..4)];
            out[i..i + 4].copy_from_slice(&v.to_le_bytes());
        }
        5 => {
            // A protobuf varint (a length or a tag) of a large value.
            let i = at(rng);
            let v: u64 = [u64::MAX, 1 << 31, 1 << 40, 300, 0x7f][rng.random_range(0..5)];
            out.splice(i..i, varint(v));
        }
        6 => {
            let i = at(rng);
            let n = rng.random_range(1..=16);
            let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            out.splice(i..i, bytes);
        }
        7 if len > 0 => {
            let i = rng.random_range(0..len);
            let j = rng.random_range(i..=len.min(i + 64));
            out.drain(i..j);
        }
        8 if len > 0 => {
            let i = rng.random_range(0..len);
            let j = rng.random_range(i..=len.min(i + 64));
            let copy = out[i..j].to_vec();
            let k = at(rng);
            out.splice(k..k, copy);
        }
        9 if len > 0 => out.truncate(rng.random_range(0..len)),
        10 if !other.is_empty() => {
            let cut = rng.random_range(0..=len);
            let from = rng.random_range(0..other.len());
            out.truncate(cut);
            out.extend_from_slice(&other[from..]);
        }
        _ => out.push(rng.random()),
    }
}

fn varint(mut v: u64) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return out;
        }
        out.push(byte | 0x80);
    }
}
