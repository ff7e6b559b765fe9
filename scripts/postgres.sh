#!/usr/bin/env bash
# A PostgreSQL cluster for the Prefect server of a team (gen2real server start --database-url ...).
#
#   scripts/postgres.sh start    # initdb on first use, start; prints the database URL
#   scripts/postgres.sh url      # the URL only
#   scripts/postgres.sh status
#   scripts/postgres.sh stop
#
# Debian's postgresql package (apt-get install postgresql; scripts/setup.sh does not install it:
# only a team server needs it). The cluster lives in $GEN2REAL_PG_DIR (default
# $GEN2REAL_HOME/postgres, GEN2REAL_HOME defaulting to ~/.gen2real), listens on 127.0.0.1 only, on
# $GEN2REAL_PG_PORT (default 5433, beside a system cluster's 5432), with trust authentication for
# local connections (a single-machine setup; a shared server needs passwords and pg_hba rules of its
# own). PostgreSQL refuses to run as root: as root the cluster belongs to the `postgres` user.
set -euo pipefail

home="${GEN2REAL_HOME:-$HOME/.gen2real}"
dir="${GEN2REAL_PG_DIR:-$home/postgres}"
port="${GEN2REAL_PG_PORT:-5433}"
db="${GEN2REAL_PG_DB:-prefect}"
user=gen2real

bin=""
for candidate in /usr/lib/postgresql/*/bin; do
  [ -x "$candidate/initdb" ] && bin="$candidate"
done
if [ -z "$bin" ]; then
  echo "error: no PostgreSQL server binaries under /usr/lib/postgresql/*/bin: apt-get install postgresql" >&2
  exit 2
fi

as_owner() {
  if [ "$(id -u)" = 0 ]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

url() { echo "postgresql+asyncpg://$user@127.0.0.1:$port/$db"; }

running() { as_owner "$bin/pg_ctl" -D "$dir/data" status > /dev/null 2>&1; }

case "${1:-}" in
  start)
    mkdir -p "$dir"
    if [ "$(id -u)" = 0 ]; then
      chown postgres: "$dir"
    fi
    if [ ! -f "$dir/data/PG_VERSION" ]; then
      as_owner "$bin/initdb" -D "$dir/data" -U "$user" --auth=trust --encoding=UTF8 > "$dir/initdb.log"
    fi
    if ! running; then
      as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
        -o "-c listen_addresses=127.0.0.1 -p $port -k $dir" start > /dev/null
    fi
    if ! as_owner "$bin/psql" -h 127.0.0.1 -p "$port" -U "$user" -d postgres -tAc \
        "SELECT 1 FROM pg_database WHERE datname='$db'" | grep -q 1; then
      as_owner "$bin/createdb" -h 127.0.0.1 -p "$port" -U "$user" "$db"
    fi
    url
    ;;
  stop)
    if running; then
      as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w stop > /dev/null
    fi
    echo "stopped"
    ;;
  status)
    if running; then echo "running: $(url) (data $dir/data)"; else echo "not running (data $dir/data)"; exit 1; fi
    ;;
  url)
    url
    ;;
  *)
    echo "usage: $0 start|stop|status|url" >&2
    exit 2
    ;;
esac
