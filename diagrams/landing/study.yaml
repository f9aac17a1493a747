# The landing study's sweep: one condition's landings, a Monte Carlo over seeds alone (each
# landing's own seed draws its start offset, collective step, remnant, wave train, quiescent
# start and turbulence). `rastflow report landing` runs it once per condition, with the
# condition's scenario and seed 1000 * condition (6b: 6200, 6c: 6300), into OUT/<condition>/.
# On its own it runs condition 1:
#   rastflow sweep diagrams/landing/study.yaml -o out/landing_c1
version: 1
diagram: landing.yaml
scenario: scenarios/c1.yaml
design: random
samples: 100
seed: 1000
metrics:
  x_td: {final: deck.x_td, unit: m}
  y_td: {final: deck.y_td, unit: m}
  landed: {final: deck.landed}
  t_td: {final: deck.t_td, unit: s}
  sink_td: {final: deck.sink_td, unit: m/s}
  step_frac: {final: pilot.step_frac}
  moment_pct: {metric: cable_moment_pct}
  moment_pct_1m: {metric: cable_moment_pct, above: 1 m}
  fluct_moment_pct: {metric: tension_moment_pct}
  tension_dev: {metric: descent_tension_deviation, unit: lbf}
  tension_dev_1m: {metric: descent_tension_deviation, above: 1 m, unit: lbf}
