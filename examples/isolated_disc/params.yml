# Isolated disc galaxy: a 1e10 Msun exponential gas disc (R_d = 3 kpc) in a fixed 1e12 Msun
# Hernquist halo (a = 30 kpc), radiative cooling and Springel & Hernquist (2003) star formation,
# for 500 Myr. Internal units kpc, 1e10 Msun, km/s (time unit 0.978 Gyr). docs/star-formation.md,
# "Isolated disc".
#
# Make the ICs (next to this file):
#   pesph ic disc --n-gas 20000 --output examples/isolated_disc/disc_ics.hdf5
# Run:
#   pesph run examples/isolated_disc/params.yml --output runs/isolated_disc --threads 2
# Kennicutt-Schmidt relation of a snapshot:
#   python -m pesph.analysis.kennicutt runs/isolated_disc/snapshot_0005.hdf5
# With galactic winds (docs/winds.md §5): add
#   Winds: {model: ezw, linking_length: 1.0}
# (or vzw): the on-the-fly FoF runs on the disc's own particles with a 1 kpc linking length, since
# the halo is a potential without particles; tools/validation/disc_winds.py runs and measures it.

InitialConditions:
  file: disc_ics.hdf5
  periodic: false

Hydro:
  preset: pesph-cd10-ac

TimeIntegration:
  time_end: 0.511356    # 500 Myr

Gravity:
  enabled: true
  softening_gas: 0.1    # kpc (Plummer-equivalent)
  softening_dm: 0.1

ExternalPotential:
  model: hernquist
  mass: 100.0           # 1e12 Msun
  scale_radius: 30.0    # kpc
  centre: [0.0, 0.0, 0.0]

Cooling:
  enabled: true
  uvb: none
  metals: none
  metallicity: 0.0

StarFormation:
  enabled: true

Snapshots:
  basename: snapshot
  delta_time: 0.1022712  # 100 Myr
