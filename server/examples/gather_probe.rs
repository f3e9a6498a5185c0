//! What sqlx costs per row on SQLite, apart from Diaphane's own work: the results
//! page's gather query (`Store::analysis_dataset`) over a filled database, its rows only
//! counted, through the `Any` pool the store uses and through native pools with several
//! row-buffer sizes, each with the store's plan and with one that scans `trials` in id
//! order (`CROSS JOIN`). Figures in docs/benchmarks.md ("The results page over a
//! database of a million trials"). The queries are copies of the store's (change them
//! together), over study id 1: the only study of a database `bench results` filled.
//! Fill one first:
//!
//! ```sh
//! target/release/diaphane bench results --database sqlite:///tmp/r.db --trials 1000000 --repeat 1
//! cargo run --release -p diaphane-server --example gather_probe -- sqlite:///tmp/r.db
//! ```

use futures_util::TryStreamExt;
use sqlx::Row;
use std::str::FromStr;
use std::time::Instant;

const Q: &str = "SELECT p.id AS participant, p.method_index, t.model, t.part, t.time_ms, t.angle_error_deg, \
             t.tilt_error_deg, t.slant_error_deg, t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, \
             t.text_error, t.timing_invalid FROM trials t JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 AND t.practice = 0 AND t.attention_check = 0 AND p.state <> 'excluded' \
             ORDER BY t.id";
const QX: &str = "SELECT p.id AS participant, p.method_index, t.model, t.part, t.time_ms, t.angle_error_deg, \
             t.tilt_error_deg, t.slant_error_deg, t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, \
             t.text_error, t.timing_invalid FROM trials t CROSS JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 AND t.practice = 0 AND t.attention_check = 0 AND p.state <> 'excluded' \
             ORDER BY t.id";

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Some(url) = std::env::args().nth(1) else {
        return Err("usage: gather_probe sqlite://FILE (a database filled by `diaphane bench results`)".into());
    };
    sqlx::any::install_default_drivers();
    let any = sqlx::any::AnyPoolOptions::new()
        .max_connections(2)
        .connect(&url)
        .await?;
    for (name, q) in [("any plain", Q), ("any cross", QX)] {
        let s = Instant::now();
        let mut rows = sqlx::query(q).bind(1i64).fetch(&any);
        let mut n = 0u64;
        let mut sum = 0.0;
        while let Some(r) = rows.try_next().await? {
            n += 1;
            sum += r.try_get::<f64, _>(4)?;
        }
        println!("{name}: {n} rows {sum} in {:.0} ms", s.elapsed().as_secs_f64() * 1e3);
    }
    for buf in [50usize, 1024, 16384] {
        let opts = sqlx::sqlite::SqliteConnectOptions::from_str(&url)?.row_buffer_size(buf);
        let pool = sqlx::sqlite::SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(opts)
            .await?;
        for (name, q) in [("native plain", Q), ("native cross", QX)] {
            let s = Instant::now();
            let mut rows = sqlx::query(q).bind(1i64).fetch(&pool);
            let mut n = 0u64;
            let mut sum = 0.0;
            while let Some(r) = rows.try_next().await? {
                n += 1;
                sum += r.try_get::<f64, _>(4)?;
                let _m: &str = r.try_get(2)?;
            }
            println!(
                "{name} buf {buf}: {n} rows {sum} in {:.0} ms",
                s.elapsed().as_secs_f64() * 1e3
            );
        }
    }
    Ok(())
}
