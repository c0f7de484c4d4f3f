#!/usr/bin/env bash
# Start a throwaway PostgreSQL server on 127.0.0.1 for the job-queue tests and print the
# storage URL. Installs the Debian packages when the server binaries are missing.
set -euo pipefail
# A free port unless one is given: a server left by an earlier run must not block this one.
PGPORT=${PGPORT:-$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
PGBIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1 || true)
if [ -z "$PGBIN" ] || [ ! -x "$PGBIN/initdb" ]; then
  apt-get update -qq >/dev/null && apt-get install -y -qq postgresql >/dev/null
  PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
fi
DATA=$(mktemp -d /tmp/quadmimic_pg.XXXXXX)
chown postgres "$DATA"
runuser -u postgres -- "$PGBIN/initdb" -D "$DATA" -A trust -U postgres >/dev/null
runuser -u postgres -- "$PGBIN/pg_ctl" -D "$DATA" -l "$DATA/log" -w \
  -o "-c listen_addresses=127.0.0.1 -p $PGPORT -k $DATA" start >/dev/null
echo "postgresql+psycopg://postgres@127.0.0.1:$PGPORT/postgres"
