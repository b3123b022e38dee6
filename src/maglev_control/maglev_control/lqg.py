"""The model-based law (``control_law: lqg``): per axis a Kalman estimate, state feedback with
the disturbance estimate cancelled, shaped references with model-inverse feedforward
(docs/physics.md s. 6.5; the gains come from ``lqg_design``).

Every cycle, for each axis j, on the controller's state record ``cs`` (compiled, inside the
controller's one cycle):

1. ``observe``: the Kalman filter's measurement update with the sample's pose (the raw
   per-sample solve, ``cs.pose``): S = P^-_qq + R, L = P^- H' / S, x^+ = x^- + L nu with
   nu = q_meas - q^-, P^+ = (I - L H) P^- (I - L H)' + L R L' (Joseph's form); the
   innovations' exponentially weighted mean of nu^2 / S. The estimate q^ (``cs.estimate``) is
   published on ``pose/estimate``. The filter runs under either law (so that a switch finds it
   converged).
2. The process noise in use (``lqg_design``): *move* while the axis's reference moves and
   for ``dwell_s`` after; else *load* for ``dwell_s`` after the innovations' mean was last
   beyond ``innovation_bound`` (a load, a model error: the model no longer explains the
   sensors); *hold* otherwise. Entering move or load, the covariance is raised to that
   filter's steady state (the gains jump up at once); back in hold, it decays under the hold
   noise (the gains come down as the measurements accumulate, so no estimate is handed over
   with the quick filter's noise). How long the mean has been beyond the bound without a break
   is kept (the node's WARN).
3. ``control``: the reference state at the sample and the model-inverse effort of the
   reference, u_m(t) = (q_r'' + a1 q_r' + a0 q_r) / b0, as its mean over the next period w_r
   (the effort now in flight acts over it) and over the one after, w_r' (the command computed
   now acts over that; means by Simpson's rule); the command c = c_ff - K (x^+ - [q_r, v_r,
   w_r, 0]) with c_ff = (w_r' - a w_r) / (1 - a) (a: the amplifiers' pole); the effort is the
   hover feed-forward plus c.
4. ``predict``: after the allocation, with the efforts it applied: x^- = F x^+ + G (u - ff),
   P^- = F P^+ F' + Q.

References: the levitate and land sequences' minimum-jerk profile (``shaping.smoothstep_state``);
in holding, a set-point step of an axis starts a move (``shaping.quintic``, planned in Python
on the event, from the reference's present state) one period after the step, the first sample
whose command can act on it.

``ModelBasedLaw`` writes the design into the record and runs the events: start at lift-off,
the switch from the other law, a retune, a move. No rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from maglev_control import lqg_design, shaping
from maglev_control.lqg_design import Design, LqgConfig
from maglev_description.machine import DEFAULT, Machine

#: Columns of ``cs.lqg_par`` (per axis): the model's a1, a0, b0.
A1, A0, B0 = range(3)
#: Indices of ``cs.lqg_glob``: the amplifiers' pole, dwell_s, innovation_bound,
#: innovation_window_s.
AMP, DWELL, BOUND, WINDOW = range(4)
#: Columns of ``cs.lqg_st`` (per axis): the innovations' mean, the time the move and the load
#: filter have left [s], the time the mean has been beyond the bound [s], the filter in use
#: (lqg_design.HOLD, MOVE or LOAD), whether a move runs, its time [s] and duration [s], then
#: its six coefficients.
STAT, MOVE_LEFT, LOAD_LEFT, HIGH, FILTER, MOVING, MOVE_T, MOVE_DUR = range(8)
COEF = 8  # .. COEF + 5
N_ST = COEF + 6


@njit(cache=True)
def rest(cs, usable):
    """On the stops (idle): the estimate is the measured pose, at rest, no disturbance."""
    for j in range(6):
        if usable:
            for n in range(4):
                cs.kf_prior[j, n] = 0.0
                cs.kf_post[j, n] = 0.0
            cs.kf_prior[j, 0] = cs.pose[j]
            cs.kf_post[j, 0] = cs.pose[j]
            cs.estimate[j] = cs.pose[j]
        cs.kf_cov[j] = cs.kf_hold_cov[j]
        cs.lqg_st[j, STAT] = 0.0
        cs.lqg_st[j, HIGH] = 0.0


@njit(cache=True)
def _update(x, p, post, cov, y, r):
    """The measurement update of one axis (step 1): x, p the prior, into post, cov; returns
    (nu, S)."""
    s = p[0, 0] + r
    nu = y - x[0]
    gain = np.empty(4)
    for n in range(4):
        gain[n] = p[n, 0] / s
        post[n] = x[n] + gain[n] * nu
    for a in range(4):  # Joseph's form: (I - L H) P (I - L H)' + L R L'
        for b in range(4):
            cov[a, b] = (p[a, b] - gain[a] * p[0, b] - p[a, 0] * gain[b]
                         + gain[a] * gain[b] * s)
    return nu, s


@njit(cache=True)
def observe(cs, usable, sequence, dt):
    """Steps 1 and 2 of the module docstring for every axis; ``sequence``: the levitate or land
    reference runs (every axis moves)."""
    lam = math.exp(-dt / cs.lqg_glob[WINDOW])
    bound = cs.lqg_glob[BOUND]
    for j in range(6):
        st = cs.lqg_st[j]
        if usable:
            nu, s = _update(cs.kf_prior[j], cs.kf_cov[j], cs.kf_post[j], cs.kf_cov_post[j],
                            cs.pose[j], cs.kf_r[j])
            st[STAT] = lam * st[STAT] + (1.0 - lam) * nu * nu / s
        else:
            cs.kf_post[j] = cs.kf_prior[j]
            cs.kf_cov_post[j] = cs.kf_cov[j]
        cs.estimate[j] = cs.kf_post[j, 0]
        if st[STAT] > bound:
            st[LOAD_LEFT] = cs.lqg_glob[DWELL]
            st[HIGH] += dt
        else:
            st[HIGH] = 0.0
        if sequence or st[MOVING] != 0.0:
            st[MOVE_LEFT] = cs.lqg_glob[DWELL]
        if st[MOVE_LEFT] > 0.0:
            which = 1  # lqg_design.MOVE
        elif st[LOAD_LEFT] > 0.0:
            which = 2  # lqg_design.LOAD
        else:
            which = 0
        st[MOVE_LEFT] -= dt
        st[LOAD_LEFT] -= dt
        if which != 0 and which != int(st[FILTER]):  # that filter's steady covariance
            cs.kf_cov_post[j] = cs.kf_enter_cov[which, j]
        st[FILTER] = which


@njit(cache=True)
def advance_moves(cs, dt):
    """Holding: each axis's move advances by dt and sets its reference; a move that reached
    its end stops."""
    for j in range(6):
        st = cs.lqg_st[j]
        if st[MOVING] == 0.0:
            continue
        st[MOVE_T] += dt
        cs.reference[j] = shaping.evaluate(st[COEF:COEF + 6], st[MOVE_DUR], st[MOVE_T])[0]
        if st[MOVE_T] >= st[MOVE_DUR]:
            st[MOVING] = 0.0


@njit(cache=True)
def _reference_at(st, q_from, q_to, q_ref, sequence, seq_t, seq_dur, ahead):
    """The reference state (q, v, a) of an axis ``ahead`` seconds after this sample: its
    sequence's (from q_from to q_to) while one runs, else its move's (its row ``st`` of
    ``cs.lqg_st``), else at rest at q_ref. (Arrays and numbers, not the record: a call that
    takes the record counts the references of all its arrays.)"""
    if sequence:
        return shaping.smoothstep_state(q_from, q_to, seq_dur, seq_t + ahead)
    if st[MOVING] != 0.0:
        return shaping.evaluate(st[COEF:COEF + 6], st[MOVE_DUR], st[MOVE_T] + ahead)
    return q_ref, 0.0, 0.0


@njit(cache=True)
def _period_effort(st, q_from, q_to, q_ref, sequence, seq_t, seq_dur, a1, a0, b0, start, dt):
    """The mean of the model-inverse effort (q'' + a1 q' + a0 q) / b0 of the reference over the
    period from ``start`` (Simpson's rule: the zero-order hold of a smooth effort)."""
    acc = 0.0
    for w, off in ((1.0, 0.0), (4.0, 0.5 * dt), (1.0, dt)):
        q, v, a = _reference_at(st, q_from, q_to, q_ref, sequence, seq_t, seq_dur, start + off)
        acc += w * (a + a1 * v + a0 * q) / b0
    return acc / 6.0


@njit(cache=True)
def control(cs, sequence, seq_t, seq_dur, dt):
    """Step 3 of the module docstring: the six efforts (into cs.efforts)."""
    amp = cs.lqg_glob[AMP]
    for j in range(6):
        st, qf, qt, qr = cs.lqg_st[j], cs.seq_from[j], cs.seq_to[j], cs.reference[j]
        a1, a0, b0 = cs.lqg_par[j, A1], cs.lqg_par[j, A0], cs.lqg_par[j, B0]
        q0, v0, _ = _reference_at(st, qf, qt, qr, sequence, seq_t, seq_dur, 0.0)
        w_r = _period_effort(st, qf, qt, qr, sequence, seq_t, seq_dur, a1, a0, b0, 0.0, dt)
        c = (_period_effort(st, qf, qt, qr, sequence, seq_t, seq_dur, a1, a0, b0, dt, dt)
             - amp * w_r) / (1.0 - amp)
        x = cs.kf_post[j]
        k = cs.fb_gain[j]
        c -= k[0] * (x[0] - q0) + k[1] * (x[1] - v0) + k[2] * (x[2] - w_r) + k[3] * x[3]
        cs.efforts[j] = cs.ff[j] + c


@njit(cache=True)
def predict(cs):
    """Step 4: the filter's prior for the next sample from the efforts applied, and its
    covariance under the process noise in use."""
    fp = np.empty((4, 4))
    for j in range(6):
        u = cs.applied[j] - cs.ff[j]
        f, post, cov = cs.kf_f[j], cs.kf_post[j], cs.kf_cov_post[j]
        which = int(cs.lqg_st[j, FILTER])
        for n in range(4):
            acc = cs.kf_g[j, n] * u
            for m in range(4):
                acc += f[n, m] * post[m]
            cs.kf_prior[j, n] = acc
        for a in range(4):
            for b in range(4):
                acc = 0.0
                for m in range(4):
                    acc += f[a, m] * cov[m, b]
                fp[a, b] = acc
        for a in range(4):
            for b in range(a, 4):
                acc = cs.kf_q[which, j, a, b]
                for m in range(4):
                    acc += fp[a, m] * f[b, m]
                cs.kf_cov[j, a, b] = acc
                cs.kf_cov[j, b, a] = acc


def state_arrays() -> dict:
    """The law's arrays of the controller's state record, zero (``ModelBasedLaw`` fills the
    design's)."""
    return dict(kf_f=np.zeros((6, 4, 4)), kf_g=np.zeros((6, 4)), kf_q=np.zeros((3, 6, 4, 4)),
                kf_r=np.ones(6), kf_enter_cov=np.zeros((3, 6, 4, 4)),
                kf_hold_cov=np.zeros((6, 4, 4)),
                fb_gain=np.zeros((6, 4)), lqg_par=np.ones((6, 3)),
                lqg_glob=np.array([0.0, 0.05, 9.0, 0.005]), kf_prior=np.zeros((6, 4)),
                kf_cov=np.zeros((6, 4, 4)), kf_post=np.zeros((6, 4)),
                kf_cov_post=np.zeros((6, 4, 4)), estimate=np.zeros(6),
                lqg_st=np.zeros((6, N_ST)))


class ModelBasedLaw:
    """The law's design written into the record ``cs`` and its events (module docstring).
    ``current_limit_a`` and ``trim_current_a`` size the moves' headroom."""

    def __init__(self, cs, config: LqgConfig, dt: float, current_limit_a: float,
                 trim_current_a: float, machine: Machine = DEFAULT) -> None:
        self.cs = cs
        self.dt = float(dt)
        self.machine = machine
        self.up, self.down = shaping.effort_headroom(current_limit_a, trim_current_a)
        self.design: Design = lqg_design.design(config, self.dt, machine)
        self._write(self.design)

    @property
    def config(self) -> LqgConfig:
        return self.design.config

    def _write(self, d: Design) -> None:
        cs = self.cs
        for j, ax in enumerate(d.axes):
            cs.kf_f[j] = ax.f
            cs.kf_g[j] = ax.g
            cs.fb_gain[j] = ax.k
            for w, flt in enumerate(ax.filters):
                cs.kf_q[w, j] = flt.process_noise
                cs.kf_enter_cov[w, j] = flt.posterior
            cs.kf_r[j] = ax.r
            cs.kf_hold_cov[j] = ax.filters[lqg_design.HOLD].prior
            cs.lqg_par[j] = (ax.model.a1, ax.model.a0, ax.model.b0)
        c = d.config
        cs.lqg_glob[:] = (d.amp, c.dwell_s, c.innovation_bound, c.innovation_window_s)

    def command_from_prior(self, sequence: bool = False, seq_t: float = 0.0,
                           seq_dur: float = 1.0) -> np.ndarray:
        """The efforts the next cycle commands if its sample holds no surprise (the estimate
        is the filter's prior): the law's own cycle (``advance_moves``, ``control``) on a copy
        of the record. ``sequence``, ``seq_t``, ``seq_dur``: a levitate or land reference runs,
        at seq_t [s] of seq_dur after this cycle's advance."""
        cs = type(self.cs)(*(a.copy() for a in self.cs))
        cs.kf_post[:] = cs.kf_prior
        if not sequence:
            advance_moves(cs, self.dt)
        control(cs, sequence, seq_t, seq_dur, self.dt)
        return cs.efforts.copy()

    def match(self, efforts: np.ndarray, **reference) -> None:
        """Set the disturbance estimates so that the command from the prior equals
        ``efforts`` (bumpless: the switch from the other law, a retune); ``reference``: as
        ``command_from_prior``'s."""
        cs = self.cs
        gap = self.command_from_prior(**reference) - np.asarray(efforts, dtype=float)
        cs.kf_prior[:, 3] += gap / cs.fb_gain[:, 3]
        cs.kf_post[:, 3] = cs.kf_prior[:, 3]

    def take_over(self, setpoint: np.ndarray, efforts: np.ndarray) -> None:
        """The switch from the other law while holding: on every axis a move from the state the
        filter estimates (its prior: where the body is and how fast it goes) to ``setpoint``,
        then ``match(efforts)``. Without the move the feedback would see the other law's
        transient as an error and the match would need a disturbance of that size."""
        cs = self.cs
        for j in range(6):
            st = cs.lqg_st[j]
            q0, v0 = float(cs.kf_prior[j, 0]), float(cs.kf_prior[j, 1])
            st[MOVING] = 0.0
            cs.reference[j] = q0
            self._plan_axis(j, q0, v0, 0.0, float(setpoint[j]))
        self.match(efforts)

    def retune(self, config: LqgConfig, **reference) -> None:
        """New gains from ``config``, bumplessly (the command from the prior is kept);
        ``reference``: as ``command_from_prior``'s."""
        before = self.command_from_prior(**reference)
        self.design = lqg_design.design(config, self.dt, self.machine)
        self._write(self.design)
        self.match(before, **reference)

    def start(self, pose: np.ndarray) -> None:
        """Lift-off from ``pose`` (the body on its stops): at rest there, the effort in flight
        the model's equilibrium at that pose, no disturbance, no move; the innovations' mean
        cleared."""
        cs = self.cs
        cs.kf_prior[:] = 0.0
        cs.kf_prior[:, 0] = pose
        cs.kf_prior[:, 2] = cs.lqg_par[:, A0] * np.asarray(pose) / cs.lqg_par[:, B0]
        cs.kf_post[:] = cs.kf_prior
        for j, ax in enumerate(self.design.axes):  # a lift-off: the reference moves
            cs.kf_cov[j] = ax.filters[lqg_design.MOVE].prior
        cs.kf_cov_post[:] = cs.kf_cov
        cs.lqg_st[:] = 0.0
        cs.lqg_st[:, FILTER] = lqg_design.MOVE

    def stop_moves(self) -> None:
        """Every move ends where it is (a landing, a switch to the other law)."""
        self.cs.lqg_st[:, MOVING] = 0.0

    def plan(self, setpoint: np.ndarray) -> None:
        """A move on every axis whose set-point differs from its reference's target: from the
        reference's present state to ``setpoint`` (docstring of ``shaping``)."""
        cs = self.cs
        for j in range(6):
            st = cs.lqg_st[j]
            if st[MOVING]:
                q0, v0, a0 = shaping.evaluate(st[COEF:COEF + 6], st[MOVE_DUR], st[MOVE_T])
                end = float(shaping.evaluate(st[COEF:COEF + 6], st[MOVE_DUR],
                                             st[MOVE_DUR])[0])
            else:
                q0, v0, a0 = float(cs.reference[j]), 0.0, 0.0
                end = q0
            if float(setpoint[j]) != end:
                self._plan_axis(j, q0, v0, a0, float(setpoint[j]))

    def _plan_axis(self, j: int, q0: float, v0: float, a0: float, q1: float) -> None:
        """Axis j moves from (q0, v0, a0) to rest at q1, from the next sample on; nothing to do
        if it rests there already."""
        st = self.cs.lqg_st[j]
        if q0 == q1 and v0 == 0.0 and a0 == 0.0:
            return
        m = self.design.axes[j].model
        c = self.config
        dur = shaping.move_duration(q1 - q0, q1, m, float(min(self.up[j], self.down[j])),
                                    c.current_fraction, c.min_move_s)
        st[COEF:COEF + 6] = shaping.quintic(q0, v0, a0, q1, dur)
        st[MOVE_DUR] = dur
        # at the next sample tau = -dt: the command computed then acts from tau = 0 on
        st[MOVE_T] = -2.0 * self.dt
        st[MOVING] = 1.0

    @property
    def filters_in_use(self) -> np.ndarray:
        """Per axis, the filter in use (lqg_design.HOLD, MOVE or LOAD)."""
        return self.cs.lqg_st[:, FILTER].astype(int)

    @property
    def innovation_high_s(self) -> np.ndarray:
        """Per axis, how long the innovations' mean has been beyond the bound [s]."""
        return self.cs.lqg_st[:, HIGH].copy()
