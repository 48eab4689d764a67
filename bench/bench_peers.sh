#!/usr/bin/env bash
# Side by side, same machine, same run: sphframe (the default scheme, the plain projection
# without its surface correction, and the paper's scheme) and
# SPlisHSPlasH 2.19 DFSPH (PyPI wheel) on the paper's dam break (1.2 m x 0.6 m column in a
# 3.22 m tank) to t = 1.5 s on 2 threads, at spacing DX (default 0.01 m; DFSPH's particle
# radius is DX/2). Wall clock includes set-up; CPU steal is printed for each run. Installs the
# peer into .peer-splish/ (not committed).
#   bash bench/bench_peers.sh [DX]
set -euo pipefail
cd "$(dirname "$0")/.."
DX=${1:-0.01}
PEER=$(realpath -m "${PEER_VENV:-.peer-splish}")
[ -x "$PEER/bin/splash" ] || { python3 -m venv "$PEER"; "$PEER/bin/pip" install -q pysplishsplash==2.19.0; }
scene=$(mktemp --suffix=.json)
R=$(python3 -c "print($DX / 2)")
sed -e "s#__UNITBOX__#$PEER/bin/data/models/UnitBox.obj#" \
    -e "s#\"particleRadius\": 0.005#\"particleRadius\": $R#" \
    -e "s#\"stopAt\": 1.6#\"stopAt\": 1.5#" bench/peers/splishsplash_dam_break_2d.json > "$scene"
out=$(mktemp -d)
export OMP_NUM_THREADS=2
# CPU steal during each run (the host is shared; a run with steal is not comparable)
steal() { awk '/^cpu /{print $9, $2+$3+$4+$5+$6+$7+$8+$9}' /proc/stat; }
report_steal() { read -r s1 t1 < <(steal); echo "CPU steal during the run: $(( 100 * (s1 - $1) / (t1 - $2 + 1) )) %"; }
# sphframe_run LABEL CASE DIR [more sphframe run options]: one timed sphframe run to 1.5 s
sphframe_run() {
    local label=$1 case=$2 dir=$3
    shift 3
    echo "== sphframe, $label, dx = $DX m"
    read -r s0 t0 < <(steal)
    /usr/bin/time -f "wall %e s, peak RSS %M kB" sphframe run "$case" --dx "$DX" --tf 1.5 \
        --threads 2 --out "$out/$dir" --set 'output.writers=[]' --set output.progress=false "$@"
    report_steal "$s0" "$t0"
}
sphframe_run "default scheme (adaptive dt)" dam_break default
sphframe_run "the plain projection (scheme.name = projection)" dam_break projection \
    --set scheme.name=projection
sphframe_run "the paper's scheme, dt = 4e-4 s" dam_break_paper paper
echo "== SPlisHSPlasH 2.19 DFSPH, particle radius $R m"
# its wheel's GL library crashes on import otherwise (../shared/spec/peers.md)
read -r s0 t0 < <(steal)
LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 /usr/bin/time -f "wall %e s, peak RSS %M kB" \
    "$PEER/bin/splash" --no-gui --no-cache --output-dir "$out/splash" "$scene" 2>&1 \
    | grep -E "Number of particles|Time step size|DFSPH - iterations:|wall|SimStep|Time:" | tail -8 || true
report_steal "$s0" "$t0"
python3 - "$out" <<'PY'
import json, sys
for k in ("default", "projection", "paper"):
    s = json.load(open(f"{sys.argv[1]}/{k}/summary.json"))
    it = s["solver"].get("pressure_projection.iterations", {})
    sbp = s["solver"].get("pressure_projection.sbp_iterations", {})
    print(f"sphframe {k}: {s['particles']} particles, {s['steps']} steps, stepping {s['stepping_s']:.1f} s, "
          f"set-up {s['setup_s']:.1f} s, first step {s['first_step_s']:.2f} s"
          + (f", CG iterations mean {it['mean']:.0f} max {it['max']:.0f}" if it else "")
          + (f", correction iterations mean {sbp['mean']:.0f}" if sbp else ""))
PY
