# The labelled extra: the legacy drive with its precharge and tension gain scheduled with
# the set point, physics.md section 7's best case and its 20 L design unit (0.6 m half
# stroke). Not a fielded design: a unit whose gas charge follows the set point needs a
# charging system; the baseline is legacy_pump_control.yaml (fixed precharge and gains).
version: 1
name: legacy_scheduled
description: Legacy HST with rope accumulator, precharge and tension gain scheduled with the set point (physics.md section 7).
variant_of: legacy_pump_control.yaml
set:
  accumulator_precharge: tension_set   # p_pre A_p = n F_set (physics.md section 7)
  gain_schedule: tension_set           # tension gain K_Fr / F_set (physics.md section 7)
  V_g: 20 L                            # physics.md section 7: design gas volume
  x_pmax: 0.6 m                        # physics.md section 7: half stroke, +-2.4 m of cable
