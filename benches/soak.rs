//! Load and soak on loopback (not a criterion bench; CI builds it and never runs it):
//!
//!     cargo bench --bench soak -- [--secs 600] [--interval 30] [--points 120000]
//!         [--nominal-hz 10] [--overload-hz 40] [--clients 8] [--no-registration]
//!
//! Prints a row per interval (RSS, query latency percentiles, scan counters), then the totals
//! and every violated guarantee of the drop policy; exits with 1 if one was violated.
#![allow(clippy::unwrap_used)] // a benchmark that cannot set up fails loudly

use std::time::Duration;

use egomap::app::soak::{SoakOptions, run};

fn parse(args: &[String]) -> Result<SoakOptions, String> {
    let mut o = SoakOptions::default();
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        let mut value = || -> Result<f64, String> {
            let v = it.next().ok_or(format!("{arg} needs a value"))?;
            v.parse()
                .map_err(|_| format!("{arg}: `{v}` is not a number"))
        };
        match arg.as_str() {
            "--secs" => o.duration = Duration::from_secs_f64(value()?),
            "--interval" => o.interval = Duration::from_secs_f64(value()?),
            "--points" => o.points = value()? as usize,
            "--nominal-hz" => o.nominal_hz = value()?,
            "--overload-hz" => o.overload_hz = value()?,
            "--clients" => o.query_clients = value()? as usize,
            "--no-registration" => o.registration = false,
            // cargo bench passes `--bench`.
            "--bench" => {}
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(o)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let options = match parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("soak: {e}");
            std::process::exit(2);
        }
    };
    println!("soak: {options:?}");
    let runtime = egomap::server::client::runtime().expect("tokio runtime");
    let report = match runtime.block_on(run(&options)) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("soak failed: {e}");
            std::process::exit(1);
        }
    };
    let s = &report.status;
    println!(
        "sent {} (nominal) + {} (overloaded); received {}, processed {}, dropped {} (queue full), \
         malformed {}, failed {}; poses {}; query errors {}",
        report.sent[0],
        report.sent[1],
        s.scans_received,
        s.scans_processed,
        s.scans_dropped,
        s.messages_malformed,
        s.scans_failed,
        report.pose_seqs.len(),
        report.query_errors
    );
    let violations = report.violations();
    for v in &violations {
        println!("VIOLATED: {v}");
    }
    if !violations.is_empty() {
        std::process::exit(1);
    }
    println!("every guarantee held");
}
