#!/usr/bin/env bash
# Two `diaphane` binaries' exports of the same studies, compared byte for byte, and the
# time of `export trials` of each: what docs/benchmarks.md ("One column table for the
# exports") measured when the exports moved onto the column table. A benchmark aid, not
# a test.
#
# One study of 4,000 trials (`bench results` fills it through the trial path), on SQLite
# and on a throwaway Postgres cluster, given by SQL what a filled study lacks: pilots,
# panel ids, user agents, screens, exclusions (one reason formula-like, quoted and with
# a comma), withdrawals, restores, attention checks, practice trials, invalid times,
# stimulus sizes and device records. Each binary then writes trials and participants
# (plain, --include-pilots, --deidentify, both), the codebook, and `study copy-of` for
# three participants (SQLite); every pair of files is compared with cmp. Last, a SQLite
# study of TIME_TRIALS trials, exported by each binary in turn, REPEAT times.
#
#   [TIME_TRIALS=100000] [REPEAT=3] scripts/bench-export-columns.sh OLD_BIN NEW_BIN
set -euo pipefail
OLD=$(realpath "${1:?usage: scripts/bench-export-columns.sh OLD_BIN NEW_BIN}")
NEW=$(realpath "${2:?usage: scripts/bench-export-columns.sh OLD_BIN NEW_BIN}")
TIME_TRIALS=${TIME_TRIALS:-100000}
REPEAT=${REPEAT:-3}
cd "$(dirname "$0")/.."
command -v sqlite3 >/dev/null || { echo "sqlite3 is missing (Debian: apt-get install sqlite3)" >&2; exit 1; }
. scripts/lib/throwaway-postgres.sh
export RUST_LOG=error
mkdir -p "$tmp/sqlite" && chmod 777 "$tmp/sqlite"

# What a study filled through the trial path lacks; the same SQL on both backends.
variety="
update participants set external_id = 'PID' || id, consent_version = 'abc',
  user_agent = 'Mozilla/5.0 (X11; Linux x86_64) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/120.0.0.0 Safari/537.36',
  screen_width = 1280, screen_height = 800, viewport_width = 1200, viewport_height = 700,
  device_pixel_ratio = 1.25, pointer = 'mouse', finished_at = '2026-12-25T03:00:00Z' where id % 3 = 0;
update participants set pilot = 1 where id % 10 = 1;
update participants set state = 'excluded', exclusion_reason = '=cmd|x said so, \"quoted\"' where id % 7 = 2;
update participants set state = 'excluded', exclusion_reason = 'exclusion rule: too fast' where id % 7 = 3;
update participants set state = 'excluded', withdrawn_at = '2026-12-25T02:30:00Z',
  exclusion_reason = 'withdrew from the page' where id % 11 = 4;
update participants set kept_despite_rules = 1 where id % 13 = 5;
update trials set attention_check = 1 where id % 17 = 0;
update trials set practice = 1 where id % 19 = 0;
update trials set timing_invalid = 1, timing_invalid_reason = 'hidden,resize', hidden_ms = 1234.5,
  focus_losses = 2 where id % 23 = 0;
update trials set stimulus_css_px = 512, stimulus_device_px = 640.5, gauge_initial_slant_deg = 12.25,
  gauge_initial_tilt_deg = -33 where id % 5 = 0;
insert into device_records (participant_id, trial_key, recorded_at, screen_width, screen_height,
  viewport_width, viewport_height, device_pixel_ratio, pointer, user_agent)
  select id, 'shape:x', '2026-12-25T02:20:00Z', 390, 844, 390, 700, 3.0, 'touch', '=HYPERLINK(\"x\"), a'
  from participants where id % 4 = 0;
"

# export_all BIN DB DIR: every export variant of the study `demo`.
export_all() {
  local bin=$1 db=$2 dir=$3
  mkdir -p "$dir"
  for table in trials participants; do
    for flags in "" "--include-pilots" "--deidentify" "--deidentify --include-pilots"; do
      # shellcheck disable=SC2086
      "$bin" export --database "$db" "$table" --study demo $flags \
        --out "$dir/$table$(echo "$flags" | tr -d ' -').csv" >/dev/null 2>&1
    done
  done
  "$bin" export --database "$db" codebook --out "$dir/codebook.csv" >/dev/null 2>&1
}

# compare WHAT DIR_A DIR_B: cmp of every file, and the count.
compare() {
  local what=$1 a=$2 b=$3 same=0 all=0
  for f in "$a"/*; do
    all=$((all + 1))
    if cmp -s "$f" "$b/$(basename "$f")"; then same=$((same + 1)); else echo "  differs: $(basename "$f")"; fi
  done
  echo "$what: $same of $all files identical"
}

sqlite_db=sqlite://$tmp/sqlite/r.db
"$NEW" bench results --database "$sqlite_db" --trials 4000 --repeat 1 >/dev/null 2>&1
sqlite3 "$tmp/sqlite/r.db" "$variety"
pg_db=postgres://postgres@127.0.0.1:$port/postgres
"$NEW" bench results --database "$pg_db" --trials 4000 --repeat 1 >/dev/null 2>&1
as_pg "$pg_bin/psql" -h 127.0.0.1 -p "$port" -U postgres -q -c "$variety"

for side in old new; do
  bin=$OLD; [ $side = new ] && bin=$NEW
  export_all "$bin" "$sqlite_db" "$tmp/$side/sqlite"
  export_all "$bin" "$pg_db" "$tmp/$side/postgres"
  for id in 4 8 12; do
    "$bin" study --database "$sqlite_db" copy-of demo --participant $id --out "$tmp/$side/copy-$id" >/dev/null
  done
done
compare "SQLite exports" "$tmp/old/sqlite" "$tmp/new/sqlite"
compare "Postgres exports (the codebook included)" "$tmp/old/postgres" "$tmp/new/postgres"
for id in 4 8 12; do
  compare "SQLite copy-of participant $id" "$tmp/old/copy-$id" "$tmp/new/copy-$id"
done

time_db=sqlite://$tmp/sqlite/time.db
"$NEW" bench results --database "$time_db" --trials "$TIME_TRIALS" --repeat 1 >/dev/null 2>&1
echo "export trials of $TIME_TRIALS trials (SQLite), seconds:"
for _ in $(seq "$REPEAT"); do
  for side in old new; do
    bin=$OLD; [ $side = new ] && bin=$NEW
    start=$(date +%s.%N)
    "$bin" export --database "$time_db" trials --study demo --out "$tmp/$side-time.csv" >/dev/null 2>&1
    echo "  $side $(awk "BEGIN { printf \"%.2f\", $(date +%s.%N) - $start }")"
  done
done
cmp -s "$tmp/old-time.csv" "$tmp/new-time.csv" && echo "  (the two files identical)" || echo "  (the two files differ)"
echo "Machine: $(nproc) logical CPUs."
