# Sod shock tube, 3D periodic with two mirrored discontinuities (validation.md; docs/problems.md).
# Dimensionless code units (the Units section is irrelevant for pure adiabatic hydro).
Hydro:
  preset: pesph-cd10-ac
TimeIntegration:
  time_end: 0.2
InitialConditions:
  file: ics.hdf5              # written by the runner from pesph.problems.sod.make_ics
  periodic: true
  box_size: null              # [2, w, w]; w depends on the resolution: taken from the IC header
Snapshots:
  basename: sod
  times: [0.1, 0.2]
