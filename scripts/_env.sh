# shellcheck shell=bash disable=SC2034  # the variables are used by the scripts that source this
# SPDX-License-Identifier: GPL-3.0-or-later
# Sourced by the scripts in this folder: paths and the virtual-environment helpers.
# Every path is derived from this file's location, never from the caller's cwd.

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SHARED="$ROOT/../shared"          # CI clones the repo as a sibling of shared/
MODELS="$SHARED/models"
VENV="$ROOT/.venv"
DIST="$ROOT/dist"
WHEELS="$ROOT/addon/wheels"
PYTHON_BASE="${PYTHON:-python3}"  # the interpreter venvs are made from (CPython 3.11, like Blender)

log() { printf '\033[1m[%s]\033[0m %s\n' "${TQ_SCRIPT:-tq}" "$*" >&2; }
die() { log "error: $*"; exit 1; }

# hash_of FILE_OR_STRING... — a short sha256 of the arguments (files by content).
hash_of() {
    local arg
    for arg in "$@"; do
        if [[ -f "$arg" ]]; then cat "$arg"; else printf '%s\n' "$arg"; fi
    done | sha256sum | cut -c1-16
}

# ensure_venv DIR KEY PIP_ARGS... — create DIR with `python -m venv` if missing and
# `pip install PIP_ARGS`, unless DIR/.tq-stamp already holds KEY (then nothing is done).
ensure_venv() {
    local dir="$1" key="$2"
    shift 2
    if [[ -f "$dir/.tq-stamp" && "$(cat "$dir/.tq-stamp")" == "$key" && -x "$dir/bin/python" ]]; then
        return 0
    fi
    if [[ ! -x "$dir/bin/python" ]]; then
        "$PYTHON_BASE" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' ||
            die "$PYTHON_BASE is $("$PYTHON_BASE" --version 2>&1); bpy needs CPython 3.11 (set PYTHON=/path/to/python3.11)"
        log "creating $dir"
        "$PYTHON_BASE" -m venv "$dir" || return 1
        "$dir/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip >&2 || return 1
    fi
    log "installing into $dir: $*"
    # Explicit returns: callers may run this inside `if`, where `set -e` does not apply.
    rm -f "$dir/.tq-stamp"
    "$dir/bin/python" -m pip install --quiet --disable-pip-version-check "$@" >&2 || return 1
    printf '%s' "$key" >"$dir/.tq-stamp"
}

# ensure_dev_venv — .venv with scripts/requirements-dev.txt.
ensure_dev_venv() {
    local req="$ROOT/scripts/requirements-dev.txt"
    ensure_venv "$VENV" "$(hash_of "$req")" -r "$req"
}

# blender_ext PYTHON ARGS... — run the extension builder shipped inside that Python's bpy wheel.
blender_ext() {
    local py="$1"
    shift
    local cli
    cli="$("$py" - <<'PY'
import glob, os, sysconfig
hits = sorted(glob.glob(os.path.join(sysconfig.get_paths()["platlib"], "bpy", "*", "scripts",
                                     "addons_core", "bl_pkg", "cli", "blender_ext.py")))
print(hits[-1] if hits else "")
PY
)"
    [[ -n "$cli" ]] || die "no blender_ext.py in $py's bpy wheel"
    "$py" "$cli" "$@"
}

# extension_zip — the one extension zip in dist/ (fails when there is none or several).
extension_zip() {
    local zips=("$DIST"/tq_laplacian-*.zip)
    [[ -f "${zips[0]}" ]] || die "no extension zip in $DIST (run scripts/build)"
    [[ ${#zips[@]} -eq 1 ]] || die "several extension zips in $DIST: ${zips[*]}"
    printf '%s\n' "${zips[0]}"
}
