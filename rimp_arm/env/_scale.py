"""Observation and reward of the learning environments scaled to order one (the raw figures
stay available: `scaled=False`, and `info["reward_raw"]`, `info["err_lsb"]`).

Scales, and why:

- the tracking error is given in units of the error at which an episode ends (tracking
  lost: 1/8 of a joint revolution, pi/4 rad of joint angle, `LOST_TRACKING_REV`; 2^bits / 8
  encoder counts: 512 on the 12-bit joint encoders of the hydraulic arm, 128 x the gear
  ratio on the 10-bit motor-shaft encoders of the electric one): while an episode runs,
  |error| < 1;
- joint angles in units of pi rad (the arms' joints turn less than half a revolution
  either way);
- time as the fraction of the episode's duration;
- the reward is 1 - the mean over joints of log2(1 + |e|) / log2(1 + bound), e the error
  in encoder counts at the new sampling instant, clipped to [0, 1]: 1 is perfect tracking,
  0 an error at the bound (or a non-finite reading). The errors that matter span three
  decades, from 1 count (the paper's figure of merit, within 1 LSB) to the bound; on a
  log scale each halving of the error is worth the same (1/9 on the hydraulic arm), where
  a squared error would rate every controller under about 50 counts alike (reward above
  0.99). Dying early forfeits the remaining steps' rewards (all >= 0), so ending an
  episode never pays.
"""

from __future__ import annotations

import math

import numpy as np

from rimp_arm.engine.results import LOST_TRACKING_REV

#: scaled observations are clipped to [-OBS_LIMIT, OBS_LIMIT] (a non-finite value, from a
#: diverged simulation, is given as 0): they stay in the observation space, and a live
#: episode never comes near it (errors below 1, angles below 1)
OBS_LIMIT = 10.0


def error_unit_rad(psi_scale: np.ndarray) -> np.ndarray:
    """The tracking-error unit of scaled observations, rad of psi per joint (3,): 1/8 of a
    joint revolution (times the gear ratio where psi is the motor-shaft angle)."""
    return LOST_TRACKING_REV * 2.0 * math.pi * np.asarray(psi_scale, dtype=float)


def bound_counts(encoder_bits: int, psi_scale: np.ndarray) -> np.ndarray:
    """The error at which tracking is lost, encoder counts per joint (3,)."""
    return LOST_TRACKING_REV * 2.0**encoder_bits * np.asarray(psi_scale, dtype=float)


def observation_size(preview: int) -> int:
    """Length of the flat scaled observation: angle (3), error (3 x (1 + preview)), time."""
    return 3 + 3 * (1 + preview) + 1


def observation_bounds(preview: int) -> tuple[np.ndarray, np.ndarray]:
    n = observation_size(preview)
    low, high = np.full(n, -OBS_LIMIT), np.full(n, OBS_LIMIT)
    low[-1], high[-1] = 0.0, 1.0
    return low, high


def scaled_observation(
    psi: np.ndarray,
    reference: np.ndarray,
    time_s: np.ndarray,
    psi_scale: np.ndarray,
    duration_s: float,
) -> np.ndarray:
    """(N, 3 + 3 (1 + preview) + 1) from the encoder readings psi (N, 3) (rad of psi), the
    reference samples r(t_k + i dt) (N, 3, 1 + preview) and t_k (N,) (s): [joint angle /
    pi (3), (r(t_k + i dt) - psi) / error unit (3 x (1 + preview), joint-major),
    t_k / duration]."""
    scale = np.asarray(psi_scale, dtype=float)
    n = psi.shape[0]
    angle = psi / scale / math.pi
    err = (reference - psi[:, :, None]) / error_unit_rad(scale)[None, :, None]
    out = np.concatenate(
        [angle, err.reshape(n, -1), (np.asarray(time_s, dtype=float) / duration_s)[:, None]],
        axis=1,
    )
    out = np.nan_to_num(out, nan=0.0, posinf=OBS_LIMIT, neginf=-OBS_LIMIT)
    np.clip(out[:, :-1], -OBS_LIMIT, OBS_LIMIT, out=out[:, :-1])
    np.clip(out[:, -1], 0.0, 1.0, out=out[:, -1])
    return out


def scaled_reward(err_lsb: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Rewards in [0, 1] (N,) from the errors in encoder counts (N, 3) (see the module)."""
    with np.errstate(invalid="ignore"):
        frac = np.log2(1.0 + np.abs(err_lsb)) / np.log2(1.0 + np.asarray(bound, dtype=float))
    frac = np.where(np.isfinite(frac), np.minimum(frac, 1.0), 1.0)
    return 1.0 - frac.mean(axis=-1)


def raw_reward(err_lsb: np.ndarray) -> np.ndarray:
    """Minus the sum of squared errors in encoder counts, (N,): the dm_env default."""
    return -np.sum(err_lsb**2, axis=-1)
