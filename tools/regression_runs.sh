#!/usr/bin/env bash
# Short runs of every shipped case and of the coupling variants, for tools/fingerprint.py: run them before and
# after a change that must not change any result, and compare.
#
#   tools/regression_runs.sh runs/before && python tools/fingerprint.py runs/before/*/ > before.json
#   ... change ...
#   tools/regression_runs.sh runs/after && python tools/fingerprint.py --compare before.json runs/after/*/
#
# About 15 minutes on 2 cores. Each line's exit status goes to OUT/exits.txt (some variants stop unstable by
# design, exit 3: the explicit gate and constant relaxation; their output up to the failure is compared too).
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: tools/regression_runs.sh OUT_DIR}
SPHFSI=${SPHFSI:-".venv/bin/python -m sphfsi"}
mkdir -p "$OUT"
: > "$OUT/exits.txt"
run() {
    local name=$1; shift
    $SPHFSI run "$@" --out "$OUT/$name" --overwrite --quiet > "$OUT/$name.log" 2>&1
    echo "$name exit $?" >> "$OUT/exits.txt"
}
GATE="cases/elastic_gate.toml --set numerics.dx=0.0025"
run plate       cases/oscillating_plate.toml --set numerics.dx=0.005 --set case.end_time=0.06 --transport inprocess
run plate_zmq   cases/oscillating_plate.toml --set numerics.dx=0.005 --set case.end_time=0.02
run tank        cases/hydrostatic_tank.toml --set numerics.dx=0.05 --set case.end_time=0.3 --transport inprocess
run dam         cases/dam_break.toml --set numerics.dx=0.0073 --set case.end_time=0.1 --transport inprocess
run dam_std     cases/dam_break.toml --set numerics.dx=0.0073 --set case.end_time=0.05 --set 'fluid.shifting="standard"' \
                --set 'fluid.pressure_gradient="symmetric"' --set 'fluid.surface_pressure="zero"' --transport inprocess
run dam_sps     cases/dam_break.toml --set numerics.dx=0.0073 --set case.end_time=0.05 --set 'fluid.shifting="none"' \
                --set 'fluid.turbulence.model="sps"' --set fluid.kernel_correction=false --transport inprocess
run gate        $GATE --set case.end_time=0.03 --transport inprocess
run gate_zmq    $GATE --set case.end_time=0.01
run gate_fmu    $GATE --set case.end_time=0.01 --transport inprocess --solid fmu
run gate_aitken $GATE --set case.end_time=0.01 --set 'coupling.acceleration.kind="aitken"' --transport inprocess
run gate_const  $GATE --set case.end_time=0.006 --set 'coupling.acceleration.kind="constant"' --transport inprocess
run gate_reuse  $GATE --set case.end_time=0.01 --set coupling.acceleration.reuse_windows=3 --transport inprocess
run gate_sps    $GATE --set case.end_time=0.02 --set 'fluid.turbulence.model="sps"' --transport inprocess
run gate_expl   $GATE --set case.end_time=0.004 --set 'coupling.scheme="explicit"' --transport inprocess
run baffle      cases/elastic_baffle.toml --set numerics.dx=0.0073 --set case.end_time=0.2 --transport inprocess
run baffle_expl cases/elastic_baffle.toml --set numerics.dx=0.0073 --set case.end_time=0.2 \
                --set 'coupling.scheme="explicit"' --transport inprocess
cat "$OUT/exits.txt"
