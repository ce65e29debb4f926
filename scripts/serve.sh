#!/usr/bin/env bash
# Set up (venv + install), migrate the database and start gaitid at http://127.0.0.1:8000
# on its embedded default: SQLite under ./var/, in-process worker.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p var
.venv/bin/gaitid db upgrade
exec .venv/bin/gaitid serve "$@"
