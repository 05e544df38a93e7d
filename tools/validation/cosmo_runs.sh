#!/usr/bin/env bash
# Cosmological validation runs (docs/validation-cosmo-runs.md): makes the ICs and runs the boxes
# one at a time, each with its own log, then the analysis and figures.
#
#   bash tools/validation/cosmo_runs.sh [STEP ...]
#
# STEPs (default: ics adiabatic-desph dmonly adiabatic-pesph adiabatic-pesph-cd10-ac adiabatic-cd10ac-conv cooling
#        analyse figures):
#   ics                       all IC files under runs/ics/
#   adiabatic-<preset>        examples/cosmo/adiabatic_2x32.yml with --preset desph|pesph|pesph-cd10-ac
#   adiabatic-cd10ac-conv     examples/cosmo/adiabatic_2x32_cd10ac.yml (pesph-cd10-ac + cd10_convergent_only, as H19)
#   adiabatic64-<preset>      examples/cosmo/adiabatic_2x64.yml (not run for the write-up; ~8x the 2x32^3 cost)
#   dmonly                    examples/cosmo/dmonly_48.yml (the box of the write-up)
#   dmonly64                  examples/cosmo/dmonly_64.yml (~ 25-35 min on 2 cores; not run to the end)
#   cooling                   examples/cosmo/cooling_2x32.yml (DESPH + HM12, to z = 2)
#   analyse                   FoF mass function and P(k) of the final snapshots (pesph analyse)
#   figures                   tools/validation/cosmo_figures.py
# Environment: THREADS (default 2), PY (default .venv/bin/python), ZEND_PESPH (optional: end the
# PESPH runs at this redshift instead of z = 0; e.g. ZEND_PESPH=1).
set -euo pipefail
cd "$(dirname "$0")/../.."
THREADS=${THREADS:-2}
PY=${PY:-.venv/bin/python}
export PYTHONPATH=src${PYTHONPATH:+:$PYTHONPATH}
pesph() { "$PY" -c "import sys; from pesph.cli import main; sys.exit(main(sys.argv[1:]))" "$@"; }
mkdir -p runs/ics

run_box() {  # run_box NAME YML [extra pesph run args]
  local name=$1 yml=$2; shift 2
  echo "== $name: $(date -Is)"
  /usr/bin/time -v -o "runs/$name.time" \
    "$PY" -c "import sys; from pesph.cli import main; sys.exit(main(sys.argv[1:]))" \
    run "$yml" --output "runs/$name" --threads "$THREADS" --overwrite "$@" > "runs/$name.log" 2>&1
  tail -n 3 "runs/$name.log"
}

yml_with_end() {  # yml_with_end SRC Z_END -> path of a copy ending at Z_END
  local src=$1 z=$2 dst
  dst="runs/$(basename "$src" .yml)_zend${z}.yml"
  "$PY" - "$src" "$z" "$dst" <<'PYEOF'
import os, sys, yaml
src, z, dst = sys.argv[1], float(sys.argv[2]), sys.argv[3]
cfg = yaml.safe_load(open(src))
ic = cfg["InitialConditions"]
ic["file"] = os.path.abspath(os.path.join(os.path.dirname(src), ic["file"]))
cfg["TimeIntegration"]["time_end"] = 1.0 / (1.0 + z)
cfg["Snapshots"]["redshifts"] = [r for r in cfg["Snapshots"]["redshifts"] if r >= z]
yaml.safe_dump(cfg, open(dst, "w"), sort_keys=False)
PYEOF
  echo "$dst"
}

steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(ics adiabatic-desph dmonly adiabatic-pesph adiabatic-pesph-cd10-ac adiabatic-cd10ac-conv cooling analyse figures)
for step in "${steps[@]}"; do
  case $step in
    ics)
      pesph ic cosmo --box 25 --n 32 --gas --z-start 49 --seed 12345 --workers "$THREADS" \
        --output runs/ics/ics_2x32_25Mpch_z49.hdf5 --overwrite
      pesph ic cosmo --box 25 --n 64 --gas --z-start 49 --seed 12345 --workers "$THREADS" \
        --output runs/ics/ics_2x64_25Mpch_z49.hdf5 --overwrite
      pesph ic cosmo --box 50 --n 48 --z-start 49 --seed 4242 --workers "$THREADS" \
        --output runs/ics/ics_dm48_50Mpch_z49.hdf5 --overwrite
      pesph ic cosmo --box 50 --n 64 --z-start 49 --seed 4242 --workers "$THREADS" \
        --output runs/ics/ics_dm64_50Mpch_z49.hdf5 --overwrite ;;
    adiabatic-desph)
      run_box adiabatic_2x32_desph examples/cosmo/adiabatic_2x32.yml --preset desph ;;
    adiabatic-pesph|adiabatic-pesph-cd10-ac)
      preset=${step#adiabatic-}; yml=examples/cosmo/adiabatic_2x32.yml
      [ -n "${ZEND_PESPH:-}" ] && yml=$(yml_with_end "$yml" "$ZEND_PESPH")
      run_box "adiabatic_2x32_$preset" "$yml" --preset "$preset" ;;
    adiabatic-cd10ac-conv)
      yml=examples/cosmo/adiabatic_2x32_cd10ac.yml
      [ -n "${ZEND_PESPH:-}" ] && yml=$(yml_with_end "$yml" "$ZEND_PESPH")
      run_box adiabatic_2x32_pesph-cd10-ac-conv "$yml" ;;
    adiabatic64-*)
      preset=${step#adiabatic64-}
      run_box "adiabatic_2x64_$preset" examples/cosmo/adiabatic_2x64.yml --preset "$preset" ;;
    dmonly)
      run_box dmonly_48 examples/cosmo/dmonly_48.yml ;;
    dmonly64)
      run_box dmonly_64 examples/cosmo/dmonly_64.yml ;;
    cooling)
      run_box cooling_2x32_desph examples/cosmo/cooling_2x32.yml ;;
    analyse)
      last=$(ls runs/dmonly_48/snapshot_*.hdf5 | tail -n 1)
      pesph analyse massfunction "$last" --min-members 20 --n-bins 8 --output runs/dmonly_48/hmf
      pesph analyse power "$last" --n-mesh 128 --n-bins 60 --workers "$THREADS" --output runs/dmonly_48/power_final
      pesph analyse power runs/ics/ics_dm48_50Mpch_z49.hdf5 --no-shot-noise --n-mesh 128 --n-bins 60 \
        --workers "$THREADS" --output runs/dmonly_48/power_ics ;;
    figures)
      "$PY" tools/validation/cosmo_figures.py ;;
    *) echo "unknown step $step" >&2; exit 2 ;;
  esac
done
