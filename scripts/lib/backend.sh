# Sourced by the scripts that run the release server on either backend (soak.sh,
# bench-restart.sh, attack/run.sh), which start a cluster only when a run asks for
# Postgres (unlike throwaway-postgres.sh, which starts one on sourcing):
#   backend_database BACKEND DIR NAME  sets $db to a fresh database: SQLite's DIR/NAME.db,
#                                      or a throwaway cluster in DIR/pg on a random port;
#   stop_backend DIR [fast|immediate]  stops and deletes the cluster in DIR/pg, if any;
#   release_run NAME                   what a run of the release server needs (below).
# A cluster keeps Postgres's default of 100 connections, above the server's pool.
pg_bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1 || true)
# initdb refuses root: the cluster belongs to the postgres user then.
as_postgres() { if [ "$(id -u)" -eq 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi; }

backend_database() {
  local backend=$1 dir=$2 name=$3 pg_port
  case $backend in
    sqlite) db="sqlite://$dir/$name.db" ;;
    postgres)
      [ -n "$pg_bin" ] || { echo "no PostgreSQL server binaries (apt-get install postgresql-15)" >&2; exit 1; }
      mkdir -p "$dir/pg"
      if [ "$(id -u)" -eq 0 ]; then chown postgres:postgres "$dir/pg"; fi
      pg_port=$((40000 + RANDOM % 20000))
      as_postgres "$pg_bin/initdb" -D "$dir/pg/data" -A trust -U postgres -E UTF8 >/dev/null
      as_postgres "$pg_bin/pg_ctl" -D "$dir/pg/data" -l "$dir/pg/log" -w \
        -o "-k $dir/pg -p $pg_port -c listen_addresses=127.0.0.1" start >/dev/null
      db="postgres://postgres@127.0.0.1:$pg_port/postgres" ;;
    *) echo "unknown backend $backend (sqlite or postgres)" >&2; exit 1 ;;
  esac
}

stop_backend() {
  if [ -d "$1/pg/data" ]; then
    as_postgres "$pg_bin/pg_ctl" -D "$1/pg/data" -m "${2:-fast}" stop >/dev/null 2>&1 || true
    rm -rf "$1/pg"
  fi
}

# Builds the release binary ($BIN), makes out/NAME ($out) and a temp dir ($tmp), raises
# the open-file limit (the server and the client each hold a connection per
# participant) and points $cache at the demo's stimuli, rendered once and shared by every
# run, so that runs measure trials rather than first renders. On exit the server
# ($server, once set) gets $STOP_SIGNAL (TERM unless set), and any cluster goes.
release_run() {
  cargo build --release --locked -p diaphane
  BIN=$PWD/target/release/diaphane
  out=$PWD/out/$1
  mkdir -p "$out"
  ulimit -n "$(ulimit -Hn)"
  cache=$PWD/target/soak-stimuli
  tmp=$(mktemp -d)
  chmod 755 "$tmp"
  server=""
  trap release_run_cleanup EXIT
}

release_run_cleanup() {
  # A killed server's wait returns its signal: no reason to leave the cluster running.
  if [ -n "${server:-}" ]; then kill -"${STOP_SIGNAL:-TERM}" "$server" 2>/dev/null && { wait "$server" 2>/dev/null || true; }; fi
  stop_backend "$tmp" immediate
  rm -rf "$tmp"
}
