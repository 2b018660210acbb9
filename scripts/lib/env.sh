# Sourced by every entry point in scripts/: the project's environment, set up on first use.
# After it: ROOT (the repository), VENV (its virtual environment), the colcon workspace's
# environment (so every process, a Dask scheduler included, imports the project's packages),
# the venv first on PATH, and one BLAS thread per process unless the caller chose otherwise
# (hybrid_ws/src/compensators/compensators/_blas.py says why; Dask imports numpy before the
# project's code can choose it).
ROOT="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")/../.." && pwd)"
"$ROOT/scripts/setup" >&2
VENV="${HYBRID_VENV:-$ROOT/.venv}"
set +u
# shellcheck disable=SC1091
. "$ROOT/hybrid_ws/install/setup.sh"
set -u
export PATH="$VENV/bin:$PATH"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
