#!/usr/bin/env bash
# Side by side, same machine, same run: sphframe and SPlisHSPlasH (DFSPH, PyPI wheel) on the
# paper's dam break (1.2 m x 0.6 m column in a 3.22 m tank, spacing 0.01 m, 7 200 fluid
# particles) to t = 1.6 s on 2 threads. Installs the peer into .peer-splish/ (not committed).
#   bash bench/bench_peers.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PEER=$(realpath -m "${PEER_VENV:-.peer-splish}")
[ -x "$PEER/bin/splash" ] || { python3 -m venv "$PEER"; "$PEER/bin/pip" install -q pysplishsplash==2.19.0; }
scene=$(mktemp --suffix=.json)
sed "s#__UNITBOX__#$PEER/bin/data/models/UnitBox.obj#" bench/peers/splishsplash_dam_break_2d.json > "$scene"
out=$(mktemp -d)
export OMP_NUM_THREADS=2
# CPU steal during each run (the host is shared; a run with steal is not comparable)
steal() { awk '/^cpu /{print $9, $2+$3+$4+$5+$6+$7+$8+$9}' /proc/stat; }
report_steal() { read -r s1 t1 < <(steal); echo "CPU steal during the run: $(( 100 * (s1 - $1) / (t1 - $2 + 1) )) %"; }
echo "== sphframe, dt = 4e-4 s"
read -r s0 t0 < <(steal)
/usr/bin/time -f "wall %e s, peak RSS %M kB" sphframe run dam_break --dx 0.01 --dt 4e-4 --threads 2 \
    --out "$out/sph4" --set 'output.writers=[]' --set output.progress=false
report_steal "$s0" "$t0"
echo "== sphframe, dt = 2e-4 s"
read -r s0 t0 < <(steal)
/usr/bin/time -f "wall %e s, peak RSS %M kB" sphframe run dam_break --dx 0.01 --dt 2e-4 --threads 2 \
    --out "$out/sph2" --set 'output.writers=[]' --set output.progress=false
report_steal "$s0" "$t0"
echo "== SPlisHSPlasH 2.19 DFSPH"
# its wheel's GL library crashes on import otherwise (../shared/spec/peers.md)
read -r s0 t0 < <(steal)
LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 /usr/bin/time -f "wall %e s, peak RSS %M kB" \
    "$PEER/bin/splash" --no-gui --no-cache --output-dir "$out/splash" "$scene" 2>&1 \
    | grep -E "Number of particles|Time step size|DFSPH - iterations:|wall|SimStep|Time:" || true
report_steal "$s0" "$t0"
python -c "import json,sys; [print(k, json.load(open(f'$out/{k}/summary.json'))['steps'], 'steps', round(json.load(open(f'$out/{k}/summary.json'))['stepping_s'],1), 's stepping') for k in ('sph4','sph2')]"
