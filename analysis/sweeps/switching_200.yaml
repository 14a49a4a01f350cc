# 200 short runs of the proposed FTISMC+BSP on the paper's scenario: the switching gain rho and
# the human push drawn at random, for the sign function and its saturation boundary layer.
#   ftismc sweep --spec analysis/sweeps/switching_200.yaml --out results/sweeps/switching_200.csv
# Runs are 2 s (the paper's are 30 s) with the push moved to 0.5-1.9 s so it acts within them.
controllers: [ftismc_bsp]
duration: 2.0                       # s
set: ["human: {t_on: 0.5, t_off: 1.9, ramp: 0.2}"]
grid:
  gains.switching.kind: [sign, saturation]
random:
  gains.switching.rho: uniform(10, 80)      # m/s^2; the paper's scenario uses 40
  human.amplitudes[0]: uniform(0, 3)        # N (the push peaks at twice this)
  human.amplitudes[1]: uniform(-3, 3)       # N
samples: 100
seed: 0
