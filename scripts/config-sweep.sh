#!/usr/bin/env bash
# Every numeric config key × {0, -1, nan, inf, -inf, 1e300, 1e-300, a string} on the real binary:
# each value is refused (exit 2, the message naming the key) or accepted. The run asks for a GPU
# that does not exist, so an accepted value stops at once with exit 3 (checked before anything is
# created) instead of running: what is accepted is listed, to be read as meaningful or not.
#   scripts/config-sweep.sh [TRIAX_BINARY]     (default target/release/triax)
set -euo pipefail
bin=${1:-target/release/triax}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
keys=$("$bin" config --markdown | grep -o '^| `[a-z_]*\.[a-z_0-9]*`' | tr -d '|` ')
bad=0
for k in $keys; do
    for v in 0 -1 nan inf -inf 1e300 1e-300 abc; do
        set +e
        "$bin" paper --out "$work/o" --backend gpu --adapter no-such-card --set "$k=$v" \
            >/dev/null 2>"$work/err"
        rc=$?
        set -e
        case $rc in
            2) grep -q "$k" "$work/err" || { echo "REFUSED WITHOUT NAMING THE KEY: $k=$v: $(head -c 200 "$work/err")"; bad=1; } ;;
            3) echo "accepted: $k=$v" ;;
            *) echo "EXIT $rc: $k=$v: $(head -c 200 "$work/err")"; bad=1 ;;
        esac
        [ ! -e "$work/o" ] || { echo "OUTPUT LEFT BEHIND: $k=$v"; bad=1; rm -rf "$work/o"; }
    done
done
exit $bad
