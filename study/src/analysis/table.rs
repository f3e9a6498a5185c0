//! A report as the terminal shows it (`diaphane analyze --format table`).

use super::{Report, Unit};

fn fmt(x: Option<f64>) -> String {
    match x {
        None => "–".into(),
        Some(x) if x.abs() >= 1000.0 => format!("{x:.0}"),
        Some(x) if x.abs() >= 10.0 => format!("{x:.2}"),
        Some(x) => format!("{x:.4}"),
    }
}

impl Report {
    /// A plain-text rendering for the terminal (`--format table`).
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut out = String::new();
        let unit = self.unit;
        let _ = writeln!(
            out,
            "{} trials; unit: {}; {:.0} % intervals; rates: {}",
            self.trials,
            unit.label(),
            self.confidence * 100.0,
            if unit == Unit::Trial {
                self.rate_interval.name()
            } else {
                "t on participants' proportions"
            }
        );
        // What was present but left out, and why (times not positive, implausible).
        for l in &self.left_out {
            let _ = writeln!(out, "left out: {} {} values ({})", l.values, l.variable, l.reason);
        }
        let _ = writeln!(
            out,
            "\n{:<6} {:<20} {:<14} {:<14} {:>7} {:>5} {:>10} {:>10} {:>10}  {:<15} note",
            "part", "variable", "method", "model", "n", "ppl", "estimate", "low", "high", "interval"
        );
        for s in &self.summaries {
            let _ = writeln!(
                out,
                "{:<6} {:<20} {:<14} {:<14} {:>7} {:>5} {:>10} {:>10} {:>10}  {:<15} {}",
                s.part,
                s.variable,
                s.method,
                s.model.as_deref().unwrap_or("(all)"),
                s.n,
                s.participants,
                fmt(s.estimate),
                fmt(s.ci_low),
                fmt(s.ci_high),
                s.interval,
                s.note.as_deref().unwrap_or("")
            );
        }
        let _ = writeln!(
            out,
            "\n{:<6} {:<20} {:<25} {:>10} {:>10} {:>10} {:>9} {:>9} {:>7}  {:<9} note",
            "part", "variable", "a vs b", "estimate", "low", "high", "p", "p (Holm)", "g", "test"
        );
        for c in &self.comparisons {
            let _ = writeln!(
                out,
                "{:<6} {:<20} {:<25} {:>10} {:>10} {:>10} {:>9} {:>9} {:>7}  {:<9} {}",
                c.part,
                c.variable,
                format!("{} vs {}", c.a, c.b),
                fmt(c.estimate),
                fmt(c.ci_low),
                fmt(c.ci_high),
                fmt(c.p),
                fmt(c.p_holm),
                fmt(c.hedges_g),
                c.test,
                c.note.as_deref().unwrap_or("")
            );
        }
        let _ = writeln!(out, "\nomnibus ({} level):", self.unit.name());
        for o in &self.omnibus {
            let _ = writeln!(
                out,
                "{:<6} {:<20} {:<16} statistic {} df {} / {} p {} {}",
                o.part,
                o.variable,
                o.test,
                fmt(o.statistic),
                fmt(o.df1),
                fmt(o.df2),
                fmt(o.p),
                o.note.as_deref().unwrap_or("")
            );
        }
        let _ = writeln!(
            out,
            "\nmixed models: value ~ method + model + (1 | participant), REML, Wald z (time on ln):"
        );
        for m in &self.mixed {
            let _ = writeln!(
                out,
                "{:<6} {:<20} reference {:<12} participant SD {} residual SD {} ({} trials, {} participants) {}",
                m.part,
                m.variable,
                m.reference.as_deref().unwrap_or("–"),
                fmt(m.participant_sd),
                fmt(m.residual_sd),
                m.n_trials,
                m.n_participants,
                m.note.as_deref().unwrap_or("")
            );
            for e in &m.effects {
                let _ = writeln!(
                    out,
                    "{:<27}   {:<14} effect {:>10} se {:>9} [{:>10}, {:>10}] p {:>9}",
                    "",
                    e.method,
                    fmt(Some(e.estimate)),
                    fmt(Some(e.se)),
                    fmt(Some(e.ci_low)),
                    fmt(Some(e.ci_high)),
                    fmt(Some(e.p))
                );
            }
        }
        out
    }
}
