# Sourced by the benchmark scripts: a throwaway PostgreSQL cluster (the newest installed
# version) with its default durability (fsync on, synchronous_commit on; unlike the
# tests' cluster, which runs with fsync off), on a random port under a temp dir, stopped
# and deleted on exit. Sets $tmp (the temp dir, which the caller may use), $pg_bin and
# $port, and the function as_pg (runs a command as the cluster's owner). It installs an
# EXIT trap (stop_postgres): a caller that sets its own must call stop_postgres in it.
pg_bin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1 || true)
if [ -z "$pg_bin" ]; then
  echo "no PostgreSQL under /usr/lib/postgresql (Debian: apt-get install postgresql)" >&2
  exit 1
fi
tmp=$(mktemp -d)
as_pg_prefix=()
stop_postgres() {
  if [ -f "$tmp/pg/postmaster.pid" ]; then
    as_pg "$pg_bin/pg_ctl" -D "$tmp/pg" -m fast -w stop >/dev/null 2>&1 || true
  fi
  rm -rf "$tmp"
}
as_pg() { "${as_pg_prefix[@]}" "$@"; }
trap stop_postgres EXIT
# initdb refuses root: the cluster belongs to the postgres user then.
if [ "$(id -u)" -eq 0 ]; then chown postgres:postgres "$tmp"; as_pg_prefix=(runuser -u postgres --); fi
port=$((20000 + RANDOM % 20000))
as_pg "$pg_bin/initdb" -D "$tmp/pg" -A trust -U postgres -E UTF8 >/dev/null
as_pg "$pg_bin/pg_ctl" -D "$tmp/pg" -o "-k $tmp -p $port -c listen_addresses=127.0.0.1 -c max_connections=200" \
  -l "$tmp/pg.log" -w -t 60 start >/dev/null
