//! The SQL behind the CSV exports and the dashboard's analysis: trials and participants
//! read row by row from the database, formatted by [`crate::export`].

use std::io::Write;

use diaphane_study::Part;
use diaphane_study::columns::{self, device_records, trials};
use diaphane_study::quality::attention_failed_values;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::Store;
use crate::export::{
    Column, CsvSink, Derived, ExportError, ExportOptions, Identifying, Kind, PARTICIPANT_COLUMNS, Source,
    TRIAL_COLUMNS, Table, WriteSink, columns_of, deidentified, method_name, opt_f64, opt_i64, stream_csv,
};

/// What every export's statement selects after its table's stored columns: the
/// participant's method (by index, for [`Derived::Method`]) and consent (for the
/// de-identified clock times).
const INPUTS: [&str; 2] = ["p.method_index", "p.created_at"];

/// The export's statement for `table`: its stored columns by their expressions, in the
/// table's order (so that a row's field `i` is [`columns::stored_index`] `i`), then
/// `inputs` ([`INPUTS`], or none for a file that derives and de-identifies nothing),
/// then `from` (FROM, WHERE and ORDER BY).
fn statement(table: &[Column], inputs: &[&str], from: &str) -> String {
    let stored = table.iter().filter_map(|c| match c.source {
        Source::Sql(e) => Some(e),
        Source::Derived(_) => None,
    });
    let selected: Vec<&str> = stored.chain(inputs.iter().copied()).collect();
    format!("SELECT {} {from}", selected.join(", "))
}

/// A stored value as the CSV writes it, read as its kind says: NULL is an empty field,
/// a number its shortest round-trip form (a non-finite one, which no column should
/// hold, empty rather than `NaN`).
fn stored(r: &AnyRow, i: usize, kind: Kind) -> Result<String, sqlx::Error> {
    Ok(match kind {
        Kind::Integer | Kind::Flag => opt_i64(r.try_get(i)?),
        Kind::Number => opt_f64(r.try_get(i)?),
        Kind::Category | Kind::Text | Kind::Timestamp | Kind::Json => {
            r.try_get::<Option<String>, _>(i)?.unwrap_or_default()
        }
    })
}

/// One row of `table` as the export writes it: every column's field in order (stored
/// ones read by kind, derived ones from `derive`), de-identified where `opts` says so
/// (each by its column's rule, against the participant's consent: the statement's
/// [`INPUTS`]), then without the columns `out` marks.
fn fields(
    table: &[Column],
    out: &[bool],
    r: &AnyRow,
    opts: ExportOptions,
    derive: impl Fn(Derived) -> Result<String, ExportError>,
) -> Result<Vec<String>, ExportError> {
    let mut all = Vec::with_capacity(table.len());
    let mut at = 0;
    for c in table {
        all.push(match c.source {
            Source::Sql(_) => {
                at += 1;
                stored(r, at - 1, c.kind)?
            }
            Source::Derived(d) => derive(d)?,
        });
    }
    if opts.deidentify {
        let consented_at = crate::store::parse_rfc3339(&r.try_get::<String, _>(at + 1)?);
        for (c, v) in table.iter().zip(all.iter_mut()) {
            if c.identifying != Identifying::No {
                *v = deidentified(c, std::mem::take(v), consented_at);
            }
        }
    }
    if out.iter().any(|o| *o) {
        let mut i = 0;
        all.retain(|_| {
            i += 1;
            !out[i - 1]
        });
    }
    Ok(all)
}

/// Which of a table's columns a row leaves out: worked out once per export, so that a
/// row costs one index test per field (a million rows are written in one call).
fn left_out(table: &[Column], columns: &[&Column]) -> Vec<bool> {
    table
        .iter()
        .map(|c| !columns.iter().any(|k| k.name == c.name))
        .collect()
}

/// Where the inputs of [`Derived::AttentionFailed`] are in a `trials.csv` row.
const PART_AT: usize = columns::stored_index(TRIAL_COLUMNS, &trials::PART);
const CHECK_AT: usize = columns::stored_index(TRIAL_COLUMNS, &trials::ATTENTION_CHECK);
const ANGLE_AT: usize = columns::stored_index(TRIAL_COLUMNS, &trials::ANGLE_ERROR_DEG);
const DEPTH_AT: usize = columns::stored_index(TRIAL_COLUMNS, &trials::DEPTH_ERROR);

/// The row's method index: the first of [`INPUTS`], after the stored columns.
fn method_index(table: &[Column], r: &AnyRow) -> Result<i64, sqlx::Error> {
    r.try_get(table.iter().filter(|c| matches!(c.source, Source::Sql(_))).count())
}

impl Store {
    /// Writes `trials.csv` of the study, without pilot runs; returns the number of rows.
    pub async fn export_trials(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_trials_to(slug, &mut WriteSink(out), ExportOptions::default())
            .await
    }

    /// Writes `participants.csv` of the study, without pilot runs; returns the number of
    /// rows.
    pub async fn export_participants(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_participants_to(slug, &mut WriteSink(out), ExportOptions::default())
            .await
    }

    /// `trials.csv` into a sink, streamed from the database; with `include_pilots`, the
    /// pilot runs' trials too, and a `pilot` column that tells them apart.
    pub async fn export_trials_to(
        &self,
        slug: &str,
        sink: &mut impl CsvSink,
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        self.export_table_to(slug, Table::Trials, sink, opts).await
    }

    /// `participants.csv` into a sink, streamed from the database; with
    /// `include_pilots`, the pilot runs too, and a `pilot` column.
    pub async fn export_participants_to(
        &self,
        slug: &str,
        sink: &mut impl CsvSink,
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        self.export_table_to(slug, Table::Participants, sink, opts).await
    }

    /// One of a study's files into a sink: its table's statement over `from` (`$1` the
    /// study, `$2` 1 to include pilot runs, `$3` one participant or 0 for all), each row
    /// written as [`fields`] makes it.
    async fn export_table_to(
        &self,
        slug: &str,
        file: Table,
        sink: &mut impl CsvSink,
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        let study = self.study(slug).await?;
        let (table, from) = match file {
            Table::Trials => (
                TRIAL_COLUMNS,
                "FROM trials t JOIN participants p ON p.id = t.participant_id \
                 WHERE p.study_id = $1 AND (p.pilot = 0 OR $2 = 1) AND ($3 = 0 OR p.id = $3) ORDER BY t.id",
            ),
            Table::Participants => (
                PARTICIPANT_COLUMNS,
                "FROM participants p WHERE p.study_id = $1 AND (p.pilot = 0 OR $2 = 1) AND ($3 = 0 OR p.id = $3) \
                 ORDER BY p.id",
            ),
        };
        // Made only of the column table's constant expressions: no value of anyone's.
        let rows = sqlx::query(sqlx::AssertSqlSafe(statement(table, &INPUTS, from)))
            .bind(study.id)
            .bind(i64::from(opts.include_pilots))
            .bind(opts.participant.unwrap_or(0))
            .fetch(&self.pool);
        let columns = columns_of(table, opts);
        let out = left_out(table, &columns);
        let language = study.language().code();
        stream_csv(sink, &columns, opts, rows, |r| {
            fields(table, &out, r, opts, |d| {
                Ok(match d {
                    Derived::Study => study.slug.clone(),
                    Derived::Method => method_name(&study, method_index(table, r)?).to_string(),
                    Derived::Language => language.to_string(),
                    // Only trials.csv has the column (its inputs are trial columns).
                    Derived::AttentionFailed if file == Table::Trials => {
                        let part = Part::parse(&r.try_get::<String, _>(PART_AT)?);
                        let failed = match (r.try_get::<i64, _>(CHECK_AT)?, part) {
                            (1, Some(p)) => attention_failed_values(
                                p,
                                r.try_get(ANGLE_AT)?,
                                r.try_get::<Option<i64>, _>(DEPTH_AT)?.map(|e| e as f64),
                            ),
                            _ => None,
                        };
                        opt_i64(failed.map(i64::from))
                    }
                    Derived::AttentionFailed => String::new(),
                })
            })
        })
        .await
    }

    /// One participant's device records as CSV ([`device_records::COLUMNS`]): with their
    /// trials and their participants.csv row, everything the study holds about them
    /// (GDPR art. 15).
    pub async fn export_device_records(
        &self,
        participant: i64,
        out: &mut (impl Write + Send),
    ) -> Result<u64, ExportError> {
        let table = device_records::COLUMNS;
        let sql = statement(
            table,
            &[],
            "FROM device_records d WHERE d.participant_id = $1 ORDER BY d.id",
        );
        // Made only of the column table's constant expressions: no value of anyone's.
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(participant)
            .fetch(&self.pool);
        let opts = ExportOptions::default();
        let columns: Vec<&Column> = table.iter().collect();
        let out_none = vec![false; table.len()];
        stream_csv(&mut WriteSink(out), &columns, opts, rows, |r| {
            // Derives nothing: every column is stored.
            fields(table, &out_none, r, opts, |_| Ok(String::new()))
        })
        .await
    }
}
