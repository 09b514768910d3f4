"""The live control loop behind the tracker and admittance nodes, with no ROS in it.

``LiveLoop`` keeps the latest inputs with their arrival times, and on each
``tick(now)`` either steps the controller or holds the last command:

* stale or missing input (no joint states, forces or reference for longer than
  ``staleness_timeout_s``): hold the last published command, report the change
  once, resume when every input is fresh again;
* an optional per-finger force cap (``LiveLoopConfig``): a finger whose measured force, or
  its prediction ``force + cap_lookahead_steps x this tick's rise``, exceeds its cap backs its
  flexion joints off by ``cap_backoff_rad + cap_backoff_gain_rad_per_n x excess`` per tick; above
  ``cap_hold_fraction`` of the cap it may not close further; with ``cap_max_lead_rad`` no flexion
  command leads its observed joint by more than that (a position servo's push, and the impact of a
  fast-closing finger, grow with that lead) and with ``cap_contact_step_rad`` none closes by more
  than that per tick, for every finger or (``cap_lead_above_n``) those in contact; the force
  reference is clamped to the cap; with ``cap_anti_windup`` the controller continues from the
  command the loop sent, not from its own;
* every command is clipped to the joint limits and to ``max_step_rad`` from the
  previous command;
* ``revise(now)`` (with ``revisable``): step again in place of the last stepping tick, from the
  controller state and command before it, with the newest inputs. A reference that arrives after
  this control period's step then reaches the command the robot applies next, and the controller
  still takes one step per period.

Times are seconds on any monotonic clock the caller uses (ROS time in nodes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.controllers.base import Controller, Observation, Reference
from reforce_core.hand import HandSpec
from reforce_core.step_bound import DEFAULT_MAX_STEP_RAD


def _require_number(name: str, value, what: str, positive: bool = False, optional: bool = False) -> None:
    """Refuse (ValueError naming ``name``) a setting that is not a finite number >= 0 (> 0 with ``positive``);
    None passes when ``optional``."""
    if value is None and optional:
        return
    if not (value is not None and np.isfinite(value) and (value > 0 if positive else value >= 0)):
        raise ValueError(f"{name} must be {what}, got {value}")


@dataclass(frozen=True)
class LiveLoopConfig:
    """staleness_timeout_s (s); max_step_rad (rad per tick); revisable: keep the state before each step
    so that ``LiveLoop.revise`` can redo it (the controller must provide ``get_state`` / ``set_state``).

    The force cap (all off with ``force_cap_n=None``; flexion joints only, closing = increasing angle):

    * force_cap_n: one cap for every finger or one per finger (N).
    * cap_lookahead_steps (ticks, >= 0): the cap acts on the predicted force
      ``F + cap_lookahead_steps * max(F - F_previous_tick, 0)`` (measured forces, N), so a finger
      whose force rises fast stops before it reaches the cap; 0: on the measured force alone.
    * cap_lookahead_from_n (N, > 0, or None: every rise): the look-ahead counts the rise only of a
      finger whose previous reading was above this, one already in contact. A rise from nothing is a
      touch, not a ramp: predicted two ticks on, a re-touch at 1 N reads as 3 N, the back-off lifts the
      pad off, the finger re-closes (the controller's deficit, the stall limit's allowance) and touches
      again at 1 N, a period-2 cycle between the cap and the re-close (the tongs' thumb, seed 0 trial 81:
      0 / 1 N on alternate ticks for ten ticks, docs/act.md, session 30).
    * cap_backoff_rad (rad per tick, >= 0) and cap_backoff_gain_rad_per_n (rad per N, >= 0): while a
      finger's predicted force is over its cap, its flexion joints back off by
      ``cap_backoff_rad + cap_backoff_gain_rad_per_n * (predicted - cap)`` per tick.
    * cap_backoff_from_observed: back off from the lower of the last command and the observed joints
      (the position servo's lag behind a fast-closing command otherwise keeps pressing after the cap
      trips).
    * cap_backoff_max_lag_rad (rad, > 0, or None: no limit): while a finger is over its cap, none of its
      flexion commands (the controller's or the back-off's) goes more than this below its observed joint:
      its servo still pulls it open, but no harder than this lag. A finger that does not follow its
      opening command is held by the object, and pulling it harder only wedges it (the cup, seed 0, trial
      74: the side of the index's distal link lay on the shifted cup and went from 0.38 to 1.29 N while
      its command fell 0.16 rad behind its joints; with a 0.03 rad limit it stayed under 0.73 N).
    * cap_hold_fraction (0, 1]: while a finger's predicted force is above this fraction of its cap (and
      not over it), its flexion joints may not close further (1.0: no hold band, the back-off alone).
      Without a band a controller that keeps pushing re-closes a finger as soon as it dips under the
      cap, at up to max_step_rad per tick, against the back-off: a limit cycle over the cap.
    * cap_max_lead_rad (rad, > 0, or None: no limit): no flexion command may exceed its observed
      joint by more than this. A position servo presses a finger on a contact with a torque that grows
      with that lead, and a finger that closes fast (large lead) hits with a force spike the measured
      force sees only after it happened; this bounds both, at the price of slower closing.
    * cap_lead_above_n (N, >= 0, or None): the lead gate: the lead limit and the contact step hold
      only for fingers whose measured force or (clamped) force reference is above this (in contact, or
      expected to be), so free fingers close at full speed; None: every finger always. In contact it
      also stops the limit cycle of a controller whose own command ran ahead while the cap held the
      finger: released, it would re-close by up to max_step_rad in one tick.
    * cap_contact_step_rad (rad per tick, > 0, or None: max_step_rad): the largest closing step of a
      flexion command of a finger under the lead gate (every finger without cap_lead_above_n). A
      servo's push on a contact changes with its command at once, so a finger released by the cap
      that re-closes by a large step presses its force back over the cap in one tick.
    * cap_lead_hold_s (s, >= 0): a finger stays lead-limited this long after its force (or force
      reference) was last above cap_lead_above_n: a contact that breaks for a moment (a lift, a slip)
      is not re-made at full speed.
    * cap_lead_whole_hand: one finger in contact lead-limits every finger (the others are about to
      touch the same object).
    * cap_anti_windup: with a force cap, when the cap (or the step bound, or the joint limits) changed
      the controller's command, the controller continues from the command sent
      (``Controller.continue_from``) instead of from its own: a tracker that accumulates its command
      otherwise runs on behind the cap, and the finger jumps to that command when the cap lets go
      (integrator wind-up).
    * cap_stall_lead_rad (rad, > 0, or None: off): the stall limit. A finger is *stalled* when every one of
      its flexion joints moved at most cap_stall_speed_rad (rad per tick, >= 0) since the last stepping
      tick, its fingertip reads under cap_stall_below_n (N, >= 0) and its (clamped) force reference is
      under cap_stall_ref_below_n (N, > 0, or None: any). Something other than its fingertip pad blocks
      it (a link pressed on the object), and the lead its position servo builds against that block turns
      into fingertip force on the first sample when the block slides onto the pad (the tongs: a ring
      finger's link pressed on one arm with 0.26 rad of lead touched the other arm at 3.7 N). A stalled
      finger's flexion commands may lead its observed joints by at most this.
    """

    staleness_timeout_s: float = 0.25
    max_step_rad: float = DEFAULT_MAX_STEP_RAD
    force_cap_n: tuple[float, ...] | float | None = None
    cap_backoff_rad: float = 0.01
    cap_hold_fraction: float = 1.0
    cap_backoff_from_observed: bool = False
    cap_backoff_max_lag_rad: float | None = None
    cap_lookahead_steps: float = 0.0
    cap_lookahead_from_n: float | None = None
    cap_backoff_gain_rad_per_n: float = 0.0
    cap_max_lead_rad: float | None = None
    cap_lead_above_n: float | None = None
    cap_contact_step_rad: float | None = None
    cap_lead_hold_s: float = 0.0
    cap_lead_whole_hand: bool = False
    cap_anti_windup: bool = False
    cap_stall_lead_rad: float | None = None
    cap_stall_speed_rad: float = 0.005
    cap_stall_below_n: float = 0.1
    cap_stall_ref_below_n: float | None = None
    revisable: bool = False

    def __post_init__(self):
        if not self.staleness_timeout_s > 0:
            raise ValueError(f"staleness_timeout_s must be positive, got {self.staleness_timeout_s}")
        if not self.max_step_rad > 0:
            raise ValueError(f"max_step_rad must be positive, got {self.max_step_rad}")
        if not self.cap_backoff_rad >= 0:
            raise ValueError(f"cap_backoff_rad must be non-negative (rad per tick), got {self.cap_backoff_rad}")
        _require_number("cap_lookahead_steps", self.cap_lookahead_steps, "a non-negative number of ticks")
        _require_number("cap_lookahead_from_n", self.cap_lookahead_from_n, "positive Newtons or None (every rise)",
                        positive=True, optional=True)
        _require_number("cap_backoff_gain_rad_per_n", self.cap_backoff_gain_rad_per_n, "non-negative (rad per N)")
        _require_number("cap_backoff_max_lag_rad", self.cap_backoff_max_lag_rad, "positive (rad) or None for no limit",
                        positive=True, optional=True)
        _require_number("cap_max_lead_rad", self.cap_max_lead_rad, "positive (rad) or None for no limit",
                        positive=True, optional=True)
        _require_number("cap_lead_above_n", self.cap_lead_above_n, "non-negative Newtons or None (every finger)",
                        optional=True)
        _require_number("cap_contact_step_rad", self.cap_contact_step_rad, "positive (rad per tick) or None",
                        positive=True, optional=True)
        _require_number("cap_lead_hold_s", self.cap_lead_hold_s, "non-negative seconds")
        _require_number("cap_stall_lead_rad", self.cap_stall_lead_rad, "positive (rad) or None (off)",
                        positive=True, optional=True)
        _require_number("cap_stall_speed_rad", self.cap_stall_speed_rad, "non-negative (rad per tick)")
        _require_number("cap_stall_below_n", self.cap_stall_below_n, "non-negative Newtons")
        _require_number("cap_stall_ref_below_n", self.cap_stall_ref_below_n, "positive Newtons or None (any)",
                        positive=True, optional=True)
        if not 0.0 < self.cap_hold_fraction <= 1.0:
            raise ValueError(f"cap_hold_fraction must be in (0, 1], got {self.cap_hold_fraction}")
        caps = np.atleast_1d(np.asarray(self.force_cap_n if self.force_cap_n is not None else [], dtype=float))
        if np.any(~np.isfinite(caps)) or np.any(caps <= 0):
            raise ValueError(f"force_cap_n must be positive Newtons, got {self.force_cap_n}")

    def describe_cap(self) -> str:
        """The force cap and its settings in words (for logs): "none" without a cap."""
        if self.force_cap_n is None:
            return "none"
        lookahead = f"look-ahead {self.cap_lookahead_steps:g} ticks" + (
            "" if self.cap_lookahead_from_n is None else f" (rises from above {self.cap_lookahead_from_n:g} N)")
        parts = [f"hold band from {self.cap_hold_fraction:g} of it", lookahead,
                 f"back-off {self.cap_backoff_rad:g} rad + {self.cap_backoff_gain_rad_per_n:g} rad/N"
                 + (" from the observed joints" if self.cap_backoff_from_observed else "")]
        if self.cap_backoff_max_lag_rad is not None:
            parts.append(f"at most {self.cap_backoff_max_lag_rad:g} rad behind the observed joints")
        if self.cap_max_lead_rad is not None:
            parts.append(f"lead limit {self.cap_max_lead_rad:g} rad")
        if self.cap_contact_step_rad is not None:
            parts.append(f"contact step {self.cap_contact_step_rad:g} rad")
        if self.cap_lead_above_n is not None:
            parts.append(f"for fingers above {self.cap_lead_above_n:g} N (held {self.cap_lead_hold_s:g} s"
                         + (", whole hand)" if self.cap_lead_whole_hand else ")"))
        if self.cap_anti_windup:
            parts.append("anti-windup")
        if self.cap_stall_lead_rad is not None:
            ref = "" if self.cap_stall_ref_below_n is None else f", F* under {self.cap_stall_ref_below_n:g} N"
            parts.append(f"stall lead limit {self.cap_stall_lead_rad:g} rad (still within "
                         f"{self.cap_stall_speed_rad:g} rad per tick, fingertip under {self.cap_stall_below_n:g} N{ref})")
        return f"{self.force_cap_n} N ({', '.join(parts)})"

    def caps(self, n_fingers: int) -> np.ndarray | None:
        if self.force_cap_n is None:
            return None
        caps = np.atleast_1d(np.asarray(self.force_cap_n, dtype=float))
        if caps.size == 1:
            return np.full(n_fingers, float(caps[0]))
        if caps.size != n_fingers:
            raise ValueError(f"force_cap_n needs 1 or {n_fingers} values, got {caps.size}")
        return caps


@dataclass(frozen=True)
class TickResult:
    """q_cmd: the command to publish (None before the first observation); holding: True when the
    loop holds its last command; reason: why it holds (empty when running); changed: the state
    changed on this tick (say so once); capped: fingers backed off by the force cap."""

    q_cmd: np.ndarray | None
    holding: bool
    reason: str
    changed: bool
    capped: tuple[str, ...] = ()


class LiveLoop:
    """A controller behind input freshness, a force cap and command bounds."""

    INPUTS = ("joint_states", "fingertip_force", "reference_joints", "reference_force")

    def __init__(self, controller: Controller, spec: HandSpec, config: LiveLoopConfig = LiveLoopConfig()):
        self.controller = controller
        self.spec = spec
        self.config = config
        self._caps = config.caps(spec.n_fingers)
        self._flexion = spec.flexion_mask          # [J] bool
        self._joint_finger = spec.joint_finger     # [J] finger index of each joint
        self._values: dict[str, np.ndarray] = {}
        self._arrival: dict[str, float] = {}
        self._last_cmd: np.ndarray | None = None
        self._holding = True
        self._reason = "waiting for inputs"
        self._started = False
        # (controller state, last command, previous force, previous observed joints, last touch times) before the
        # last step
        self._before_step: tuple | None = None
        self._previous_force: np.ndarray | None = None   # measured force (N) of the last stepping tick
        self._previous_q_obs: np.ndarray | None = None   # observed joints (rad) of the last stepping tick
        self._last_touch_s = np.full(spec.n_fingers, -np.inf)   # when each finger's force last gated its lead (s)
        if config.revisable:
            controller.get_state()   # refuse a controller that cannot restore its state now

    # ---------------------------------------------------------------- inputs
    def update(self, which: str, value: np.ndarray, arrival_s: float) -> None:
        """Store a validated input (``which`` in INPUTS) that arrived at ``arrival_s``."""
        if which not in self.INPUTS:
            raise KeyError(f"unknown input '{which}'; inputs: {', '.join(self.INPUTS)}")
        self._values[which] = np.asarray(value, dtype=float).copy()
        self._arrival[which] = float(arrival_s)

    def _stale_inputs(self, now_s: float) -> list[str]:
        return [name for name in self.INPUTS
                if name not in self._arrival or now_s - self._arrival[name] > self.config.staleness_timeout_s]

    # ------------------------------------------------------------------ tick
    def tick(self, now_s: float) -> TickResult:
        """One control step at ``now_s`` (s): the controller's command, or the held one."""
        stale = self._stale_inputs(now_s)
        if stale:
            missing = [n for n in stale if n not in self._arrival]
            reason = ("no " + ", ".join(missing) + " received yet") if missing else \
                ("stale " + ", ".join(stale) + f" (older than {self.config.staleness_timeout_s:.3g} s)")
            changed = not self._holding
            self._holding, self._reason = True, reason
            self._before_step = None
            return TickResult(None if self._last_cmd is None else self._last_cmd.copy(), True, reason, changed)
        return self._step(now_s)

    def revise(self, now_s: float) -> TickResult | None:
        """Redo the last tick with the newest inputs, from the state before it (``revisable`` only).

        None (nothing changed) when the last tick held or an input is stale now."""
        if not self.config.revisable:
            raise RuntimeError("LiveLoopConfig(revisable=True) is needed for revise()")
        if self._before_step is None or self._holding or self._stale_inputs(now_s):
            return None
        state, last_cmd, previous_force, previous_q_obs, last_touch_s = self._before_step
        self.controller.set_state(state)
        self._last_cmd = last_cmd.copy()
        self._previous_force = None if previous_force is None else previous_force.copy()
        self._previous_q_obs = None if previous_q_obs is None else previous_q_obs.copy()
        self._last_touch_s = last_touch_s.copy()
        return self._step(now_s)

    def predicted_force(self, force: np.ndarray) -> np.ndarray:
        """[F] N: the force the cap acts on, ``force + cap_lookahead_steps * max(rise, 0)`` with the rise
        since the last stepping tick (zero on the first, and with cap_lookahead_from_n for a finger whose last
        reading was not above it)."""
        if self._previous_force is None or self.config.cap_lookahead_steps == 0:
            return force.copy()
        rise = np.maximum(force - self._previous_force, 0.0)
        if self.config.cap_lookahead_from_n is not None:       # only fingers already in contact
            rise = np.where(self._previous_force > self.config.cap_lookahead_from_n, rise, 0.0)
        return force + self.config.cap_lookahead_steps * rise

    def _step(self, now_s: float) -> TickResult:
        q_obs = self._values["joint_states"]
        force = self._values["fingertip_force"]
        q_ref = self._values["reference_joints"]
        force_ref = self._values["reference_force"].copy()
        over = np.zeros(self.spec.n_fingers, dtype=bool)
        near = over
        if self._caps is not None:
            predicted = self.predicted_force(force)
            over = predicted > self._caps
            near = (predicted > self.config.cap_hold_fraction * self._caps) & ~over
            force_ref = np.minimum(force_ref, self._caps)
        if not self._started:
            self.controller.reset(q_obs)
            self._last_cmd = self.spec.clip(q_obs.copy())
            self._started = True
        if self.config.revisable:
            self._before_step = (self.controller.get_state(), self._last_cmd.copy(),
                                 None if self._previous_force is None else self._previous_force.copy(),
                                 None if self._previous_q_obs is None else self._previous_q_obs.copy(),
                                 self._last_touch_s.copy())
        stalled = self._stalled(q_obs, force, force_ref)
        self._previous_force = force.copy()
        self._previous_q_obs = q_obs.copy()
        q_cmd = np.asarray(self.controller.step(Observation(q_obs, force, now_s), Reference(q_ref, force_ref)),
                           dtype=float)
        anti_windup = self.config.cap_anti_windup and self._caps is not None
        controller_cmd = q_cmd.copy() if anti_windup else None
        if self._caps is not None:
            q_cmd = self._apply_cap(q_cmd, q_obs, self._lead_limited(now_s, force, force_ref), predicted, over, near,
                                    stalled)
        step = self.config.max_step_rad
        q_cmd = self.spec.clip(np.clip(q_cmd, self._last_cmd - step, self._last_cmd + step))
        if anti_windup and not np.array_equal(q_cmd, controller_cmd):
            self.controller.continue_from(q_cmd)
        changed = self._holding
        self._holding, self._reason = False, ""
        self._last_cmd = q_cmd
        capped = tuple(self.spec.finger_names[i] for i in np.flatnonzero(over))
        return TickResult(q_cmd.copy(), False, "", changed, capped)

    def _lead_limited(self, now_s: float, force: np.ndarray, force_ref: np.ndarray) -> np.ndarray:
        """[F] bool: the fingers whose flexion commands the lead limit bounds this tick (all without a gate)."""
        config = self.config
        if config.cap_max_lead_rad is None and config.cap_contact_step_rad is None:
            return np.zeros(self.spec.n_fingers, dtype=bool)
        if config.cap_lead_above_n is None:
            return np.ones(self.spec.n_fingers, dtype=bool)
        touching = np.maximum(force, force_ref) > config.cap_lead_above_n
        self._last_touch_s[touching] = now_s
        limited = now_s - self._last_touch_s <= config.cap_lead_hold_s
        if config.cap_lead_whole_hand and limited.any():
            limited[:] = True
        return limited

    def _stalled(self, q_obs: np.ndarray, force: np.ndarray, force_ref: np.ndarray) -> np.ndarray:
        """[F] bool: the fingers the stall limit bounds this tick (none without it or on the first tick): every
        flexion joint moved at most cap_stall_speed_rad since the last stepping tick, the fingertip (N) is under
        cap_stall_below_n and the clamped force reference (N) under cap_stall_ref_below_n."""
        config = self.config
        stalled = np.zeros(self.spec.n_fingers, dtype=bool)
        if config.cap_stall_lead_rad is None or self._caps is None or self._previous_q_obs is None:
            return stalled
        flex = self._flexion
        moved = np.zeros(self.spec.n_fingers)
        np.maximum.at(moved, self._joint_finger[flex], np.abs(q_obs - self._previous_q_obs)[flex])
        stalled = (moved <= config.cap_stall_speed_rad) & (force < config.cap_stall_below_n)
        if config.cap_stall_ref_below_n is not None:
            stalled &= force_ref < config.cap_stall_ref_below_n
        return stalled

    def _apply_cap(self, q_cmd: np.ndarray, q_obs: np.ndarray, lead_limited: np.ndarray,
                   predicted: np.ndarray, over: np.ndarray, near: np.ndarray, stalled: np.ndarray) -> np.ndarray:
        """The controller's command [J] (rad) with the force cap's limits on the flexion joints: back-off
        of the fingers ``over`` (no deeper than cap_backoff_max_lag_rad behind the observed joints), no closing
        for those ``near`` the cap, the lead limit and contact step for those ``lead_limited``, the stall limit
        for those ``stalled``."""
        flex, finger_of, config = self._flexion, self._joint_finger, self.config
        backing = flex & over[finger_of]
        if backing.any():
            start = np.minimum(self._last_cmd, q_obs) if config.cap_backoff_from_observed else self._last_cmd
            backoff = config.cap_backoff_rad + config.cap_backoff_gain_rad_per_n * (predicted - self._caps)[finger_of]
            q_cmd[backing] = np.minimum(q_cmd[backing], (start - backoff)[backing])
            if config.cap_backoff_max_lag_rad is not None:
                q_cmd[backing] = np.maximum(q_cmd[backing], (q_obs - config.cap_backoff_max_lag_rad)[backing])
        holding = flex & near[finger_of]
        q_cmd[holding] = np.minimum(q_cmd[holding], self._last_cmd[holding])
        if lead_limited.any():
            limited = flex & lead_limited[finger_of]
            if config.cap_max_lead_rad is not None:
                q_cmd[limited] = np.minimum(q_cmd[limited], q_obs[limited] + config.cap_max_lead_rad)
            if config.cap_contact_step_rad is not None:
                q_cmd[limited] = np.minimum(q_cmd[limited], self._last_cmd[limited] + config.cap_contact_step_rad)
        if stalled.any():
            blocked = flex & stalled[finger_of]
            q_cmd[blocked] = np.minimum(q_cmd[blocked], q_obs[blocked] + config.cap_stall_lead_rad)
        return q_cmd

    @property
    def holding(self) -> bool:
        return self._holding

    @property
    def last_command(self) -> np.ndarray | None:
        return None if self._last_cmd is None else self._last_cmd.copy()
