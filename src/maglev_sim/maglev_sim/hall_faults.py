"""Injected Hall-sensor faults: what a failing sensor chain publishes instead of its output
(issue "faults"; the plant's ``fault.hall.<sensor>`` parameters, docs/interface.md).

Per sensor one mode:

- ``stuck``: the output frozen at its last healthy value (a hung ADC, a stuck buffer);
- ``dead``: the output at the + rail (a broken sensor or cable: the amplifier saturates);
- ``noisy``: the chain's noise 10 times larger (a loose ground, interference), still clipped
  at the rails;
- ``jump``: a step of +0.5 V on the output (a shifted offset).

A fault's extra noise comes from a generator of its own (seeded from the plant's seed), so a run
draws the chain's noise exactly as it would without the fault, and the same seed and the same
fault times give the same samples. Pure: arrays in, arrays out; the state is ``HallFaults``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

MODES = ("none", "stuck", "dead", "noisy", "jump")
NONE, STUCK, DEAD, NOISY, JUMP = range(len(MODES))
#: ``jump``: the step on the output [V].
JUMP_V = 0.5
#: ``noisy``: the factor on the chain's noise sigma.
NOISY_FACTOR = 10.0
#: The offset added to the plant's seed for the faults' own generator.
SEED_OFFSET = 0x5EED


def extra_sigma(sigma_v: float, chain_noise: bool) -> float:
    """The noise a ``noisy`` sensor adds [V] so that its output's noise is NOISY_FACTOR times the
    chain's sigma: on top of the chain's own noise (independent: variances add), or all of it
    when the plant runs without noise."""
    return (math.sqrt(NOISY_FACTOR ** 2 - 1.0) if chain_noise else NOISY_FACTOR) * sigma_v


def apply(volts: np.ndarray, modes: np.ndarray, held: np.ndarray, extra: np.ndarray,
          rail_v: float, noise_v: float) -> np.ndarray:
    """The published outputs [V] for the healthy outputs ``volts``: per sensor ``modes[i]``
    (NONE ... JUMP); ``held`` the last healthy outputs (``stuck``); ``extra`` standard normal
    draws, scaled by ``noise_v`` (``noisy``); outputs clipped at +-``rail_v``. A new array."""
    out = np.array(volts, dtype=float)
    for i, m in enumerate(modes):
        if m == STUCK:
            out[i] = held[i]
        elif m == DEAD:
            out[i] = rail_v
        elif m == NOISY:
            out[i] = min(max(out[i] + noise_v * extra[i], -rail_v), rail_v)
        elif m == JUMP:
            out[i] = min(max(out[i] + JUMP_V, -rail_v), rail_v)
    return out


class HallFaults:
    """The injected faults of ``n`` sensors and their state: ``set(i, mode)``, then
    ``publish(volts)`` per sample; ``modes`` is read-only outside ``set``."""

    def __init__(self, names: Sequence[str], rail_v: float, sigma_v: float, seed: int,
                 chain_noise: bool = True) -> None:
        self.names = tuple(names)
        n = len(self.names)
        self.modes = np.zeros(n, dtype=np.int64)
        self._active = False  # any mode set: kept by ``set``, read every sample
        self.held = np.zeros(n)
        self.rail_v = float(rail_v)
        self.noise_v = extra_sigma(float(sigma_v), chain_noise)
        self._rng = np.random.default_rng(int(seed) + SEED_OFFSET)
        self._seen = False

    @property
    def active(self) -> bool:
        return self._active

    def set(self, name: str, mode: str) -> None:
        """Sensor ``name`` fails as ``mode`` from the next sample on (``none``: healthy again);
        ValueError naming what is allowed."""
        if name not in self.names:
            raise ValueError(f"sensor {name!r} is invalid: allowed one of {self.names}")
        if mode not in MODES:
            raise ValueError(f"fault mode {mode!r} is invalid: allowed one of {MODES}")
        self.modes[self.names.index(name)] = MODES.index(mode)
        self._active = bool(self.modes.any())

    def describe(self) -> str:
        return ", ".join(f"{n} {MODES[m]}" for n, m in zip(self.names, self.modes) if m) or "none"

    def publish(self, volts: np.ndarray) -> np.ndarray:
        """The outputs to publish for the healthy ``volts`` of this sample."""
        if not self._seen:  # a sensor stuck from the start holds its first output
            self.held[:] = volts
            self._seen = True
        if not self.active:
            self.held[:] = volts
            return volts
        healthy = self.modes != STUCK
        extra = (self._rng.standard_normal(len(volts)) if (self.modes == NOISY).any()
                 else np.zeros(len(volts)))
        out = apply(volts, self.modes, self.held, extra, self.rail_v, self.noise_v)
        self.held[healthy] = np.asarray(volts)[healthy]
        return out
