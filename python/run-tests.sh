#!/usr/bin/env bash
# The Python module's tests: builds the module into a virtual environment
# under target/ (made on the first run) and runs pytest. The CLI binary the
# tests compare against is the one `cargo test --workspace --release` built.
# PYTHON picks the interpreter (default python3, >= 3.10).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$root/target/py-venv"
req="$root/python/requirements-test.txt"
if [ ! -x "$venv/bin/python" ] || ! cmp -s "$req" "$venv/requirements-test.txt"; then
    "${PYTHON:-python3}" -m venv "$venv"
    "$venv/bin/pip" install -q --disable-pip-version-check -r "$req"
    cp "$req" "$venv/requirements-test.txt"
fi
export PATH="$venv/bin:$PATH"
cargo build --release -p imitate-cli
pip install -q --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps "$root/python"
# From the repo root, so that `import imitate` is the installed module.
cd "$root"
pytest -q python/tests "$@"
