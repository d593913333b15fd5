#!/bin/bash
# The studies of docs/tradeoff.md, as they were run: each a `sphfsi study` into runs/tradeoff/<name> (two points
# at a time on a 2-core machine), its log beside it. Hours in all (the gate's default resolution alone ~20 min);
# pass study names to run only those:  bash tools/tradeoff_studies.sh plate_dx dam_cfl_step
set -u
cd "$(dirname "$0")/.."
S="${PYTHON:-.venv/bin/python} -m sphfsi study"
T=runs/tradeoff
G="cases/elastic_gate.toml --set numerics.dx=0.0025 --set case.end_time=0.2"   # the coarse gate, to its peak
B="cases/elastic_baffle.toml --set case.end_time=0.3"                         # the baffle, to its first peak
B2="$B --set numerics.dx=0.0073"
ACCEL="--points 'coupling.acceleration.kind=\"constant\"' --points 'coupling.acceleration.kind=\"aitken\"' --points 'coupling.acceleration.kind=\"iqn_ils\";coupling.acceleration.reuse_windows=0;coupling.acceleration.scaling=\"none\"' --points 'coupling.acceleration.kind=\"iqn_ils\";coupling.acceleration.reuse_windows=5;coupling.acceleration.scaling=\"none\"' --points 'coupling.acceleration.kind=\"iqn_ils\"'"
PARTS="--vary 'fluid.shifting=\"none\",\"standard\",\"free_surface\"' --vary fluid.kernel_correction=true,false"
EXTREME="cases/elastic_gate.toml --set numerics.dx=0.0025 --set case.end_time=0.01"
KINDS="'coupling.acceleration.kind=\"constant\",\"aitken\",\"iqn_ils\"'"
# the accelerations were compared on the Dirichlet interface (the Robin interface is iterated plainly only)
DIRICHLET="--set 'coupling.interface=\"dirichlet\"'"
declare -A STUDY=(
  [plate_dx]="cases/oscillating_plate.toml --vary numerics.dx=0.005,0.0025,0.00125,0.000625"
  [plate_cfl]="cases/oscillating_plate.toml --set numerics.dx=0.0025 --vary solid.cfl=0.1,0.2,0.3,0.5,0.8"
  [tank_dx]="cases/hydrostatic_tank.toml --vary numerics.dx=0.05,0.025,0.02,0.0125"
  [tank_rtol]="cases/hydrostatic_tank.toml --set numerics.dx=0.025 --vary fluid.pressure_solver.rtol=1e-4,1e-6,1e-8,1e-10"
  [tank_parts]="cases/hydrostatic_tank.toml --set numerics.dx=0.025 $PARTS"
  [tank_shift_per]="cases/hydrostatic_tank.toml --set numerics.dx=0.025 --vary 'fluid.shifting_per=\"step\",\"travel\"'"
  [dam_dx]="cases/dam_break.toml --vary numerics.dx=0.0146,0.0073,0.00365,0.001825"
  [dam_rtol]="cases/dam_break.toml --set numerics.dx=0.0073 --vary fluid.pressure_solver.rtol=1e-4,1e-6,1e-8,1e-10"
  [dam_parts]="cases/dam_break.toml --set numerics.dx=0.0073 $PARTS"
  [dam_cfl]="cases/dam_break.toml --set numerics.dx=0.0073 --vary fluid.time_step.cfl=0.05,0.1,0.25,0.5"
  [dam_cfl_step]="cases/dam_break.toml --set numerics.dx=0.0073 --set fluid.time_step.dt_max=1.0 --vary fluid.time_step.cfl=0.05,0.1,0.25"
  [dam_cfl_travel]="cases/dam_break.toml --set numerics.dx=0.0073 --set fluid.time_step.dt_max=1.0 --set 'fluid.shifting_per=\"travel\"' --vary fluid.time_step.cfl=0.05,0.1,0.25"
  [dam40_cfl_step]="cases/dam_break.toml --set fluid.time_step.dt_max=1.0 --vary fluid.time_step.cfl=0.05,0.1,0.25"
  [dam40_cfl_travel]="cases/dam_break.toml --set fluid.time_step.dt_max=1.0 --set 'fluid.shifting_per=\"travel\"' --vary fluid.time_step.cfl=0.05,0.1,0.25"
  [baffle_dx]="$B --vary numerics.dx=0.0146,0.0073,0.00365"
  [baffle_dx_fine]="$B --workers 1 --vary numerics.dx=0.001825"
  [baffle_solid_dx]="$B2 --vary solid.dx=0.002,0.001,0.0005"
  [baffle_tol]="$B2 --vary coupling.tolerance=1e-2,1e-3,1e-4,1e-5,1e-6"
  [baffle_accel]="$B2 $DIRICHLET $ACCEL"
  [baffle_gravity]="$B2 --vary solid.gravity=true,false"
  [gate_dx]="cases/elastic_gate.toml --set case.end_time=0.2 --vary numerics.dx=0.0025,0.00125"
  [gate_solid_dx]="$G --vary solid.dx=0.001,0.0005"
  [gate_tol]="$G --vary coupling.tolerance=1e-2,1e-3,1e-4,1e-5,1e-6"
  [gate_accel]="$G $DIRICHLET $ACCEL"
  [gate_gravity]="$G --vary solid.gravity=true,false"
  [gate_material]="$G --vary solid.material.youngs_modulus=7.8e6,10e6,12e6 --vary solid.material.poisson_ratio=0.4,0.45,0.49"
  [gate_plane_stress]="$G --points 'solid.material.youngs_modulus=11.02e6;solid.material.poisson_ratio=0.2857' --points 'solid.material.youngs_modulus=7.16e6;solid.material.poisson_ratio=0.2857' --points 'solid.material.youngs_modulus=10.70e6;solid.material.poisson_ratio=0.3289'"
  [extremes_E]="$EXTREME $DIRICHLET --vary solid.material.youngs_modulus=1.2e5,1.2e9,1.2e10 --vary $KINDS"
  [extremes_rho]="$EXTREME $DIRICHLET --vary solid.material.density=100.0,500.0 --vary $KINDS"
  [extremes_nu]="$EXTREME $DIRICHLET --vary solid.material.poisson_ratio=0.49,0.499 --vary $KINDS"
)
names=("$@")
[ ${#names[@]} -eq 0 ] && names=($(printf '%s\n' "${!STUDY[@]}" | sort))
mkdir -p "$T"
for name in "${names[@]}"; do
  [ -n "${STUDY[$name]:-}" ] || { echo "no study named $name; known: ${!STUDY[*]}" >&2; exit 2; }
  echo "study $name"
  [ -n "${DRY:-}" ] && { eval "printf '[%s] ' ${STUDY[$name]}"; echo; continue; }
  eval "$S ${STUDY[$name]} --out $T/$name --quiet" > "$T/$name.log" 2>&1 || echo "  $name: exit $? (see $T/$name.log)"
done
