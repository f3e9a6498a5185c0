#!/usr/bin/env bash
# The results page's gather query in the sqlite3 shell, without sqlx: the store's
# statement (Store::analysis_dataset), the same with the plan forced to scan `trials` in
# id order (CROSS JOIN), and a variant that packs each run of 64 consecutive trials into
# one text value with printf('%!.17g'). Every row is written out (to /dev/null), as a
# reader would get it. DB is a database that
# `diaphane bench results` filled (its study is study 1). A benchmark aid
# (docs/benchmarks.md, "The results page over a database of a million trials").
#
#   scripts/bench-results-sqlite-shell.sh DB
set -euo pipefail
DB=${1:?usage: scripts/bench-results-sqlite-shell.sh DB}
command -v sqlite3 >/dev/null || { echo "sqlite3 is missing (Debian: apt-get install sqlite3)" >&2; exit 1; }
columns="p.id, p.method_index, t.model, t.part, t.time_ms, t.angle_error_deg, t.tilt_error_deg, \
t.slant_error_deg, t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, t.text_error, t.timing_invalid"
where="p.study_id = 1 AND t.practice = 0 AND t.attention_check = 0 AND p.state <> 'excluded'"
num() { echo "iif($1 IS NULL, '', printf('%!.17g', $1))"; }
packed="p.id || ',' || p.method_index || ',' || t.model || ',' || t.part"
for c in t.time_ms t.angle_error_deg t.tilt_error_deg t.slant_error_deg; do packed="$packed || ',' || $(num $c)"; done
packed="$packed || ',' || ifnull(t.depth_error, '') || ',' || ifnull(t.text_error, '') || ',' || ifnull(t.timing_invalid, '')"
run() {
  local name=$1 sql=$2 start end
  start=$(date +%s.%N)
  sqlite3 "$DB" "$sql" > /dev/null
  end=$(date +%s.%N)
  printf '%-28s %6.2f s\n' "$name" "$(echo "$end - $start" | bc)"
}
echo "sqlite3 $(sqlite3 --version | cut -d' ' -f1), $DB: $(sqlite3 "$DB" "SELECT count(*) FROM trials") trials"
for i in 1 2 3; do
  run "the store's plan" "SELECT $columns FROM trials t JOIN participants p ON p.id = t.participant_id WHERE $where ORDER BY t.id"
  run "trials scanned in id order" "SELECT $columns FROM trials t CROSS JOIN participants p ON p.id = t.participant_id WHERE $where ORDER BY t.id"
  run "packed, 64 trials a row" "SELECT group_concat($packed, ';') FROM trials t CROSS JOIN participants p ON p.id = t.participant_id WHERE $where GROUP BY t.id / 64 ORDER BY t.id / 64"
done
