//! Diaphane's test kit, for the tests of every crate (a dev-dependency only): a study
//! server in-process ([`TestApp`]) on SQLite or a throwaway Postgres cluster
//! ([`TempPostgres`], [`both_backends!`]), a throwaway S3-protocol server ([`TempS3`]), the repository's models and small packages
//! with right answers, `diaphane` child processes that die with their test ([`Process`]), and the input mutations of the fuzz tests ([`fuzz`]).

mod app;
mod live;
pub use diaphane_fuzz as fuzz;
mod packages;
mod postgres;
mod process;
mod s3;

pub use app::{Browser, Reply, TestApp, form_encode, hidden, link_ids, set_cookie, token_of, try_token_of};
pub use live::{LiveServer, spawn_app};
pub use packages::{
    any_url, csv_rows, depth_trial, ensure_models, repo, right_answer, small_package, some_answer, trial, trials_of,
};
pub use postgres::{TempPostgres, free_port};
pub use process::{Process, SERVING_ON_LOG};
pub use s3::TempS3;

/// Defines two tests that run the async function `$test(url: &str)` on SQLite (a file in
/// a temporary directory) and on a throwaway Postgres cluster: `both_backends!(test)`
/// names them `test::on_sqlite` and `test::on_postgres` (a module beside the function),
/// `both_backends!(on_sqlite, on_postgres, test)` names them as given. With `sync:`
/// first, the tests are plain `#[test]`s and `$test` a plain function (it runs its own
/// runtime).
#[macro_export]
macro_rules! both_backends {
    ($test:ident) => {
        mod $test {
            $crate::both_backends!(on_sqlite, on_postgres, super::$test);
        }
    };
    (sync: $test:ident) => {
        mod $test {
            $crate::both_backends!(sync: on_sqlite, on_postgres, super::$test);
        }
    };
    ($on_sqlite:ident, $on_postgres:ident, $test:path) => {
        #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
        async fn $on_sqlite() {
            let dir = tempfile::tempdir().unwrap();
            $test(&format!("sqlite://{}", dir.path().join("test.db").display())).await;
        }

        #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
        async fn $on_postgres() {
            let pg = $crate::TempPostgres::start();
            $test(&pg.url()).await;
        }
    };
    (sync: $on_sqlite:ident, $on_postgres:ident, $test:path) => {
        #[test]
        fn $on_sqlite() {
            let dir = tempfile::tempdir().unwrap();
            $test(&format!("sqlite://{}", dir.path().join("test.db").display()));
        }

        #[test]
        fn $on_postgres() {
            let pg = $crate::TempPostgres::start();
            $test(&pg.url());
        }
    };
}
