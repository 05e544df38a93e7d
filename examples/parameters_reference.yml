# pesph parameter reference: every parameter, with its default and meaning.
# Generated from the section dataclasses (pesph.config.sections, pesph.cooling.config) by
#   python -m pesph.config.reference --write
# Edit the parameter definitions, not this file.
#
# Run with:  pesph run PARAMS.yml [--output DIR] [--threads N] [--preset NAME]
# Precedence: section defaults < Hydro.preset < the values in this file.
# Unknown sections or keys are errors (the message names the closest valid key).
# Parameters marked REQUIRED have no default (the values below are examples). The fully resolved
# set is written to <output>/used_parameters.yml and into every snapshot.

Units:                        # Internal unit system, as cgs values (GADGET names). Defaults: kpc, 1e10 Msun, km/s.
  UnitLength_in_cm: 3.0856775814913673e+21 # length unit in cm (default 1 kpc) (> 0)
  UnitMass_in_g: 1.988409870698051e+43 # mass unit in g (default 1e10 Msun) (> 0)
  UnitVelocity_in_cm_per_s: 100000.0 # velocity unit in cm/s (default 1 km/s); the time unit is length / velocity (0.9778 Gyr) (> 0)

Run:                          # A whole run of Huang et al. (2019) Table 1 (pesph.config.presets.RUN_PRESETS).
  preset: null                # Table 1 row applied before the explicit values: numerics, cooling, UV background, star formation and winds (desph-nw, pesph-nw, desph, pesph, pesph-hm12, pesph-hm12-ac); null for none

Hydro:                        # SPH formulation (Huang et al. 2019, section 2.1).
  preset: null                # named scheme applied before the explicit values (desph, pesph, pesph-cd10-ac: the numerics of rows of Huang et al. 2019 Table 1; Run.preset for whole rows); null for none
  formulation: pressure-entropy # density-entropy (DESPH) or pressure-entropy (PESPH, Hopkins 2013)
  gamma: 1.6666666666666667   # adiabatic index (> 1)
  density_contrast_limit: null # optional PESPH clamp of x_i/x_j in the grad-h factors; null (default): off. A finite value breaks the exact-gradient form of the force and energy conservation (docs/validation.md) (>= 1)

Kernel:                       # Smoothing kernel and neighbour number.
  name: quintic               # kernel: cubic, quintic, wendland-c2 or wendland-c4
  n_ngb: 128.0                # effective neighbour number N = (4 pi/3) H^3 sum_j W_ij (>= 8)
  n_ngb_tolerance: 0.5        # allowed |N - n_ngb| in the smoothing-length iteration (> 0)
  h_min: 0.0                  # lower bound on the kernel support radius H (>= 0)
  h_max: null                 # upper bound on H; null for none (> 0)

Viscosity:                    # Artificial viscosity (Huang et al. 2019, section 2.3).
  scheme: mm97                # constant, mm97 (Morris & Monaghan 1997) or cd10 (Cullen & Dehnen 2010)
  alpha: 1.0                  # alpha of the constant scheme (>= 0)
  balsara: true               # multiply the viscosity by the mean Balsara (1995) factor
  alpha_min: 0.1              # minimum (and initial) alpha of mm97/cd10 (>= 0)
  alpha_max: 2.0              # maximum alpha of mm97/cd10 (the cd10 runs of Huang et al. 2019 use 1.5) (> 0)
  decay_length: 3.73          # l of the decay time: mm97 gadget3 1/tau = sqrt((gamma-1)/(2 gamma)) v_sig/(2 l H), mm97 literal tau = H/(2 l c) (Huang et al. 2019 eq. 14), cd10 tau = H/(l v_sig) (Huang et al. 2019 eq. 21) (> 0)
  source: 2.0                 # S_0 of the mm97 source term (Huang et al. 2019 eq. 15) (>= 0)
  mm97_form: gadget3          # reading of the mm97 decay time and source: gadget3 (GADGET-3 time-dependent viscosity: Balsara-weighted source S_0/ln((gamma+1)/(gamma-1)), decay on v_sig/H) or literal (eqs. 14-15 as printed)
  cd10_convergent_only: false # cd10: alpha grows only where div v < 0 (Huang et al. 2019 section 2.3, used in cosmological runs)

Conduction:                   # Artificial conduction (Huang et al. 2019 eq. 22; Read & Hayfield 2012).
  enabled: false              # switch artificial conduction on
  alpha_cond: 0.25            # conduction coefficient alpha_cond (>= 0)

TimeIntegration:              # Time interval and time-step criteria (Huang et al. 2019, section 2.5).
  time_begin: 0.0             # start time (internal units; a scale factor in cosmological runs)
  time_end: 0.01              # REQUIRED: end time (internal units; a scale factor in cosmological runs), > time_begin
  courant: 0.15               # Courant factor C: dt = 2 C H / v_sig (> 0, <= 1)
  eta_acc: 0.025              # acceleration criterion dt = sqrt(2 eta H / |a|) (> 0)
  eta_thermal: 0.1            # thermal criterion dt = eta_thermal A / |dA/dt| on the hydrodynamic entropy rate (viscous heating and conduction); null: off (> 0)
  dt_max: null                # largest step (in ln a in cosmological runs); null: time_end - time_begin, or 0.025 with Cosmology.enabled (> 0)
  dt_min: 0.0                 # floor on the step: shorter steps are raised to it (>= 0)
  limiter: true               # Durier & Dalla Vecchia (2012) time-step limiter
  limiter_bins: 2             # max time-bin difference to a neighbour (2: f_step = 4) (>= 1, <= 10)

InitialConditions:            # Initial-condition file and the box it lives in.
  file: ics.hdf5              # REQUIRED: HDF5 IC file (GADGET/SWIFT layout); relative paths are relative to the parameter file
  periodic: false             # periodic box spanning [0, box_size)
  box_size: null              # box edge lengths (one number for a cube, or three); null: the file's Header/BoxSize (> 0, 3 items)
  h_guess: null               # initial guess of H for every particle; null: the file's SmoothingLength, else a tree estimate (> 0)

Snapshots:                    # Snapshot schedule and content.
  basename: snapshot          # file name prefix: <basename>_NNNN.hdf5
  subdir: ''                  # directory for snapshots, relative to the output directory
  delta_time: null            # interval between snapshots from time_first; null (with no times or redshifts): only the final snapshot (> 0)
  time_first: null            # time of the first snapshot; null: time_begin
  times: null                 # explicit list of output times, e.g. [0.001, 0.005] (instead of delta_time); scale factors in cosmological runs
  redshifts: null             # cosmological runs: output redshifts (instead of times; any order) (>= 0)
  fields: null                # PartType0 datasets to write; null for all
  mean_molecular_weight: 0.588 # mu used for the Temperature field (0.588: fully ionised primordial gas, X = 0.76) (> 0)

Statistics:                   # Conservation diagnostics written to statistics.csv.
  every_n_steps: 10           # write a statistics.csv row every N steps (>= 1)

Restarts:                     # Restart files (restart/restart.hdf5 in the output directory).
  enabled: true               # write restart files (on Ctrl-C, periodically and at the end)
  every_wall_minutes: 60.0    # wall-clock minutes between periodic restart dumps; 0 for none (>= 0)
  keep_good_state: true       # keep the last checked state on disk (restart/last_good.hdf5, deleted at the end of the run), made the restart file if a non-finite state appears (costs the disk space of one restart file, no memory); false: the restart files on disk are left as they were

Tree:                         # Neighbour tree.
  leaf_size: 32               # particles per tree leaf: the granularity at which a particle skips parts of its group's candidate list, and the gravity walk's direct-summation unit (docs/performance.md) (>= 1, <= 256)
  group_size: 256             # particles per SPH group: the topmost tree nodes with at most this many particles share one candidate-neighbour list (docs/performance.md) (>= 1, <= 4096)
  rebuild_fraction: 0.1       # full tree rebuild (Morton sort) once the particle updates since the last exceed this fraction of N; refresh the bounds in between (GADGET's TreeDomainUpdateFrequency); 0: rebuild every step (>= 0)

Gravity:                      # Self-gravity: tree (isolated boxes) or TreePM (periodic boxes); docs/gravity.md.
  enabled: false              # switch self-gravity on (needed for dark matter particles); TreePM in periodic boxes, the tree alone otherwise
  G: null                     # gravitational constant in internal units; null: from Units (43009.17 for kpc, 1e10 Msun, km/s) (> 0)
  softening_gas: 0.0          # Plummer-equivalent softening of gas (comoving in cosmological runs; spline support 2.8x) (>= 0)
  softening_dm: 0.0           # Plummer-equivalent softening of dark matter (type 1) and other collisionless types (>= 0)
  softening_stars: null       # Plummer-equivalent softening of star particles (type 4); null: the gas softening they are born with (>= 0)
  max_physical_softening_gas: null # cap on the physical gas softening (GADGET SofteningMaxPhys); null: none (> 0)
  max_physical_softening_dm: null # cap on the physical dark-matter softening; null: none (> 0)
  opening_angle: 0.5          # Barnes-Hut opening angle of the first force evaluation (> 0, < 2)
  err_tol_force_acc: 0.005    # GADGET relative opening criterion: open a node if G M l^2/r^4 > tol |a_old| (> 0)
  tree_walk: auto             # tree walk: grouped (one per leaf, vectorised interaction lists), per-particle, or auto (docs/gravity.md)
  pm_mesh: null               # PM mesh cells per side (periodic boxes); null: the power of two >= 2 N^(1/3) of the most numerous type (>= 8)
  r_split_cells: 1.25         # TreePM split scale r_s in mesh cells (Springel 2005) (> 0)
  r_cut_factor: 4.5           # tree force cut at r_cut_factor * r_s (> 0)
  output_accelerations: false # write GravAcceleration and Potential to snapshots

ExternalPotential:            # A fixed analytic potential added to self-gravity, e.g. the dark halo of an isolated galaxy (Hernquist 1990; Navarro, Frenk & White 1997); isolated, non-comoving runs with Gravity enabled. Internal units; docs/gravity.md.
  model: none                 # none, hernquist (Phi = -G M/(r + a)) or nfw (Navarro, Frenk & White 1997)
  mass: 0.0                   # Hernquist total mass or NFW M_200 (internal mass units) (>= 0)
  scale_radius: 0.0           # Hernquist a or NFW r_s (internal length units) (>= 0)
  concentration: 10.0         # NFW concentration c = r_200 / r_s (> 0)
  centre: [0.0, 0.0, 0.0]     # centre of the potential (internal length) (3 items)

Cosmology:                    # Comoving integration (GADGET conventions; docs/cosmology.md).
  enabled: false              # integrate in comoving coordinates with the scale factor as time
  Omega_m: 0.3                # matter density parameter today (>= 0)
  Omega_L: 0.7                # cosmological-constant density parameter today
  Omega_b: 0.045              # baryon density parameter (headers, cooling) (>= 0)
  Omega_r: 0.0                # radiation density parameter (0 as in GADGET-3) (>= 0)
  h: 0.7                      # H0 / (100 km/s/Mpc) (> 0)
  h_scaled_units: true        # lengths and masses in units / h (H0 = 0.1 internal)

Parallel:                     # Runs on several MPI ranks (``mpiexec -n N pesph run``; docs/mpi.md). Ignored on one rank.
  imbalance_threshold: 1.25   # repartition the domains when the measured load imbalance (max / mean over ranks of the busy seconds since the last decomposition) exceeds this (>= 1)
  check_every_n_steps: 16     # steps between imbalance checks (each check is one allgather of a few numbers) (>= 1)
  memory_cap: 1.5             # no domain holds more than this many times the mean particle number, whatever the work balance (>= 1)
  halo_margin: 1.5            # ghosts are imported within this many times the largest predicted kernel support H of a domain's active gas (>= 1)
  num_files_per_snapshot: null # files per snapshot (GADGET's NumFilesPerSnapshot, snapshot_NNNN.K.hdf5); null: one per rank; 1: a single file (>= 1)
  pm_mesh: auto               # the TreePM mesh across ranks: slabs (each rank holds 1/N of it, pesph.parallel.pm_slabs), whole (every rank holds the whole mesh, summed over the ranks: faster for small meshes) or auto (slabs once the whole mesh would take more than 2 GiB per rank, n > 340); slabs need at least 2 mesh planes per rank, else the whole mesh is used

Runtime:                      # Execution settings.
  threads: 0                  # OpenMP threads; 0 for the OpenMP default (the CLI --threads overrides it) (>= 0)

Cooling:                      # Radiative cooling and photoheating (pesph.cooling; docs/cooling.md).
  enabled: false              # apply radiative cooling and photoheating in the run
  redshift: 0.0               # redshift of the UVB and CMB for non-cosmological runs (fixed during the run) (>= 0)
  metallicity: 0.0            # metal mass fraction Z of every gas particle (>= 0, < 1)
  uvb: hm12                   # UV background: hm12, hm01 (derived from the HM01 spectrum), fg09 or none
  metals: none                # metal-line cooling: none, cie, photoionised or wiersma09 (also accepted: photoionized)
  cie_table: sd93             # table for metals: cie: sd93 (Sutherland & Dopita 1993) or wiersma09 (z_collis)
  temperature_floor: 10.0     # minimum gas temperature [K] enforced by the cooling update (>= 10, < 1e+09)
  uvb_above_zmax: zero        # UVB above the table's last redshift: zero (reionisation) or constant
  reionisation_redshift: null # switch the UVB off above this redshift; null: table end (>= 0)
  tables_path: null           # directory replacing the shipped cooling tables; null: shipped data
  photoionised_table: null    # CLOUDY metal table (grackle layout) for photoionised; null: HM12
  wiersma09_path: null        # directory of Wiersma et al. 2009 z_*.hdf5 tables (metals: wiersma09)
  cooling_timestep: null      # time-step limit factor f: dt <= f t_cool; null: no limit (> 0)
  helium_mass_fraction: 0.24  # primordial helium mass fraction Y (X_H = 1 - Y) (>= 0, < 0.5)
  T_cmb0: 2.7255              # present-day CMB temperature [K] (Compton cooling) (>= 0)

LifecycleTest:                # Random conversion and spawning of star particles (a test of the particle lifecycle).
  enabled: false              # switch the module on
  convert_probability: 0.01   # probability per active gas particle and step of becoming a star (>= 0, <= 1)
  spawn_probability: 0.02     # probability per active gas particle and step of spawning a star (>= 0, <= 1)
  spawn_fraction: 0.5         # mass fraction of the parent a spawned star takes (> 0, < 1)
  seed: 1                     # seed of the hash that draws the events (>= 0)

StarFormation:                # Springel & Hernquist (2003) two-phase ISM and stochastic star formation.
  enabled: false              # form stars in a two-phase ISM (Springel & Hernquist 2003)
  density_threshold_nH: 0.0   # physical hydrogen number density threshold [cm^-3]; 0 derives it from the model parameters (SH03 eq. 23, ~0.13) (>= 0)
  t0_star_Gyr: 2.1            # star-formation time-scale t_0* at the threshold [Gyr] (SH03 §5, Kennicutt 1998 normalisation) (> 0)
  beta: 0.1                   # mass fraction of massive stars (SNII) in the energy budget of the two-phase model, SH03 beta (0.1 gives n_H,th = 0.13) (> 0, < 1)
  recycled_fraction: 0.18     # mass fraction of the stars formed returned at once to the gas (Huang et al. 2019 §4.1, Chabrier IMF) (>= 0, < 1)
  A0: 1000.0                  # cloud evaporation efficiency A_0 at the threshold (SH03) (> 0)
  T_SN: 100000000.0           # supernova temperature T_SN [K]: energy per unit mass given to the hot phase (SH03) (> 0)
  T_c: 1000.0                 # temperature of the cold clouds T_c [K] (SH03) (> 0)
  generations: 2              # star particles each gas particle can form, N_gen (SH03 §3.2) (>= 1)
  overdensity_min: 57.7       # comoving runs: minimum density in units of the mean baryon density for star formation (>= 0)
  seed: 1                     # seed of the hash that draws the star-formation events (>= 0)

Winds:                        # Galactic winds (Huang et al. 2019 §4.1): ezw, vzw, constant or none.
  model: none                 # wind model: ezw (Huang et al. 2019 eqs. 24-26), vzw (Oppenheimer & Dave 2006), constant (Springel & Hernquist 2003) or none
  sigma0_kms: 150.0           # mass-loading normalisation sigma_0 [km/s]: eta = sigma_0/sigma (Oppenheimer & Dave 2008) (> 0)
  sigma_break_kms: 75.0       # ezw: below this sigma eta = (sigma_0/sigma)(sigma_break/sigma) (energy-driven) [km/s] (> 0)
  fL_sun_min: 1.05            # smallest luminosity factor f_L at solar metallicity (drawn uniformly per launch; Oppenheimer & Dave 2006) (> 1)
  fL_sun_max: 2.0             # largest luminosity factor f_L at solar metallicity (> 1)
  eta: 2.0                    # constant model: mass-loading factor (Springel & Hernquist 2003) (> 0)
  v_wind_kms: 484.0           # constant model: wind speed [km/s] (Springel & Hernquist 2003) (> 0)
  decouple_time_yr: 19500000000.0 # maximal decoupling time times v_w/(km/s) [yr] (Huang et al. 2019: 1.95e10 yr, 20 kpc) (> 0)
  recouple_density: 0.1       # recouple below this fraction of the star-formation density threshold (Huang et al. 2019) (> 0, < 1)
  linking_b: 0.04             # FoF linking length in units of the mean dark-matter separation (Huang et al. 2019 §4.1; >= 1 links a uniform box into one group) (> 0, < 1)
  linking_length: 0.0         # FoF linking length in code length (comoving); 0 derives it from linking_b (needs dark matter in a periodic box) (>= 0)
  fof_interval: 0             # steps between on-the-fly FoF galaxy finds; 0: every PM step (every step without a PM); the first step always (>= 0)
  seed: 2                     # seed of the hash that draws launches, f_L and kick signs (>= 0)

Tracking:                     # Thermal-history fields for the accretion analysis (Huang et al. 2019 §5.3).
  enabled: null               # record each gas particle's maximum past temperature and when it was reached (MaximumTemperature, MaximumTemperatureTime); null: on when Cooling is enabled
  skip_star_forming: true     # keep the maximum unchanged while a particle is star-forming (Huang et al. 2019 §5.3)
  accretion: null             # on-the-fly galaxy membership and accretion events (AccretionTime, AccretionCount, AccretionMaximumTemperature, InGalaxy; Huang et al. 2019 §5.3) at every FoF galaxy find; null: on in comoving runs with StarFormation and dark matter
  min_galaxy_gas_masses: 64.0 # an accreting FoF galaxy holds more than this gas + stellar mass, in initial mean gas particle masses (Huang et al. 2019 §5.3: M_gal > 64 m_gas) (>= 0)

Enrichment:                   # Chemical enrichment by SNII, SNIa and AGB stars (Oppenheimer & Davé 2008, H19 §4.1).
  enabled: false              # track H, He, C, O, Si, Fe and metals from SNII, SNIa and AGB stars (needs StarFormation)
  snii: true                  # SNII self-enrichment of star-forming gas at its SFR
  snia: true                  # SNIa: prompt (with the SFR) and delayed (from star particles), Scannapieco & Bildsten 2005
  agb: true                   # AGB mass and metal return from star particles
  snii_yields: nomoto06       # SNII ejecta table (Nomoto et al. 2006) (nomoto06)
  snia_yields: iwamoto99-w7   # SNIa ejecta table (Iwamoto et al. 1999 model) (iwamoto99-w7 | iwamoto99-w70 | iwamoto99-wdd1 | iwamoto99-wdd2 | iwamoto99-wdd3 | iwamoto99-cdd1 | iwamoto99-cdd2)
  agb_yields: karakas10       # AGB ejecta table (Karakas 2010) (karakas10)
  snii_min_mass: 10.0         # lowest initial mass ending as SNII [Msun] (H19 §4.1) (> 0)
  imf_min_mass: 0.1           # lower mass limit of the Chabrier (2003) IMF [Msun] (> 0)
  imf_max_mass: 100.0         # upper mass limit of the Chabrier (2003) IMF [Msun] (> 0)
  snia_rate_A: 4.4e-14        # delayed SNIa rate per unit initial stellar mass [SNe yr^-1 Msun^-1] (SB05 A) (>= 0)
  snia_prompt_B: 0.0026       # prompt SNIa per unit stellar mass formed [SNe Msun^-1] (SB05 B) (>= 0)
  n_ngb: 32                   # gas neighbours that receive a star particle's return (>= 1)
  return_interval_Myr: 5.0    # a star particle returns mass when active and aged by at least this since its last return [Myr] (>= 0)
  initial_metallicity: 0.0    # metal mass fraction Z of gas without IC metallicities (solar element ratios) (>= 0, < 1)
