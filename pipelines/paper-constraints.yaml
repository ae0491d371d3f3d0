# Saveriano & Lee (URAI 2014), Sec. 3.1, Fig. 2: learning task constraints from three
# synthetic 2-D demonstrations that agree at the start and the end and vary in between.
schema: vil.pipeline
version: 1
name: paper-constraints
description: Fig. 2 - stiff where the demonstrations agree, compliant where they vary
ingest:
  sources: [examples/constraints-2d/*.csv]
  time_unit: s             # the CSV stamps are seconds (auto infers the same, with a note)
  units: mm
preprocess:
  differentiate: central
fit:
  method: seds-likelihood
  components: 3            # K = 3 as in the paper
  seed: 0
  # The three demonstrations end exactly at the same point, so across the path their
  # variance there is zero; a covariance floor of 1e-4 x the data's variance (a std of
  # about 1 % of their spread, ~0.2 mm) keeps the end component wide enough to own the
  # last part of every rollout (with 1e-6 it is 0.03 mm wide and the rollouts, which
  # arrive 0.2-0.5 mm off that line, stay with the wide middle component).
  reg_covar: 1.0e-4
  # the optimiser (trust-region Newton) stops on convergence: 47 iterations here, well
  # within its default max_iter of 500
stiffness:
  s_min: 50.0              # [N/m]
  s_max: 300.0             # [N/m]
  sigma_min: 1.0
  sigma_max: 4.0
  k0: 300.0                # [N/m]
  center: midpoint         # the symmetric reading of eq. 11 (the printed one jumps by 12 %)
  grid: 80
  tol: 0.1                 # [mm] rollout stops within 0.1 mm of the target
rollout:
  dt: 0.01                 # [s], as in the paper
  tol: 0.1                 # [mm]
  max_time: 60.0
evaluate:
  dt: 0.01
  tol: 0.1
  max_time: 60.0
