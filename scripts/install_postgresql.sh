#!/usr/bin/env bash
# The PostgreSQL server that test/integration/test_tune_resume.py starts (a study shared on a
# real RDB server): installed by `make test` only where its binaries are absent, quietly, as
# root with apt-get (Debian's package); elsewhere that test is skipped with the reason printed.
set -euo pipefail
if ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || command -v initdb >/dev/null; then
    exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Debian's postgresql for the shared-tuning test (once)"
    export DEBIAN_FRONTEND=noninteractive
    # No "main" cluster (nor a server started for it): the test makes its own.
    mkdir -p /etc/postgresql-common
    [ -e /etc/postgresql-common/createcluster.conf ] || echo "create_main_cluster = false" \
        > /etc/postgresql-common/createcluster.conf
    apt-get update -qq >/dev/null
    apt-get install -y -qq --no-install-recommends -o Dpkg::Options::=--force-confold postgresql >/dev/null
else
    echo "no PostgreSQL server and no root apt-get: the shared-tuning test will be skipped" >&2
fi
