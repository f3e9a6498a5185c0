//! `trials.csv` into a [`Dataset`]: what `diaphane analyze` reads.

use std::io::Read;

use super::{Dataset, Observation, VARIABLES};

/// Characters that make a spreadsheet read a cell as a formula (OWASP's list): `=`, `+`,
/// `-`, `@`, tab and carriage return.
pub const FORMULA_STARTS: [char; 6] = ['=', '+', '-', '@', '\t', '\r'];

/// A text cell as Diaphane's CSVs write it: one `'` in front of a value that begins with
/// a formula character (so Excel, LibreOffice and Sheets show it as text instead of
/// running it) or with `'` itself (so that the rule can be undone exactly). Numeric
/// columns are never passed through it: numbers stay numbers.
pub fn protect_cell(value: &str) -> std::borrow::Cow<'_, str> {
    if value.starts_with(FORMULA_STARTS) || value.starts_with('\'') {
        format!("'{value}").into()
    } else {
        value.into()
    }
}

/// The value of a text cell written by [`protect_cell`] (the one leading `'` removed).
pub fn unprotect_cell(cell: &str) -> &str {
    cell.strip_prefix('\'').unwrap_or(cell)
}

/// What is wrong with a CSV given to `diaphane analyze`, with where.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("the CSV has no column {0:?} (it needs participant, method, part and at least one variable)")]
    MissingColumn(String),
    #[error("the CSV has none of the variable columns ({})", VARIABLES.map(|v| v.name).join(", "))]
    NoVariables,
    #[error("line {line}: {message}")]
    Bad { line: u64, message: String },
    #[error("reading the CSV: {0}")]
    Read(String),
}

/// Reads `trials.csv` (as `diaphane export trials` writes it, or any CSV with those
/// columns) into a dataset. Rows with `practice` = 1 or `excluded` = 1 are left out
/// when those columns exist; an empty field is no value; text cells are read back
/// through [`unprotect_cell`]. Errors name the line (records
/// counted from the header, line 1).
pub fn read_csv(input: impl Read, by_model: bool) -> Result<Dataset, CsvError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .from_reader(input);
    let headers = reader.headers().map_err(|e| CsvError::Read(e.to_string()))?.clone();
    let column = |name: &str| headers.iter().position(|h| h.trim_start_matches('\u{feff}') == name);
    let need = |name: &str| column(name).ok_or_else(|| CsvError::MissingColumn(name.to_string()));
    let participant = need("participant")?;
    let method = need("method")?;
    let part = need("part")?;
    let model = if by_model {
        Some(need("model")?)
    } else {
        column("model")
    };
    let practice = column("practice");
    let excluded = column("excluded");
    let vars: Vec<(usize, usize)> = VARIABLES
        .iter()
        .enumerate()
        .filter_map(|(i, v)| column(v.name).map(|c| (i, c)))
        .collect();
    if vars.is_empty() {
        return Err(CsvError::NoVariables);
    }
    let mut data = Dataset::new(by_model);
    let mut record = csv::StringRecord::new();
    // The line a record starts on, counted here: the csv crate's own line numbers are
    // off by one with CRLF ends. A record spans one line plus the line breaks inside its
    // quoted fields.
    let mut line: u64 = 1 + headers.iter().map(|h| h.matches('\n').count() as u64).sum::<u64>();
    let mut next_line = line + 1;
    loop {
        line = next_line;
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                return Err(CsvError::Bad {
                    line,
                    message: e.to_string(),
                });
            }
        }
        next_line = line + 1 + record.iter().map(|f| f.matches('\n').count() as u64).sum::<u64>();
        let bad = |message: String| CsvError::Bad { line, message };
        let flag = |c: Option<usize>, name: &str| -> Result<bool, CsvError> {
            match c.map(|c| &record[c]) {
                None | Some("") | Some("0") => Ok(false),
                Some("1") => Ok(true),
                Some(v) => Err(bad(format!("{name} must be 0 or 1, got {v:?}"))),
            }
        };
        if flag(practice, "practice")? || flag(excluded, "excluded")? {
            continue;
        }
        let mut o = Observation {
            participant: unprotect_cell(&record[participant]).to_string(),
            method: unprotect_cell(&record[method]).to_string(),
            model: model
                .map(|c| unprotect_cell(&record[c]).to_string())
                .unwrap_or_default(),
            part: unprotect_cell(&record[part]).to_string(),
            values: [None; VARIABLES.len()],
        };
        for &(i, c) in &vars {
            let text = record[c].trim();
            if text.is_empty() {
                continue;
            }
            let x: f64 = text
                .parse()
                .map_err(|_| bad(format!("{} is not a number: {text:?}", VARIABLES[i].name)))?;
            o.values[i] = Some(x);
        }
        data.add(&o).map_err(|e| bad(e.0))?;
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn protected_cells_read_back_exactly_and_formulas_never_lead() {
        for v in [
            "=HYPERLINK(\"http://x\",\"y\")",
            "+1",
            "-1",
            "@SUM(A1)",
            "\tx",
            "\rx",
            "'",
            "''=x",
            "'=x",
            "plain",
            "",
            "a=b",
        ] {
            let cell = protect_cell(v);
            assert!(!cell.starts_with(FORMULA_STARTS), "{v:?} → {cell:?}");
            assert_eq!(unprotect_cell(&cell), v);
        }
        assert_eq!(protect_cell("plain"), "plain");
        assert_eq!(protect_cell("=1+1"), "'=1+1");
    }
}
