# Sourced by scripts/*: create or reuse .venv and install mjquad into it (editable).
# The install is skipped when pyproject.toml has not changed since the last one.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "mjquad: creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.mjquad-installed"
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ] || ! "$VENV/bin/python" -c "import mjquad" 2>/dev/null; then
  echo "mjquad: installing the package and its dependencies into .venv (log: .venv/install.log)" >&2
  if ! { "$VENV/bin/python" -m pip install -q --upgrade pip && "$VENV/bin/python" -m pip install -q -e "$ROOT[test]"; } \
      >"$VENV/install.log" 2>&1; then
    tail -n 30 "$VENV/install.log" >&2
    echo "mjquad: installation failed; the full log is $VENV/install.log" >&2
    exit 1
  fi
  touch "$STAMP"
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
