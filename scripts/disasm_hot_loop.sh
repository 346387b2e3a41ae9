#!/usr/bin/env bash
# Shows that the closed-loop kernel really runs at full SIMD width: disassembles the
# kernel's copies (the #[target_feature] functions in hauv_core::lanes::dispatch, into
# which the whole step loop is inlined, and the baseline copy inlined into Simd::run),
# counts their packed f64 arithmetic by register width, and fails when the AVX2 copy has
# no ymm arithmetic, the AVX-512 copy no zmm arithmetic, or any copy a fused multiply-add
# (which would round differently from the other copies and break bit-identity).
#
# Usage: scripts/disasm_hot_loop.sh [--markdown OUT] [BINARY]
#   BINARY: an unstripped binary or library holding hauv_core (default: the profile_run
#   example in $CARGO_TARGET_DIR or target/, built in release if missing; the Python
#   extension works if not stripped).
#   --markdown OUT: also write the table as Markdown to OUT (the performance page includes
#   docs/performance/disasm.md, written so).
set -euo pipefail
cd "$(dirname "$0")/.."
markdown=
if [[ ${1:-} == --markdown ]]; then
    markdown=${2:?--markdown needs a file}
    shift 2
fi
bin=${1:-${CARGO_TARGET_DIR:-target}/release/examples/profile_run}
if [[ ! -e $bin ]]; then
    cargo build --release -p hauv_core --example profile_run >&2
fi
dis=$(mktemp)
trap 'rm -f "$dis"' EXIT
objdump -d --no-show-raw-insn -C "$bin" >"$dis"

# The bodies of every function named $1 (one per monomorphisation), concatenated.
body() {
    awk -v want="<$1>:" '/^[0-9a-f]+ <.*>:$/ { inside = ($2 == want); next } inside' "$dis"
}
# Packed double arithmetic on register class $2 (xmm, ymm, zmm) in the text on stdin.
packed() {
    grep -cE "v?(add|sub|mul|div|max|min|sqrt|and|or|xor|blendv?|cmp[a-z]*)pd[[:space:]].*%$1" || true
}
fused() {
    grep -cE 'vf(n)?m(add|sub)[0-9]{3}[ps]d' || true
}

status=0
rows=
printf '%-44s %8s %8s %8s %8s %6s\n' kernel instrs xmm ymm zmm fma
for name in 'hauv_core::lanes::dispatch::on_avx512' 'hauv_core::lanes::dispatch::on_avx2' 'hauv_core::lanes::Simd::run'; do
    text=$(body "$name")
    n=$(printf '%s\n' "$text" | grep -c . || true)
    x=$(printf '%s\n' "$text" | packed xmm)
    y=$(printf '%s\n' "$text" | packed ymm)
    z=$(printf '%s\n' "$text" | packed zmm)
    f=$(printf '%s\n' "$text" | fused)
    printf '%-44s %8d %8d %8d %8d %6d\n' "$name" "$n" "$x" "$y" "$z" "$f"
    rows+=$(printf '| `%s` | %d | %d | %d | %d | %d |' "${name#hauv_core::lanes::}" "$n" "$x" "$y" "$z" "$f")$'\n'
    if ((n == 0)); then
        echo "FAIL: no code found for $name (inlined away, renamed, or a stripped binary)" >&2
        status=1
        continue
    fi
    if ((f > 0)); then
        echo "FAIL: $name has fused multiply-adds" >&2
        status=1
    fi
    case $name in
    *on_avx512) ((z > 100)) || { echo "FAIL: $name has only $z packed zmm operations" >&2; status=1; } ;;
    *on_avx2) ((y > 100)) || { echo "FAIL: $name has only $y packed ymm operations" >&2; status=1; } ;;
    *) ((y + z == 0)) || { echo "FAIL: the baseline kernel $name uses ymm/zmm" >&2; status=1; } ;;
    esac
done

# With the register lane types an operation left out of line is a call per f64 operation
# (measured 5x slower): fail when a kernel copy calls a function that calls a core::arch
# intrinsic out of line, other than the per-lane paths that run at a few steps of a run
# (the saturated fallback, failure events, setting a diverged lane, a run's start and end),
# and the copies between a batched law's rows and the lanes (BatchBuffers: once per pack and
# step around a call of the law, which costs more than they do).
cold='solve_lane|apply_events|set_lane|MetricsAccumulator<T>::finish|Plant<T>::gather|BatchBuffers::'
callers=$(awk '/^[0-9a-f]+ <.*>:$/ { f = $0; sub(/^[0-9a-f]+ /, "", f); next } /call .*core_arch/ { print f }' "$dis" | sort -u)
for name in 'hauv_core::lanes::dispatch::on_avx512' 'hauv_core::lanes::dispatch::on_avx2'; do
    hot=$(body "$name" | sed -nE 's/.*call +[0-9a-f]+ (<.*>)$/\1:/p' | sort -u |
        grep -Fxf <(printf '%s\n' "$callers") | grep -vE "$cold" || true)
    direct=$(body "$name" | grep -c 'call .*core_arch' || true)
    if [[ -n $hot || $direct -gt 0 ]]; then
        echo "FAIL: $name runs intrinsics out of line ($direct direct calls): $hot" >&2
        status=1
    fi
done
if [[ -n $markdown ]]; then
    {
        printf 'Written by `scripts/disasm_hot_loop.sh --markdown %s` on %s (built %s): each kernel copy'"'"'s\n' \
            "$markdown" "$(date +%Y-%m-%d)" "$(date -r "$bin" '+%Y-%m-%d %H:%M')"
        printf 'instructions and packed f64 arithmetic by register width (`%s`), summed over the functions of\n' "${bin##*/}"
        printf 'that name (one per driver that enters it: the built-in laws'"'"' runs, a batched law'"'"'s, the plant'"'"'s).\n\n'
        printf '| kernel copy | instructions | packed xmm | packed ymm | packed zmm | FMA |\n|---|---:|---:|---:|---:|---:|\n'
        printf '%s' "$rows"
    } >"$markdown"
fi
exit $status
