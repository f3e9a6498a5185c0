//! `trials.csv` into a [`Dataset`]: what `diaphane analyze` reads.

use std::io::Read;

use super::{Dataset, Interner, Part, VARIABLES, check_values};
use crate::columns::{self, trials};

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
/// columns) into a dataset. Rows with `practice` = 1, `excluded` = 1, `pilot` = 1 or `withdrawn` = 1 are left out
/// when those columns exist; an empty field is no value; text cells are read back
/// through [`unprotect_cell`]. Errors name the line (records
/// counted from the header, line 1).
pub fn read_csv(mut input: impl Read, by_model: bool) -> Result<Dataset, CsvError> {
    // Whole, so that it can be split: a million trials are 60–90 MB.
    let mut bytes = Vec::new();
    input
        .read_to_end(&mut bytes)
        .map_err(|e| CsvError::Read(e.to_string()))?;
    read_csv_bytes(&bytes, by_model)
}

/// [`read_csv`] of a file already in memory (`std::fs::read` sizes its buffer once).
pub fn read_csv_bytes(bytes: &[u8], by_model: bool) -> Result<Dataset, CsvError> {
    read_bytes(bytes, by_model, SPLIT_FROM_BYTES, &ExcludedNames::default())
}

/// [`read_csv_bytes`] without the trials of the participants in `left_out` (those an
/// exclusion rule names).
pub fn read_csv_bytes_without(bytes: &[u8], by_model: bool, left_out: &ExcludedNames) -> Result<Dataset, CsvError> {
    read_bytes(bytes, by_model, SPLIT_FROM_BYTES, left_out)
}

/// Participants (their `participant` cells) whose trials a read leaves out.
pub type ExcludedNames = rustc_hash::FxHashSet<Vec<u8>>;

/// Files from this size on are read as two halves, each on a thread of its own, and the
/// second half's dataset is then appended to the first's (smaller ones are not worth a
/// thread).
const SPLIT_FROM_BYTES: usize = 4 << 20;

/// [`read_csv`] of a file in memory; split in two at a record boundary from
/// `split_from` bytes on.
fn read_bytes(bytes: &[u8], by_model: bool, split_from: usize, left_out: &ExcludedNames) -> Result<Dataset, CsvError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(bytes);
    let headers = reader.headers().map_err(|e| CsvError::Read(e.to_string()))?.clone();
    let column = |name: &str| columns::position(&headers, name);
    let need = |name: &str| column(name).ok_or_else(|| CsvError::MissingColumn(name.to_string()));
    let vars: Vec<(usize, usize)> = VARIABLES
        .iter()
        .enumerate()
        .filter_map(|(i, v)| column(v.name).map(|c| (i, c)))
        .collect();
    // Fields are evaluated in order: a missing required column is named before a file
    // without variables is refused.
    let columns = Columns {
        fields: headers.len(),
        participant: need(trials::PARTICIPANT.name)?,
        method: need(trials::METHOD.name)?,
        part: need(trials::PART.name)?,
        model: if by_model {
            Some(need(trials::MODEL.name)?)
        } else {
            column(trials::MODEL.name)
        },
        practice: column(trials::PRACTICE.name),
        excluded: column(trials::EXCLUDED.name),
        // An export that includes pilot runs marks them; they are never analysed.
        pilot: column(trials::PILOT.name),
        // A participant who withdrew and kept their answers is excluded too; the flag
        // says why, and keeps them out even of an export edited by hand to clear
        // `excluded`.
        withdrawn: column(trials::WITHDRAWN.name),
        attention_check: column(trials::ATTENTION_CHECK.name),
        timing_invalid: column(trials::TIMING_INVALID.name),
        time: crate::Var::Time.index(),
        vars: if vars.is_empty() {
            return Err(CsvError::NoVariables);
        } else {
            vars
        },
        left_out,
    };
    let Some(at) = split_at_record(bytes, split_from) else {
        return read_records(bytes, true, 1, &columns, by_model);
    };
    // The second half starts on the line after the first half's last line break.
    let second_line = memchr::memchr_iter(b'\n', &bytes[..at]).count() as u64 + 1;
    let (first, second) = std::thread::scope(|scope| {
        let second = scope.spawn(|| read_records(&bytes[at..], false, second_line, &columns, by_model));
        let first = read_records(&bytes[..at], true, 1, &columns, by_model);
        (first, second.join().expect("reading the second half panicked"))
    });
    // The first error in file order is the one reported.
    let mut data = first?;
    data.append(second?);
    Ok(data)
}

/// Where to cut `bytes` in two so that each half is whole records: after the first line
/// break past the middle that no quoted field holds (an even number of `"` before it).
/// `None` for a file under `split_from` bytes, or with no such break.
fn split_at_record(bytes: &[u8], split_from: usize) -> Option<usize> {
    if bytes.len() < split_from.max(2) {
        return None;
    }
    let middle = bytes.len() / 2;
    let mut quotes = memchr::memchr_iter(b'"', &bytes[..middle]).count();
    let mut at = middle;
    while let Some(i) = memchr::memchr(b'\n', &bytes[at..]).map(|i| at + i) {
        quotes += memchr::memchr_iter(b'"', &bytes[at..i]).count();
        if quotes.is_multiple_of(2) {
            // Past the header (its line break is before any the middle can find in a
            // file of two lines or more) and not the very end.
            return (i + 1 < bytes.len()).then_some(i + 1);
        }
        at = i + 1;
    }
    None
}

/// Where a half's records come from: the csv crate, or, in a half where no field can be
/// quoted, its lines and commas directly.
enum Source<'a> {
    Csv(csv::Reader<&'a [u8]>, csv::ByteRecord),
    Plain(&'a [u8]),
}

/// Whether `half` can be split by lines and commas and give the very records the csv
/// crate gives: no `"` (so no field is quoted: every comma ends a field, every line
/// break a record) and no `\r` but before a `\n` (the csv crate ends a record at a lone
/// `\r` too). What `export trials` writes is such a file unless a text cell needed
/// quotes; a file with any is read by the csv crate.
fn plain(half: &[u8]) -> bool {
    memchr::memchr(b'"', half).is_none() && memchr::memchr_iter(b'\r', half).all(|i| half.get(i + 1) == Some(&b'\n'))
}

/// Where `read_records` finds each column it reads.
struct Columns<'a> {
    fields: usize,
    participant: usize,
    method: usize,
    part: usize,
    model: Option<usize>,
    practice: Option<usize>,
    excluded: Option<usize>,
    pilot: Option<usize>,
    withdrawn: Option<usize>,
    /// Rows of attention checks are left out; a row whose time is invalid (the page was
    /// hidden) keeps its other values.
    attention_check: Option<usize>,
    timing_invalid: Option<usize>,
    /// The index of the time variable.
    time: usize,
    /// (variable index, column).
    vars: Vec<(usize, usize)>,
    left_out: &'a ExcludedNames,
}

/// The trials of `half` (a whole file with its header, or the second half of one) into a
/// dataset of their own; `start_line` is the line of its first byte.
fn read_records(
    half: &[u8],
    with_header: bool,
    start_line: u64,
    columns: &Columns<'_>,
    by_model: bool,
) -> Result<Dataset, CsvError> {
    let Columns {
        fields,
        participant,
        method,
        part,
        model,
        practice,
        excluded,
        pilot,
        withdrawn,
        attention_check,
        timing_invalid,
        time,
        ref vars,
        left_out,
    } = *columns;
    let mut data = Dataset::new(by_model);
    // Consecutive trials of a file sorted by participant mostly share their participant,
    // method and model: the last name seen in each column and its id spare a lookup. In
    // export order (participants interleaved) they seldom do: each column's raw cells
    // seen so far map to their ids, so that a name seen before costs one hash of its
    // bytes, with no UTF-8 check, unquoting or allocation (`export order` in
    // docs/benchmarks.md).
    let mut last: [(Vec<u8>, u32); 3] = Default::default();
    let mut have_last = [false; 3];
    let mut seen: [rustc_hash::FxHashMap<Vec<u8>, u32>; 3] = Default::default();
    let mut source = if plain(half) {
        // The header is one line: no field of this half is quoted.
        let body = if with_header {
            memchr::memchr(b'\n', half).map_or(&half[half.len()..], |i| &half[i + 1..])
        } else {
            half
        };
        Source::Plain(body)
    } else {
        Source::Csv(
            csv::ReaderBuilder::new()
                .has_headers(with_header)
                .flexible(true)
                .from_reader(half),
            csv::ByteRecord::new(),
        )
    };
    // Each field of the current record, as a range of `base`.
    let mut ranges: Vec<std::ops::Range<usize>> = Vec::with_capacity(fields);
    // Source::Csv: the line of byte `counted` of the half; Source::Plain: the line of the
    // next line to read.
    let mut next_line = if with_header && matches!(source, Source::Plain(_)) {
        start_line + 1
    } else {
        start_line
    };
    let mut counted = 0usize;
    loop {
        let mut line = next_line;
        let base: &[u8] = match &mut source {
            Source::Csv(reader, record) => {
                match reader.read_byte_record(record) {
                    Ok(true) => {}
                    Ok(false) => break,
                    Err(e) => {
                        return Err(CsvError::Bad {
                            line,
                            message: e.to_string(),
                        });
                    }
                }
                // The line a record starts on: the line breaks before its first byte,
                // counted here (the csv crate's own line numbers are off by one with
                // CRLF ends, and skip the empty lines it skips).
                let mut at = record.position().map_or(counted, |p| p.byte() as usize).min(half.len());
                // Where the record starts, the crate may still be at the end of the one
                // before it (the `\n` of a CR LF) or at empty lines: none of that is the
                // record, which never starts with a line break.
                while at < half.len() && matches!(half[at], b'\r' | b'\n') {
                    at += 1;
                }
                next_line += memchr::memchr_iter(b'\n', &half[counted.min(at)..at]).count() as u64;
                counted = at.max(counted);
                line = next_line;
                ranges.clear();
                ranges.extend((0..record.len()).map(|i| record.range(i).expect("a field of the record")));
                record.as_slice()
            }
            Source::Plain(rest) => {
                // The next line that is not empty (the csv crate skips empty lines).
                let text = loop {
                    if rest.is_empty() {
                        break None;
                    }
                    let end = memchr::memchr(b'\n', rest).unwrap_or(rest.len());
                    let mut text = &rest[..end];
                    *rest = &rest[(end + 1).min(rest.len())..];
                    line = next_line;
                    next_line += 1;
                    if let Some(t) = text.strip_suffix(b"\r") {
                        text = t;
                    }
                    if !text.is_empty() {
                        break Some(text);
                    }
                };
                let Some(text) = text else { break };
                ranges.clear();
                let mut start = 0;
                for comma in memchr::memchr_iter(b',', text) {
                    ranges.push(start..comma);
                    start = comma + 1;
                }
                ranges.push(start..text.len());
                text
            }
        };
        let record = |c: usize| &base[ranges[c].clone()];
        let bad = |message: String| CsvError::Bad { line, message };
        if ranges.len() != fields {
            return Err(bad(format!(
                "found a record with {} fields, but the header has {fields}",
                ranges.len()
            )));
        }
        let flag = |c: Option<usize>, name: &str| -> Result<bool, CsvError> {
            match c.map(record) {
                None | Some(b"") | Some(b"0") => Ok(false),
                Some(b"1") => Ok(true),
                Some(v) => Err(bad(format!(
                    "{name} must be 0 or 1, got {:?}",
                    String::from_utf8_lossy(v)
                ))),
            }
        };
        if flag(practice, trials::PRACTICE.name)?
            || flag(excluded, trials::EXCLUDED.name)?
            || flag(pilot, trials::PILOT.name)?
            || flag(withdrawn, trials::WITHDRAWN.name)?
            || flag(attention_check, trials::ATTENTION_CHECK.name)?
        {
            continue;
        }
        if !left_out.is_empty() && left_out.contains(record(participant)) {
            continue;
        }
        let time_invalid = flag(timing_invalid, trials::TIMING_INVALID.name)?;
        let text = |c: usize, name: &str| -> Result<&str, CsvError> {
            std::str::from_utf8(record(c))
                .map(unprotect_cell)
                .map_err(|_| bad(format!("the {name} is not UTF-8 text")))
        };
        let mut values = [None; VARIABLES.len()];
        for &(i, c) in vars {
            let cell = record(c).trim_ascii();
            if cell.is_empty() {
                continue;
            }
            // fast-float2: the shortest round-trip parse, on the bytes (no UTF-8 pass).
            let x: f64 = fast_float2::parse(cell).map_err(|_| {
                bad(format!(
                    "{} is not a number: {:?}",
                    VARIABLES[i].name,
                    String::from_utf8_lossy(cell)
                ))
            })?;
            values[i] = Some(x);
        }
        if time_invalid {
            values[time] = None;
        }
        // The checks in Dataset::add's order: part, method, values.
        let part_text = text(part, trials::PART.name)?;
        let Some(part_index) = Part::parse(part_text).map(Part::index) else {
            return Err(bad(format!("part {part_text:?} is not shape, depth or text")));
        };
        let mut id =
            |slot: usize, column: Option<usize>, interner: &mut Interner, name: &str| -> Result<u32, CsvError> {
                let bytes: &[u8] = column.map_or(&[], record);
                if have_last[slot] && last[slot].0 == bytes {
                    return Ok(last[slot].1);
                }
                let i = match seen[slot].get(bytes) {
                    Some(&i) => i,
                    None => {
                        let value = match column {
                            Some(c) => text(c, name)?,
                            None => "",
                        };
                        if slot == 1 && value.is_empty() {
                            return Err(bad("the method is empty".into()));
                        }
                        let i = interner.id(value);
                        seen[slot].insert(bytes.to_vec(), i);
                        i
                    }
                };
                // The buffer is reused: no allocation per change of name.
                last[slot].0.clear();
                last[slot].0.extend_from_slice(bytes);
                last[slot].1 = i;
                have_last[slot] = true;
                Ok(i)
            };
        let who = id(0, Some(participant), &mut data.participants, trials::PARTICIPANT.name)?;
        let method_id = id(1, Some(method), &mut data.methods, trials::METHOD.name)?;
        check_values(&values).map_err(|e| bad(e.0))?;
        let model_id = id(2, model, &mut data.models, trials::MODEL.name)?;
        data.add_ids(part_index, who, method_id, model_id, &values);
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

    /// A CSV of `n` trials with quoted fields, some holding line breaks and commas, so
    /// that the middle of the file may fall inside one.
    fn awkward_csv(n: usize) -> String {
        let mut csv = String::from("participant,method,model,part,response,time_ms,depth_error\r\n");
        for i in 0..n {
            let response = match i % 3 {
                0 => "\"a, \"\"quoted\"\"\r\nanswer\"".to_string(),
                1 => "plain".to_string(),
                _ => format!("\"{}\"", "x\n".repeat(i % 7)),
            };
            csv.push_str(&format!(
                "p{},m{},model{},depth,{response},{},{}\r\n",
                i / 5,
                i % 3,
                i % 2,
                1000 + i,
                i % 2
            ));
        }
        csv
    }

    #[test]
    fn a_split_file_reads_as_the_whole_file() {
        use crate::analysis::Options;
        for n in [1, 2, 3, 10, 57, 400] {
            let csv = awkward_csv(n);
            let whole = read_bytes(csv.as_bytes(), true, usize::MAX, &ExcludedNames::default()).unwrap();
            let split = read_bytes(csv.as_bytes(), true, 0, &ExcludedNames::default()).unwrap();
            assert_eq!(whole.trials(), n as u64);
            assert_eq!(split.trials(), n as u64);
            let options = Options {
                by_model: true,
                ..Default::default()
            };
            assert_eq!(
                whole.report(&options).unwrap(),
                split.report(&options).unwrap(),
                "{n} trials"
            );
        }
    }

    #[test]
    fn the_split_never_falls_inside_a_record() {
        for n in [2, 3, 10, 57, 400] {
            let csv = awkward_csv(n);
            let bytes = csv.as_bytes();
            let at = split_at_record(bytes, 0).expect("a file of several records splits");
            assert_eq!(bytes[at - 1], b'\n');
            // Both halves are whole records: each parses, and the records add up.
            let count = |b: &[u8], headers: bool| {
                csv::ReaderBuilder::new()
                    .has_headers(headers)
                    .from_reader(b)
                    .byte_records()
                    .map(|r| r.unwrap().len())
                    .collect::<Vec<_>>()
            };
            let (first, second) = (count(&bytes[..at], true), count(&bytes[at..], false));
            assert_eq!(first.len() + second.len(), n);
            assert!(first.iter().chain(&second).all(|&fields| fields == 7));
        }
        assert_eq!(split_at_record(b"a,b\n1,2\n", 1 << 20), None, "small files stay whole");
    }

    #[test]
    fn errors_in_the_second_half_name_their_line() {
        let mut csv = awkward_csv(400);
        let lines_before = csv.matches('\n').count();
        csv.push_str("p9,m1,model0,depth,plain,slow,0\r\n");
        let e = read_bytes(csv.as_bytes(), false, 0, &ExcludedNames::default())
            .err()
            .unwrap();
        let whole = read_bytes(csv.as_bytes(), false, usize::MAX, &ExcludedNames::default())
            .err()
            .unwrap();
        assert_eq!(e.to_string(), whole.to_string());
        assert!(
            e.to_string().starts_with(&format!("line {}:", lines_before + 1)),
            "{e} (whole: {whole}), {lines_before}"
        );
        let short = format!("{}p9,m1\r\n", awkward_csv(400));
        let e = read_bytes(short.as_bytes(), false, 0, &ExcludedNames::default())
            .err()
            .unwrap();
        assert!(
            e.to_string()
                .starts_with(&format!("line {}: found a record with 2 fields", lines_before + 1)),
            "{e}"
        );
        // The first error in file order is the one reported.
        let mut early = awkward_csv(400);
        early.insert_str(early.find("\r\n").unwrap() + 2, "p0,m0,model0,depth,plain,early,0\r\n");
        let e = read_bytes(
            format!("{early}p9,m1,model0,depth,plain,late,0\r\n").as_bytes(),
            false,
            0,
            &ExcludedNames::default(),
        )
        .err()
        .unwrap();
        assert!(
            e.to_string().starts_with("line 2:") && e.to_string().contains("early"),
            "{e}"
        );
    }

    /// A file without quotes is split by lines and commas; quoting its method cells sends
    /// it through the csv crate instead. Both must read the same trials, blank lines, CR
    /// LF or LF ends and a missing last line break included, and fail on the same line.
    #[test]
    fn the_plain_path_reads_what_the_csv_crate_reads() {
        use crate::analysis::Options;
        let rows: Vec<String> = (0..300)
            .map(|i| {
                format!(
                    "p{},m{},model{},shape,0,{},{}",
                    i / 7,
                    i % 3,
                    i % 4,
                    900 + i,
                    (i % 11) as f64 * 1.5
                )
            })
            .collect();
        let header = "participant,method,model,part,practice,time_ms,angle_error_deg";
        let mut plain = format!("{header}\r\n");
        for (i, r) in rows.iter().enumerate() {
            plain.push_str(r);
            plain.push_str(match i % 5 {
                0 => "\n",
                1 => "\r\n\r\n",
                2 => "\n\n",
                _ => "\r\n",
            });
        }
        let plain = plain.trim_end().to_string();
        let quoted = plain
            .replace(",m0,", ",\"m0\",")
            .replace(",m1,", ",\"m1\",")
            .replace(",m2,", ",\"m2\",");
        assert!(super::plain(plain.as_bytes()) && !super::plain(quoted.as_bytes()));
        let options = Options {
            by_model: true,
            ..Default::default()
        };
        for split_from in [0, usize::MAX] {
            let a = read_bytes(plain.as_bytes(), true, split_from, &ExcludedNames::default()).unwrap();
            let b = read_bytes(quoted.as_bytes(), true, split_from, &ExcludedNames::default()).unwrap();
            assert_eq!(a.trials(), 300);
            assert_eq!(a.report(&options).unwrap(), b.report(&options).unwrap());
            for bad in [
                "p1,m1,model1,shape,0,fast,1",
                "p1,m1,model1,shape,0",
                "p1,m1,model1,shape,2,5,1",
            ] {
                let with = |text: &str| format!("{text}\r\n{bad}\r\n{}", rows[0].replace(",m0,", ",\"m0\","));
                let ea = read_bytes(with(&plain).as_bytes(), true, split_from, &ExcludedNames::default())
                    .err()
                    .unwrap();
                let eb = read_bytes(with(&quoted).as_bytes(), true, split_from, &ExcludedNames::default())
                    .err()
                    .unwrap();
                assert_eq!(ea.to_string(), eb.to_string());
                let line = plain.matches('\n').count() + 2;
                assert!(ea.to_string().starts_with(&format!("line {line}:")), "{ea}");
            }
        }
    }
}
