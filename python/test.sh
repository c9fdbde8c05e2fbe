#!/usr/bin/env bash
# The Python package's tests (the README's test command runs this after `cargo test`):
# a venv in target/pyenv with maturin, numpy, pytest, pandas, nibabel and tqdm from
# PyPI, the abi3 wheel built into target/wheels (same target folder as the crate),
# installed, then pytest. Expects target/release/needleplan (built by `cargo test
# --release`), which the tests compare against.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/pyenv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check \
  'maturin>=1.16,<1.17' numpy pytest pandas nibabel tqdm
rm -f target/wheels/needleplan-*.whl
"$venv/bin/maturin" build --release --quiet -m python/Cargo.toml -o target/wheels
"$venv/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps target/wheels/needleplan-*.whl
export NEEDLEPLAN_WHEEL
NEEDLEPLAN_WHEEL=$(ls "$PWD"/target/wheels/needleplan-*.whl)
# Run from python/tests, so that `import needleplan` finds the installed wheel, not the
# source folder python/needleplan (which lacks the compiled extension).
cd python/tests
exec "../../$venv/bin/python" -m pytest -q "$@"
