# Gresho-Chan vortex in a thin periodic slab (validation.md; docs/problems.md).
# Dimensionless code units. validation.md: the test mostly separates viscosity schemes
# (constant alpha worst, CD10 best); run presets desph, pesph and pesph-cd10-ac.
Hydro:
  preset: pesph-cd10-ac
TimeIntegration:
  time_end: 1.0
InitialConditions:
  file: ics.hdf5              # written by the runner from pesph.problems.gresho.make_ics
  periodic: true
  box_size: null              # [1, 1, 8/n_side]: taken from the IC header
Snapshots:
  basename: gresho
  times: [0.5, 1.0]
