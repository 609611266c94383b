#!/usr/bin/env bash
# The whole test suite. GPU tests run on Mesa lavapipe (software Vulkan) when there is no
# GPU, so the driver is installed here when it is missing and we are root. With
# WINGSWEEP_REQUIRE_GPU (set by .ci/run) a missing adapter fails the GPU tests instead of
# leaving them ignored.
set -euo pipefail
cd "$(dirname "$0")/.."

# The commit-msg hook of CONTRIBUTING.md, in a git checkout (a tarball has none).
if hooks=$(git rev-parse --git-path hooks 2>/dev/null); then
    mkdir -p "$hooks" && cp scripts/commit-msg "$hooks/commit-msg"
fi

have_vulkan() {
    ldconfig -p 2>/dev/null | grep -q 'libvulkan\.so\.1' && ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1
}

if ! have_vulkan; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "installing the software Vulkan driver (mesa-vulkan-drivers, libvulkan1)" >&2
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
    else
        echo "warning: no Vulkan driver; GPU tests will be ignored (or fail under WINGSWEEP_REQUIRE_GPU)." \
             "Install mesa-vulkan-drivers and libvulkan1." >&2
    fi
fi

# The kill-at-every-syscall tests of the result folder inject SIGKILL with strace.
if ! command -v strace >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "installing strace (for the tests that kill a run at each rename)" >&2
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq strace >/dev/null
    else
        echo "warning: no strace; the kill-at-each-rename test will skip (or fail with CI=true)." >&2
    fi
fi

# The cluster tests (tests/slurm.rs) run a real one-node Slurm cluster: Debian's slurm-wlm
# and munge, started and stopped by the test itself (scripts/slurm-local.sh).
if ! command -v sbatch >/dev/null 2>&1 || ! command -v slurmctld >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "installing Slurm (slurm-wlm, munge) for the cluster tests" >&2
        bash scripts/slurm-local.sh install
    else
        echo "warning: no Slurm; the cluster test will skip (or fail with CI=true)." >&2
    fi
fi

# The store's client test opens a sweep's Zarr store with xarray: a venv with xarray,
# zarr and SALib from PyPI, made once under target/ (tests/studies.rs; under CI a missing one fails).
client_venv="${WINGSWEEP_CLIENT_VENV:-target/client-venv}"
if ! "$client_venv/bin/python" -c "import xarray, zarr, SALib" >/dev/null 2>&1; then
    if command -v python3 >/dev/null 2>&1; then
        echo "making the Python client venv ($client_venv: xarray, zarr, SALib)" >&2
        mkdir -p "$(dirname "$client_venv")"
        python3 -m venv "$client_venv" && "$client_venv/bin/pip" install -q "xarray>=2024.10" "zarr>=3" "salib>=1.4" ||
            echo "warning: the client venv could not be made; the xarray test will skip (or fail with CI=true)" >&2
    else
        echo "warning: no python3; the xarray test will skip (or fail with CI=true)" >&2
    fi
fi
export WINGSWEEP_CLIENT_PYTHON="${WINGSWEEP_CLIENT_PYTHON:-$PWD/$client_venv/bin/python}"

# The binary switches Mesa's device-select layer off itself (src/main.rs); the library's
# GPU tests run in the test harness, so it is switched off here for them (headless it
# prints a false "error: XDG_RUNTIME_DIR is invalid" line per adapter enumeration).
export NODEVICE_SELECT="${NODEVICE_SELECT:-1}"

# A full disk shows up as the linker dying of a bus error, far from the cause: say it first.
target_dir="${CARGO_TARGET_DIR:-target}"
probe_dir="$target_dir"; [ -d "$probe_dir" ] || probe_dir=.
free_mib=$(df -Pm "$probe_dir" 2>/dev/null | awk 'NR == 2 { print $4 }')
if [ -n "$free_mib" ]; then
    if [ ! -d "$target_dir" ] && [ "$free_mib" -lt 1536 ]; then
        echo "error: only ${free_mib} MiB free for $target_dir; a fresh build needs about 1.3 GiB" >&2
        exit 1
    elif [ "$free_mib" -lt 512 ]; then
        echo "warning: only ${free_mib} MiB free for $target_dir; the build may run out of disk" >&2
    fi
fi

# Which vector paths of the CPU engine this CPU runs, so that every log says what its tests
# covered: each path this CPU has is tested (src/engine/lanes/); the tests of a path it
# lacks say SKIPPED in the log. The names and flags are VectorPath's
# (src/engine/lanes/path.rs).
cpu_flags=" $(grep -m1 '^flags' /proc/cpuinfo 2>/dev/null | cut -d: -f2) "
has_flags() {
    local f
    for f in "$@"; do
        [[ "$cpu_flags" == *" $f "* ]] || return 1
    done
}
paths=() lacking=()
if [ "$(uname -m)" = x86_64 ]; then
    if has_flags avx512f avx512vl avx512bw avx512dq avx2 fma; then paths+=("AVX-512"); else lacking+=("AVX-512"); fi
    if has_flags avx2 fma; then paths+=("AVX2 + FMA"); else lacking+=("AVX2 + FMA"); fi
    if has_flags avx; then paths+=("AVX"); else lacking+=("AVX"); fi
fi
paths+=("baseline")
cpu_model=$(grep -m1 '^model name' /proc/cpuinfo 2>/dev/null | cut -d: -f2 | sed 's/^ *//')
joined() { local IFS=,; echo "$*" | sed 's/,/, /g'; }
echo "vector paths on this CPU (${cpu_model:-$(uname -m)}): $(joined "${paths[@]}"); all of them are tested" >&2
if [ ${#lacking[@]} -gt 0 ]; then
    echo "not on this CPU: $(joined "${lacking[@]}"); the tests of those paths skip, each saying SKIPPED" >&2
fi

# Formatting first: it takes a second, and a failure names the file.
# Under CI a missing gate is an error, never a skip.
missing_gate() {
    if [ "${CI:-}" = true ]; then
        echo "error: $1 is not installed, and CI runs it as a gate (rustup component add $1)" >&2
        exit 1
    fi
    echo "note: $1 is not installed; its gate is skipped" >&2
}

if cargo fmt --version >/dev/null 2>&1; then
    cargo fmt --check
else
    missing_gate rustfmt
fi

# The lint and documentation gates: no warning passes.
if cargo clippy --version >/dev/null 2>&1; then
    cargo clippy --locked --all-targets -- -D warnings
else
    missing_gate clippy
fi
RUSTDOCFLAGS="-D warnings" cargo doc --locked --no-deps --quiet

# The doc tests, then the criterion benches, each run once and untimed (their harness takes
# no libtest flags), then the unit and end-to-end tests, last so their results close the run.
cargo test --locked --doc "$@"
cargo test --locked --bench kernel "$@"

# GPU tests are #[ignore]d ("needs a GPU adapter"), so a plain `cargo test` reports them as
# ignored. Here they run wherever a Vulkan driver is installed, and always under
# WINGSWEEP_REQUIRE_GPU (set by .ci/run), where a missing adapter fails them.
if have_vulkan || [ -n "${WINGSWEEP_REQUIRE_GPU:-}" ]; then
    exec cargo test --locked --lib --bins --test '*' "$@" -- --include-ignored
fi
echo "note: no Vulkan driver; the GPU tests are reported as ignored" >&2
exec cargo test --locked --lib --bins --test '*' "$@"
