//! `diaphane bench analysis`: the statistics of a large study, from memory (as the
//! dashboard computes them) and from `trials.csv` (as `analyze` reads it).

use diaphane_study::Var;
use diaphane_study::analysis::{Dataset, Observation, Options, VARIABLES, read_csv};

/// `diaphane bench analysis`: the time to summarise `trials` synthetic trials (four
/// methods, four models, the three parts, 40 trials per participant, values like a real
/// study's) from memory, as the dashboard does, and from a `trials.csv`, as `analyze`
/// does. A markdown report; nothing is asserted.
pub fn bench(trials: usize) -> anyhow::Result<String> {
    use std::time::Instant;
    let methods = ["classic", "ghosting", "labels-over", "opaque"];
    let models = ["adk", "adr1", "gramicidin", "hiv-protease"];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let mut observations = Vec::with_capacity(trials);
    for i in 0..trials {
        let participant = i / 40;
        let method = methods[participant % 4];
        let part = match i % 40 {
            0..=15 => "shape",
            16..=31 => "depth",
            _ => "text",
        };
        let mut o = Observation {
            participant: participant.to_string(),
            method: method.into(),
            model: models[(i / 10) % 4].into(),
            part: part.into(),
            values: [None; VARIABLES.len()],
        };
        let time = 800.0 + 4000.0 * uniform() * uniform();
        o.values[Var::Time.index()] = Some(time);
        match part {
            "shape" => {
                let angle = 40.0 * uniform();
                let tilt = 60.0 * (uniform() - 0.5);
                let slant = 30.0 * (uniform() - 0.5);
                o.values[Var::AngleError.index()] = Some(angle);
                o.values[Var::AbsTiltError.index()] = Some(tilt.abs());
                o.values[Var::AbsSlantError.index()] = Some(slant.abs());
                o.values[Var::TiltError.index()] = Some(tilt);
                o.values[Var::SlantError.index()] = Some(slant);
            }
            "depth" => o.values[Var::DepthError.index()] = Some(f64::from(uniform() < 0.2)),
            _ => o.values[Var::TextError.index()] = Some(f64::from(uniform() < 0.05)),
        }
        observations.push(o);
    }
    let start = Instant::now();
    let mut data = Dataset::new(false);
    for o in &observations {
        data.add(o)?;
    }
    let add_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let report = data.report(&Options::default())?;
    let report_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let mut by_model = Dataset::new(true);
    for o in &observations {
        by_model.add(o)?;
    }
    by_model.report(&Options {
        by_model: true,
        ..Default::default()
    })?;
    let by_model_s = start.elapsed().as_secs_f64();
    // The same trials as CSV (the columns analyze reads), then read back.
    let mut csv = String::from("participant,method,model,part,practice,excluded,");
    csv.push_str(&VARIABLES.map(|v| v.name).join(","));
    csv.push_str("\r\n");
    for o in &observations {
        let values: Vec<String> = o
            .values
            .iter()
            .map(|v| v.map(|x| x.to_string()).unwrap_or_default())
            .collect();
        csv.push_str(&format!(
            "{},{},{},{},0,0,{}\r\n",
            o.participant,
            o.method,
            o.model,
            o.part,
            values.join(",")
        ));
    }
    let start = Instant::now();
    let from_csv = read_csv(csv.as_bytes(), false)?.report(&Options::default())?;
    let csv_s = start.elapsed().as_secs_f64();
    if from_csv != report {
        anyhow::bail!("the CSV gave other numbers than memory");
    }
    Ok(format!(
        "| trials | gather (Dataset::add) | statistics (report) | with per-model summaries | from trials.csv ({:.0} MiB: read + report) |\n|---:|---:|---:|---:|---:|\n| {trials} | {:.0} ms | {:.0} ms | {:.0} ms | {:.0} ms |\n\n{} summaries, {} comparisons, {} omnibus tests. Machine: {} logical CPUs, {} build. Command: `diaphane bench analysis --trials {trials}`.",
        csv.len() as f64 / (1 << 20) as f64,
        add_s * 1e3,
        report_s * 1e3,
        by_model_s * 1e3,
        csv_s * 1e3,
        report.summaries.len(),
        report.comparisons.len(),
        report.omnibus.len(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        if cfg!(debug_assertions) {
            "a dev-profile (opt-level 1)"
        } else {
            "a release"
        }
    ))
}
