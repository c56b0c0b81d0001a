#!/bin/sh
# gins against the peer filter KF-GINS (i2Nav-WHU, GPL-3), side by side on the same machine in
# one sitting: each command timed as a whole process, in alternating pairs, medians printed.
#
#   scripts/peer-bench.sh [PAIRS] [DATASET]      # defaults: 15, config/datasets/rtklib-drive.toml
#
# What it does, in a scratch directory (PEER_BENCH_DIR, default target/peer-bench):
#   1. clones KF-GINS from GitHub (or uses KFGINS_DIR if set) and builds it with CMake, Release;
#   2. builds gins (release) and exports the dataset in KF-GINS's formats (`gins peer export`);
#   3. writes KF-GINS's configuration: the export's IMU and fixes, started at the first IMU
#      sample at rest with zero velocity, gins's own first attitude and position, the antenna
#      lever arm of the dataset (the result's accuracy is not what is measured here; the
#      like-for-like accuracy check is docs/datasets.md, "rtklib-drive-as-peer");
#   4. alternates `gins replay --outages none --solution F` (every check on: the dataset's own
#      configuration) with KF-GINS, both writing a solution at every IMU sample, and prints the
#      median wall and CPU (user + system) time of each and their ratios.
#
# Needs: git, cmake, a C++ compiler, cargo, python3.
set -eu
pairs=${1:-15}
dataset=${2:-config/datasets/rtklib-drive.toml}
root=$(cd "$(dirname "$0")/.." && pwd)
work=${PEER_BENCH_DIR:-$root/target/peer-bench}
mkdir -p "$work"
cd "$root"

kf=${KFGINS_DIR:-$work/KF-GINS}
if [ ! -x "$kf/bin/KF-GINS" ]; then
    if [ ! -d "$kf/src" ]; then
        # The repository carries large sample datasets; only the sources are checked out.
        git clone --no-checkout --filter=blob:limit=5m https://github.com/i2Nav-WHU/KF-GINS "$kf"
        git -C "$kf" checkout HEAD -- CMakeLists.txt src ThirdParty config
    fi
    mkdir -p "$kf/build"
    (cd "$kf/build" && cmake .. -DCMAKE_BUILD_TYPE=Release >/dev/null && make -j"$(nproc)" KF-GINS >/dev/null)
fi

cargo build --release --quiet
gins=$root/target/release/gins
"$gins" peer export --config "$dataset" --out "$work/export" >/dev/null
"$gins" replay --config "$dataset" --outages none --solution "$work/gins.csv" >/dev/null 2>&1

# The start: the first IMU sample; position and attitude from gins's first solution line
# (t, lat, lon, h, vn, ve, vd, roll, pitch, yaw, ...), the lever arm from the dataset.
start=$(head -1 "$work/export/imu.txt" | cut -d' ' -f1)
init=$(sed -n 2p "$work/gins.csv")
field() { echo "$init" | cut -d, -f"$1"; }
lever=$(sed -n 's/^lever_arm_b_m *= *\[\(.*\)\]/\1/p' "$dataset")
mkdir -p "$work/kf-out"
cat >"$work/kf-gins.yaml" <<EOF
imupath: "$work/export/imu.txt"
gnsspath: "$work/export/gnss.txt"
outputpath: "$work/kf-out"
imudatalen: 7
imudatarate: 100
starttime: $(echo "$start + 0.1" | bc)
endtime: -1
initpos: [ $(field 2), $(field 3), $(field 4) ]
initvel: [ 0.0, 0.0, 0.0 ]
initatt: [ $(field 8), $(field 9), $(field 10) ]
initgyrbias: [ 0, 0, 0 ]
initaccbias: [ 0, 0, 0 ]
initgyrscale: [ 0, 0, 0 ]
initaccscale: [ 0, 0, 0 ]
initposstd: [ 0.1, 0.1, 0.2 ]
initvelstd: [ 0.05, 0.05, 0.05 ]
initattstd: [ 0.5, 0.5, 1.0 ]
imunoise:
  arw: [0.2, 0.2, 0.2]
  vrw: [0.05, 0.05, 0.05]
  gbstd: [50.0, 50.0, 50.0]
  abstd: [2000.0, 2000.0, 2000.0]
  gsstd: [1000.0, 1000.0, 1000.0]
  asstd: [1000.0, 1000.0, 1000.0]
  corrtime: 1.0
antlever: [ ${lever:-0, 0, 0} ]
EOF

# Wall, user and system seconds of one command, to the microsecond (os.wait4's rusage; GNU
# time's %e/%U/%S round to 10 ms, a tenth of gins's run).
timed() {
    python3 -c 'import os, subprocess, sys, time
t = time.perf_counter()
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
_, _, ru = os.wait4(p.pid, 0)
print("%.4f %.4f %.4f" % (time.perf_counter() - t, ru.ru_utime, ru.ru_stime))' "$@"
}
: >"$work/times.txt"
i=0
while [ "$i" -lt "$pairs" ]; do
    echo "gins $(timed "$gins" replay --config "$dataset" --outages none --solution "$work/gins.csv")" >>"$work/times.txt"
    echo "kf $(timed "$kf/bin/KF-GINS" "$work/kf-gins.yaml")" >>"$work/times.txt"
    i=$((i + 1))
done
python3 - "$work/times.txt" "$pairs" <<'EOF'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
def med(name, f):
    return statistics.median(f(r) for r in rows if r[0] == name)
wall = {n: med(n, lambda r: float(r[1])) for n in ("gins", "kf")}
cpu = {n: med(n, lambda r: float(r[2]) + float(r[3])) for n in ("gins", "kf")}
print(f"{sys.argv[2]} alternating pairs, medians")
print(f"gins replay: wall {wall['gins']:.3f} s, CPU {cpu['gins']:.3f} s")
print(f"KF-GINS:     wall {wall['kf']:.3f} s, CPU {cpu['kf']:.3f} s")
print(f"gins is {wall['kf'] / wall['gins']:.1f}x faster in wall time, {cpu['kf'] / cpu['gins']:.1f}x in CPU")
EOF
