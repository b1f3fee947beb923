# shellcheck shell=bash disable=SC2034  # the tables are read by the scripts that source this
# SPDX-License-Identifier: GPL-3.0-or-later
# Sourced by scripts/build and scripts/test (after _env.sh): the platforms Blender ships on, and how
# each one's tqlbo wheel is built on this Linux machine. See docs/platforms.md.
#
# Linux x86-64 is built with the machine's own (rustup) toolchain. Every other platform needs the
# Rust standard library for its target, which rustup cannot download here; Debian's `rustc-web`,
# `cargo-web` and `rust-web-src` (Rust 1.96 with std's source) build it from source instead
# (`-Zbuild-std`, allowed on a stable compiler by RUSTC_BOOTSTRAP=1). Linkers: Debian's mingw-w64 for
# Windows x64, zig (PyPI `ziglang`, which maturin --zig and cargo-zigbuild drive) for Windows ARM64
# and macOS. Wine (Debian `wine64`) runs the Windows x64 builds for `scripts/test`. Everything comes
# from Debian's archive, PyPI or crates.io, installed by ensure_cross_toolchain: nothing by hand.

# Blender's platform names (the manifest's `platforms`) → Rust target, in build order.
declare -A TQ_TARGET=(
    [linux-x64]=x86_64-unknown-linux-gnu
    [windows-x64]=x86_64-pc-windows-gnu
    [windows-arm64]=aarch64-pc-windows-gnullvm
    [macos-arm64]=aarch64-apple-darwin
    [macos-x64]=x86_64-apple-darwin
)
# The wheel's platform tag for each (what maturin writes; scripts/build checks it).
declare -A TQ_WHEEL_TAG=(
    [linux-x64]=manylinux_2_28_x86_64
    [windows-x64]=win_amd64
    [windows-arm64]=win_arm64
    [macos-arm64]=macosx_11_0_arm64
    [macos-x64]=macosx_11_0_x86_64
)
TQ_ALL_PLATFORMS=(linux-x64 windows-x64 windows-arm64 macos-arm64 macos-x64)

# The oldest macOS the wheels ask for: Blender 4.2's own floor on Apple Silicon and Intel (11.0).
MACOS_MIN=11.0
CROSS_TARGET_DIR="$ROOT/target/cross"   # apart from target/: another compiler (Debian's 1.96)
CROSS_BIN="$CROSS_TARGET_DIR/bin"        # cargo/rustc/rustdoc → Debian's, first on PATH
DEBIAN_CROSS_PACKAGES=(rustc-web cargo-web rust-web-src gcc-mingw-w64-x86-64 wine64)

# ensure_cross_toolchain — the Debian packages above (apt-get, as root); the Python tools (maturin,
# ziglang, lief) are in .venv already (scripts/requirements-dev.txt). Does nothing when all are there.
# Returns 1 (after saying why) when something cannot be installed.
ensure_cross_toolchain() {
    local missing=() pkg
    for pkg in "${DEBIAN_CROSS_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
    done
    if [[ ${#missing[@]} -gt 0 ]]; then
        [[ $(id -u) -eq 0 ]] || { log "error: the cross toolchain needs Debian packages (${missing[*]}): run as root, or apt-get install them"; return 1; }
        log "installing Debian packages: ${missing[*]}"
        DEBIAN_FRONTEND=noninteractive apt-get update -qq >&2 || { log "error: apt-get update failed"; return 1; }
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2 ||
            { log "error: apt-get install ${missing[*]} failed"; return 1; }
    fi
    [[ -d /usr/lib/rustlib/src/rust/library ]] || { log "error: rust-web-src did not install the standard library's source"; return 1; }
    mkdir -p "$CROSS_BIN"
    local tool
    for tool in cargo rustc rustdoc; do ln -sf "/usr/bin/$tool" "$CROSS_BIN/$tool"; done
}

# cross_env CMD... — run CMD with Debian's Rust first on PATH, the venv's Python (maturin finds
# zig as `python -m ziglang`) next, -Zbuild-std allowed, and each target's linker settings.
cross_env() {
    env PATH="$CROSS_BIN:$VENV/bin:$PATH" RUSTC_BOOTSTRAP=1 CARGO_TARGET_DIR="$CROSS_TARGET_DIR" \
        CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER=x86_64-w64-mingw32-gcc \
        CARGO_TARGET_X86_64_PC_WINDOWS_GNU_RUNNER="$(wine_runner)" \
        WINEPREFIX="$CROSS_TARGET_DIR/wine" WINEDEBUG=-all \
        MACOSX_DEPLOYMENT_TARGET="$MACOS_MIN" \
        "$@"
}

# build_wheel PLATFORM OUT_DIR — the tqlbo wheel for a Blender platform into OUT_DIR.
build_wheel() {
    local platform="$1" out="$2" target="${TQ_TARGET[$1]}"
    local manifest="$ROOT/rust/tqlbo-py/Cargo.toml"
    case "$platform" in
        linux-x64)
            # glibc >= 2.28, the floor of Blender's own Linux builds (bpy's wheels are manylinux_2_28
            # too). `--zig` links against zig's glibc 2.28 stubs, so the build machine's newer glibc
            # cannot raise the tag; scripts/build proves it with `auditwheel show`. maturin finds zig
            # as `python -m ziglang` with the first python on PATH: the venv's.
            PATH="$VENV/bin:$PATH" "$VENV/bin/maturin" build --release --quiet --zig \
                --compatibility manylinux_2_28 -m "$manifest" -o "$out" >&2 ;;
        windows-x64)
            # mingw-w64 links; pyo3 (>= 0.29) links python3.dll by raw-dylib, so no import library.
            cross_env PYO3_CROSS_PYTHON_VERSION=3.11 "$VENV/bin/maturin" build --release --quiet \
                --target "$target" -Zbuild-std=std,panic_unwind -m "$manifest" -o "$out" >&2 ;;
        windows-arm64)
            # zig links (LLVM's mingw flavour, gnullvm). maturin cannot: for this target the .def
            # file it writes names `PyInit_tqlbo._native` (the module's dotted path) and lld-link
            # fails on it. So cargo-zigbuild links the DLL with scripts/platforms/native.def (the
            # one export, PyInit__native), and the wheel is the windows-x64 wheel (built first:
            # the same Python files and notices) with this DLL and the win_arm64 tag, re-packed
            # by PyPA's `wheel` (which writes RECORD). The x64 wheel's SBOM lists x86-only crates,
            # so it is left out.
            local x64=("$WHEELS"/tqlbo-*-win_amd64.whl) dll work
            [[ -f "${x64[0]}" ]] || { log "error: windows-arm64 is packed from the windows-x64 wheel: build it first"; return 1; }
            (cd "$ROOT/rust/tqlbo-py" && cross_env PYO3_CROSS_PYTHON_VERSION=3.11 "$VENV/bin/cargo-zigbuild" rustc \
                --release --quiet --lib --target "$target" -Zbuild-std=std,panic_unwind \
                -- -C link-arg="$ROOT/scripts/platforms/native.def") >&2 || return 1
            dll="$CROSS_TARGET_DIR/$target/release/_native.dll"
            work="$(mktemp -d "${TMPDIR:-/tmp}/tq-win-arm64-XXXXXX")"
            "$VENV/bin/python" -m wheel unpack "${x64[0]}" -d "$work" >&2 || return 1
            local unpacked=("$work"/tqlbo-*)
            cp "$dll" "${unpacked[0]}/tqlbo/_native.pyd"
            sed -i 's/^Tag: cp311-abi3-win_amd64$/Tag: cp311-abi3-win_arm64/' "${unpacked[0]}"/tqlbo-*.dist-info/WHEEL
            rm -rf "${unpacked[0]}"/tqlbo-*.dist-info/sboms
            mkdir -p "$out"
            "$VENV/bin/python" -m wheel pack "${unpacked[0]}" -d "$out" >&2 || return 1
            rm -rf "$work" ;;
        macos-*)
            # zig links (and ad-hoc signs arm64 output, which Apple Silicon requires). Strip is off:
            # it needs `rust-objcopy`, which Debian's Rust does not ship. zig's Mach-O linker
            # ignores the `-exported_symbols_list` by which rustc limits a cdylib's exports (4131
            # global symbols were exported), so every symbol is compiled hidden instead
            # (`-Zdefault-visibility=hidden`, like clang's -fvisibility=hidden; items of the C
            # export level — `PyInit__native` — keep default visibility).
            cross_env PYO3_CROSS_PYTHON_VERSION=3.11 CARGO_PROFILE_RELEASE_STRIP=false \
                RUSTFLAGS="-Zdefault-visibility=hidden" \
                "$VENV/bin/maturin" build --release --quiet --zig --target "$target" \
                -Zbuild-std=std,panic_unwind -m "$manifest" -o "$out" >&2 ;;
        *) die "unknown platform $platform (known: ${TQ_ALL_PLATFORMS[*]})" ;;
    esac
}

# wine_runner — the Wine loader that runs x86-64 Windows programs (Debian's wine64).
wine_runner() { printf '%s\n' /usr/lib/wine/wine64; }

# ensure_wine_prefix — a Wine prefix under target/cross with the bcryptprimitives shim (Wine 8
# lacks ProcessPrng, which Rust's std calls since 1.78). Tests only: never shipped.
ensure_wine_prefix() {
    local prefix="$CROSS_TARGET_DIR/wine" dll="$CROSS_TARGET_DIR/bcryptprimitives.dll"
    local src="$ROOT/scripts/platforms/bcryptprimitives.c"
    if [[ ! -f "$dll" || "$src" -nt "$dll" ]]; then
        x86_64-w64-mingw32-gcc -shared -O2 -o "$dll" "$src" -ladvapi32 ||
            { log "error: could not build the bcryptprimitives shim"; return 1; }
    fi
    if [[ ! -d "$prefix/drive_c/windows/system32" ]]; then
        log "creating the Wine prefix $prefix"
        WINEPREFIX="$prefix" WINEDEBUG=-all "$(wine_runner)" wineboot --init >/dev/null 2>&1 || true
        WINEPREFIX="$prefix" wineserver -w 2>/dev/null || true
    fi
    [[ -d "$prefix/drive_c/windows/system32" ]] || { log "error: wineboot did not create $prefix"; return 1; }
    cp "$dll" "$prefix/drive_c/windows/system32/bcryptprimitives.dll"
}
