#!/usr/bin/env bash
# Soak (not CI): `genu demo` replays the bundled Vicon treadmill trial (plates at 1 kHz) into
# genud in a loop for MINUTES minutes. Every 10 s this samples genud's status (its 1 s latency
# window, counters) and resident set. It writes one CSV row per sample to OUT.csv and ends with
# the drift: the first and the last 5 minutes' median window p50/p99 and the RSS change.
#
# Usage: scripts/soak.sh [MINUTES (default 30)] [OUT.csv (default soak.csv)]
# Build first: cargo build --release --workspace. Run from the checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-30}
out=${2:-soak.csv}
bin=./target/release
prefix="soak$$"
seconds=$((minutes * 60))

"$bin/genu" demo --seconds "$seconds" --prefix "$prefix" > "$out.steps.log" 2>&1 &
demo=$!
trap 'kill -TERM $demo 2>/dev/null || true; wait $demo 2>/dev/null || true' EXIT
sleep 5
genud=$(pgrep -f "genud --prefix $prefix " | head -1)
echo "elapsed_s,frames_in,frames_out,gaps,rejected,deadline_misses,hot_loop_allocations,steps_out,p50_us,p99_us,p999_us,max_us,rss_kb" > "$out"
start=$(date +%s)
while kill -0 "$demo" 2>/dev/null; do
  now=$(date +%s)
  json=$("$bin/genu" status --prefix "$prefix" --json --timeout 3 2>/dev/null || true)
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$genud/status" 2>/dev/null || echo "")
  if [ -n "$json" ] && [ -n "$rss" ]; then
    row=$(printf '%s' "$json" | tr -d '{}"' | tr ',' '\n' | awk -F: -v t=$((now - start)) -v rss="$rss" '
      { v[$1] = $2 }
      END { printf "%d,%s,%s,%s,%s,%s,%s,%s,%.1f,%.1f,%.1f,%.1f,%s\n", t, v["frames_in"], v["frames_out"],
            v["gaps"], v["rejected"], v["deadline_misses"], v["hot_loop_allocations"], v["steps_out"],
            v["latency_p50_us"], v["latency_p99_us"], v["latency_p999_us"], v["latency_max_us"], rss }')
    echo "$row" >> "$out"
  fi
  sleep 10
done
wait "$demo" || true
trap - EXIT

# Drift: medians of the first and the last 5 minutes' samples.
awk -F, 'NR > 1 { t[NR] = $1; p50[NR] = $9; p99[NR] = $10; rss[NR] = $13; n = NR; last = $0 }
  function median(a, lo, hi,   i, k, m, s) { k = 0; for (i = lo; i <= hi; i++) s[++k] = a[i];
    for (i = 1; i <= k; i++) for (m = i + 1; m <= k; m++) if (s[m] < s[i]) { x = s[i]; s[i] = s[m]; s[m] = x }
    return s[int((k + 1) / 2)] }
  END {
    w = 30; if (n - 1 < 2 * w) w = int((n - 1) / 2); if (w < 1) { print "too few samples"; exit 1 }
    printf "samples %d over %d s\n", n - 1, t[n]
    printf "first %d samples: median window p50 %.1f us, p99 %.1f us, RSS %d kB\n", w, median(p50, 2, w + 1), median(p99, 2, w + 1), rss[2]
    printf "last %d samples:  median window p50 %.1f us, p99 %.1f us, RSS %d kB\n", w, median(p50, n - w + 1, n), median(p99, n - w + 1, n), rss[n]
    split(last, f, ","); printf "at the end: frames_in %s, frames_out %s, gaps %s, rejected %s, deadline_misses %s, hot_loop_allocations %s, steps %s\n", f[2], f[3], f[4], f[5], f[6], f[7], f[8]
  }' "$out"
