"""The lateness of a real-time `ftismc serve` run, per controller sample, for `arm.command_ages`.

    python scripts/command_ages.py RUN/serve/serve.npz OUT.npy
    python scripts/command_ages.py RUN/sim/sim_robot.npz OUT.npy    # sim-robot --out's record

From sim_robot.npz (the lag of the command each tick applied) the ages reproduce the robot's
schedule exactly: the answer to status j "arrives" at the first tick that applied it (age
(wait - 1/2) h) and never if no tick did; the replayed run then applies the same command at
every tick as that run did.

serve.npz holds, per cycle, the sample's time t and its `age` (status stamped -> command
published, s). Sample k = round(t / h) gets that age; a sample serve never answered (a dropped
status) gets inf; the samples before the first cycle and after the last are not written (the
replay takes them as in time). Then `ftismc run ... --set '{arm: {command_delay: 1,
command_ages: OUT.npy}}'` replays that link in process (docs/robot.md).
"""

from __future__ import annotations

import argparse
import io
import sys

import numpy as np

from ftismc_drake.runs.io import atomic_write_bytes


def sample_ages(t: np.ndarray, age: np.ndarray, period: float) -> np.ndarray:
    """Ages per sample 0..K (the last cycle's sample), inf where no cycle answered."""
    k = np.rint(np.asarray(t) / period).astype(int)
    out = np.full(int(k.max()) + 1, np.inf)
    out[k] = age
    return out


def ages_from_lags(lag: np.ndarray, period: float) -> np.ndarray:
    """Ages that make `ReplayedCommandDelay` apply, at tick k, the command of status k - lag_k
    (lag -1: none yet); the applied statuses never go back, as the driver's newest never does."""
    lag = np.asarray(lag, dtype=int)
    applied = np.where(lag >= 0, np.arange(lag.size) - lag, -1)
    if np.any(np.diff(applied[applied >= 0]) < 0):
        raise SystemExit("command_ages.py: the lags apply an older status after a newer one")
    wait = np.full(lag.size, np.inf)
    for k, j in enumerate(applied):
        if j >= 0 and not np.isfinite(wait[j]):
            wait[j] = k - j
    return np.where(np.isfinite(wait), (wait - 0.5) * period, np.inf)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("serve_npz", help="serve --out's serve.npz, or sim-robot --out's sim_robot.npz")
    parser.add_argument("out")
    parser.add_argument("--period", type=float, default=1e-3, help="the controller's sample period, s")
    args = parser.parse_args(argv)
    data = np.load(args.serve_npz)
    ages = ages_from_lags(data["lag"], args.period) if "lag" in data else sample_ages(data["t"], data["age"], args.period)
    buffer = io.BytesIO()
    np.save(buffer, ages)
    atomic_write_bytes(args.out, buffer.getvalue())
    late = np.isfinite(ages) & (ages >= args.period)
    print(f"{ages.size} samples: {int(late.sum())} answered 1 ms or more after their status, "
          f"{int(np.isinf(ages).sum())} never -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
