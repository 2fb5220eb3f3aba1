#!/usr/bin/env bash
# Creates (or refreshes) a virtual environment holding cohort's Python package and its
# pinned dependencies (requirements.txt), as a user would install it, and the pinned
# packages only the tests use (requirements-test.txt: pyarrow, which reads
# trajectory.parquet as pandas does):
#
#   python/setup-venv.sh [VENV]        # default: target/python-venv
#
# The package is installed from this checkout, without build isolation (the venv's own
# setuptools builds it; nothing but the pinned packages is fetched).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=$(realpath -m "${1:-$here/../target/python-venv}")
python=${PYTHON:-python3}
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
pip() { "$venv/bin/python" -m pip --disable-pip-version-check --quiet "$@"; }
pip install -r "$here/requirements.txt" -r "$here/requirements-test.txt"
# Built in a scratch copy, so the checkout gets no build/ or egg-info.
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cp -r "$here/pyproject.toml" "$here/README.md" "$here/cohort" "$scratch/"
pip install --no-deps --no-build-isolation --force-reinstall "$scratch"
(cd / && "$venv/bin/python" -c 'import cohort, iceoryx2, numpy; print(f"cohort (schema {cohort.wire.SCHEMA_VERSION}) installed at {cohort.__file__}")')
