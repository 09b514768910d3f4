"""The reference envelope: a runtime safety layer that keeps the tracker's command near q* (not in the paper).

The learned tracker accumulates its own command. Left alone it can run far from the kinematic
reference q*: it lags q* by up to 0.4 rad while q* sweeps the fingers toward the object, then
catches up at its full update bound and reaches the object with a command 0.05-0.1 rad *past* q*,
which gives contact-onset spikes of 3-8 N against references under 1 N (docs/lab_notes.md,
"Reference envelope"). With nothing to regulate (no force wanted, none measured) it also drifts off
q*, so fingers that the demonstration barely touched with miss their contact.

The envelope acts on the residual r = q_cmd - q* of each finger's flexion joints (rad), after the
policy's update and before the joint limits, per control step (rules 1-6, 8, 9, 11 and 12), on the other
joints' residual (rule 7), and on the flexion command against the observed joints (rule 10):

1. lead: r may grow by at most ``lead_rate_rad`` per step above max(r_prev, 0). Going past the
   reference (to find a contact q* does not reach) stays possible, but slowly, like admittance's
   virtual mass-damper, so a deficit cannot wind the command up before the contact is felt.
2. lag: r may fall by at most ``lag_rate_rad`` per step below min(r_prev, 0), unless the finger's
   force is above its reference by more than ``excess_margin_n`` (then the policy backs off as
   fast as it wants). The command cannot fall far behind a moving q* and rush to catch up.
3. force direction: a finger more than ``deficit_margin_n`` under its reference may not open further
   from q* (its residual may not fall), and one more than ``excess_margin_n`` over it may not close
   further (its residual may not rise): the envelope never lets the command move against the force
   error.
4. free-space leak: while a finger's reference and measured force are both under ``free_space_n``
   (nothing to regulate), its residual decays by the fraction ``free_space_leak`` per step: the
   finger follows q*, as replay would.
5. closing-gain cap (``closing_gain_rad_per_n``, 0 = off): a finger's residual may rise by at most
   that gain times its force deficit max(F* - F, 0) per step, so the policy closes no faster than an
   integral force controller of that gain and not at all once the force has reached F*. The policy
   answers a force error with about twice the demonstrator's gain (``reforce tracker-gain``), which
   on stiff objects and delayed or noisy sensors overshoots F* during the hold; opening is not
   capped (backing off is the safe direction).
6. opening-gain cap (``opening_gain_rad_per_n``, 0 = off): a finger that has been in contact (measured
   force above ``free_space_n``) for ``opening_cap_after_steps`` consecutive steps is *holding*
   for the rest of the episode; while it touches and its reference is a firm grip (F* above
   ``opening_cap_above_n``), its flexion residual may fall by at most that gain
   times its force excess max(F - F*, 0) per step (not at all without an excess), whatever rule 2
   would allow. On a stiff contact (1-2 N per 0.01 rad) the policy's answer to an excess during the
   hold overshoots: the finger leaves the object, the deficit closes it again, and that chatter lets
   the object slip out (docs/lab_notes.md, "Chatter in the hold"). Opening in proportion to the
   excess is an integral force controller's answer; the contact onset (not yet holding), light
   grips, free fingers and fingers in a deficit are not affected. (Light grips are left out: with
   the ACT policy's paper-cup reference, capping them raised ReForce's E_F from 0.067 to 0.082 N on
   the tuning seed, and gated at 0.25 N the cap leaves that task as it was.)
7. non-flexion leak (``non_flexion_leak``, a fraction per step, 0-1): the joints that do not flex a
   finger (the thumb's swing in front of the palm, the index finger's spread) return to q* by this
   fraction of the policy's offset per step; 1 pins them to q*. The demonstrator regulates force
   with the flexion joints only, so these joints have no force to track, and the policy's small
   updates on them otherwise add up: 0.02-0.03 rad of thumb swing and index spread over a grasp,
   which moves the contacts and drops paper cups.

8. force ceiling (``force_ceiling_n``, 0 = off): a finger whose measured force is above that level may
   not close, and its flexion residual falls by at least ``ceiling_backoff_rad`` per step, whatever
   rules 1-7 would allow (the opening-gain cap and the no-opening-in-a-deficit rule included), until
   its force is under the ceiling again. It is the hand's fingertip force limit, not a property of the
   reference: tracking a demonstration's F* exactly leaves a finger little room below the object's
   threshold, and in the hold the object's own motion (the support's release, the lift, another
   finger's contact) then adds 0.5-1 N to a finger that the opening-gain cap lets open only slowly
   (docs/lab_notes.md, "A force ceiling"). The demonstrator has the same reflex (at 0.8 x its
   object's threshold, which the tracker cannot know); the shipped 2.5 N sits under the rigid objects'
   3 N threshold, so set it from the task's safe force when the objects differ. With
   ``ceiling_lookahead_steps`` > 0 it also looks ahead: a finger whose force predicted that many steps on,
   F + ceiling_lookahead_steps * max(F - F_previous, 0) (F_previous: the last step's reading; no rise on an
   episode's first step), is above the ceiling may not close and backs off by at least
   ``ceiling_lookahead_backoff_rad`` per step. A fingertip sensor that reads the force 20-30 ms late (the
   evaluation's sensor perturbation) lets a finger that the object's motion loads in the hold go over the
   threshold before its measured force reaches the ceiling; a force rising 0.1-0.3 N a step says where it
   is going. The gentler back-off keeps the firm grips that a rigid sphere needs (docs/lab_notes.md, "A
   ceiling that looks ahead").

9. regrip (``regrip_rate_rad``, 0 = off): a finger that has touched (measured force above ``free_space_n``)
   for ``regrip_after_steps`` consecutive steps has gripped; when such a finger loses its contact (its
   force falls under ``free_space_n``, or under ``regrip_below_fraction`` of F*) while its reference still
   asks for force (F* above ``free_space_n``), its flexion residual rises toward 0 by ``regrip_rate_rad`` per
   step, never past q*. The tracker tracks the fingertip force, and in a grasp that the demonstration held
   partly with its phalanges it sits 0.01-0.03 rad open of q* at the tip's F*; when the object moves (the
   support's release, the lift) those contacts go, the tip loses its contact too, and the policy, with
   nothing measured, closes only slowly, so the object slides out. Closing back to the demonstration's pose,
   where replay and admittance hold it, catches many of those slips (docs/lab_notes.md, "Regrip"). The
   contact onset (not yet gripped) and free fingers are not affected.

10. yield (``yield_reference_below_n``, 0 = off): a finger whose reference wants no force (F* under that level)
   but which presses on something (its force above F* + ``excess_margin_n`` and above ``yield_above_n``) commands
   its flexion joints at most ``yield_lead_rad`` past their *observed* angles; with ``yield_before_grip`` only
   until it has gripped (rule 9's latch). The position servo lags the command by 0.05-0.2 rad while q* sweeps a
   finger closed, so a finger that meets an object the demonstration's did not (a kinematic offset, a moved
   object) keeps being driven by that lag after the touch, and the policy, which opens about 0.015 rad per
   step, takes several steps to take it back (docs/lab_notes.md, "Yield"). Bringing the command back to the
   joints removes the servo's push at once. It needs the observed joints (``q_observed``); without them
   it does nothing.

11. reach (``reach_after_steps``, 0 = off): a finger that has not gripped yet (rule 9's latch) and whose F* has
   asked for force (above ``free_space_n``) for that many consecutive steps without its force reaching
   ``free_space_n`` closes at the lead rate (its flexion residual rises by ``lead_rate_rad`` per step, as far
   as rule 1 allows), whatever the policy does. The tracker answers a force deficit with a joint update, but a
   finger with a light F* (a paper cup's 0.01-0.1 N) that sits a little open of an object it never touched
   sees almost no deficit and stays there, where admittance integrates the deficit past q* and touches
   (docs/lab_notes.md, "Reaching for a missed contact"). Waiting keeps it out of the approach, where the
   future-mean F* rises before the contact. With ``reach_settled_rad`` > 0 only the steps where q* has stopped
   closing count (no flexion joint of the finger closing more than that per step): a reference that is still
   on its way, such as an ACT reference slowed by act_node's approach limit, is not a missed contact, and
   reaching past it arrives at the object with the command far ahead of the servo (on the tongs, docs/act.md).
   With ``reach_max_rad`` > 0 the reach goes at most that far past q*.

12. approach (``approach_max_rad``, 0 = off): a finger that has not gripped yet (rule 9's latch) may not close its
   flexion joints further than that past q* (a residual already above it may not grow), until its F* has been above
   ``approach_wait_above_n`` for ``approach_for_steps`` consecutive steps without a touch (0: no limit on the
   wait). The future-mean F* asks for force some 5-15 steps before the demonstration's contact, and the policy
   answers that deficit by closing past q* at the lead rate; the finger then meets a stiff object 0.04-0.07 rad
   (flexion sum) past the pose that made the demonstration's force, with the servo 0.1-0.14 rad behind the command,
   and the first sample in contact reads 3-5 N (docs/lab_notes.md, "An approach that stays on q*"). The wait lets
   a finger whose q* does not reach its object go past it, as the ACT tongs' fingers must: the reach (rule 11)
   and the policy's own lead take over after it. A light reference (the ACT paper cup's F* is often under 0.1 N)
   wants a low ``approach_wait_above_n``, or its fingers wait for good. Rules 9 and 11 run after this one.

13. release (``release_after_steps``, 0 = off): a finger whose F* has asked for force (above ``free_space_n``)
   at some point, has been under ``free_space_n`` for that many consecutive steps since, and still touches
   (its force above ``free_space_n``) commands its flexion joints at most ``release_lead_rad`` past their
   observed angles. When the reference lets go, q* often still sits inside the object (a shifted object, a
   joint offset), and the tracker backs off only as fast as the lag rate lets it: on the contact-timing shift
   set ReForce kept 3-6 times admittance's force error over the 0.2 s after F* fell and after it
   (docs/lab_notes.md, "Pressing after the release"). Bringing the command back to the joints removes the
   servo's push. A finger whose F* never asked is not affected: in the hold such fingers, touched by a
   shifted object, help hold it. Like rule 10 it needs ``q_observed``.

Last, the step bound: the enveloped command moves at most the tracker's own update bound (0.088 rad,
the paper's |Δq| bound) from the previous command per step, as the policy's own command does. The rules
above pull the command toward q* by whatever q* moved, so a reference that jumps (a retargeted human q*
moves up to 0.47 rad in one 10 ms step on the shipped human bag) would otherwise make the command jump
too; the live loop's command-step guard (``max_step_rad``, the same 0.088 rad) would then cut it on the
robot while an offline rollout applied it, and the graph and the offline translation would run
different commands. ``ReForceController`` passes the previous command and the bound.

A grip margin (``grip_margin``, a fraction) raises the force reference the policy tracks, where it is
above ``free_space_n``, to F* (1 + grip_margin): the usual safety factor of a grasp against slip (a
tracker that follows a marginal demonstration's force exactly drops what the demonstration only
just held). ``ReForceController`` applies it to F* before the policy and the envelope see it.

The policy keeps the whole range of the tracker's update inside the envelope; the envelope only
bounds how fast the command may leave the reference. A missing force reading (NaN) counts as 0 N,
as in the tracker. The shipped checkpoint carries the setting (``runtime_settings``), so that the
evaluation and ``tracker_node`` run the same controller. Units: rad, rad per control step, N.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from reforce_core.hand.spec import HandSpec


@dataclass(frozen=True)
class ReferenceEnvelopeConfig:
    """lead_rate_rad, lag_rate_rad (rad per control step): how fast a flexion command may move ahead
    of / behind q*; excess_margin_n (N): above F* + this margin a finger may open freely and may not
    close; deficit_margin_n (N): below F* - this margin a finger may not open; free_space_n (N): below
    it (reference and measurement) a finger is in free space; free_space_leak (fraction per step,
    0-1): how fast a free finger's residual returns to q*; grip_margin (fraction): F* above
    free_space_n is tracked as F* (1 + grip_margin); closing_gain_rad_per_n (rad per N per control
    step, 0 = no cap): the largest rise of a flexion residual per newton of force deficit;
    opening_gain_rad_per_n (rad per N per control step, 0 = no cap): for a holding finger in contact, the
    largest fall of a flexion residual per newton of force excess; opening_cap_after_steps (control
    steps): consecutive steps in contact (above free_space_n) after which a finger is holding;
    opening_cap_above_n (N): the cap applies only where F* is above this; non_flexion_leak (fraction
    per step, 0-1): how fast the non-flexion joints return to q* (1: pinned); force_ceiling_n (N, 0 = off):
    above this measured force a finger may not close and backs off by at least ceiling_backoff_rad (rad per
    control step); ceiling_lookahead_steps (control steps, 0 = off) and ceiling_lookahead_backoff_rad (rad per
    control step): a finger whose force extrapolated this many steps along its rise is above the ceiling may
    not close either, and backs off by at least that; regrip_rate_rad (rad per control step, 0 = off): how
    fast a gripped finger that lost its contact while F* asks for force closes back toward q*;
    regrip_after_steps (control steps): consecutive steps in contact after which a finger has gripped;
    regrip_below_fraction (0-1): a gripped finger under this fraction of its F* has lost its contact too (0: only under free_space_n); yield_reference_below_n (N, 0 = off):
    a finger whose F* is under this and whose force is above F* + excess_margin_n and above yield_above_n (N)
    commands its flexion joints at most yield_lead_rad (rad) past their observed angles; yield_before_grip
    (0 or 1): only until it has gripped (regrip_after_steps in contact); reach_after_steps (control steps,
    0 = off): a finger not yet gripped whose F* has asked for force that long without a touch closes at the lead
    rate; reach_settled_rad (rad per control step, 0 = every step counts): only steps where no flexion joint of
    its q* closes by more than this count; reach_max_rad (rad, 0 = no limit): the reach goes at most this far
    past q*; approach_max_rad (rad, 0 = off): before it has gripped, a finger's flexion residual may not rise above
    this; approach_for_steps (control steps, 0 = no limit): ... until F* has been above approach_wait_above_n (N)
    that long without a touch; release_after_steps (control steps, 0 = off): a finger whose F* asked for force
    once and has been under free_space_n that long since, still touching, commands its flexion joints at most
    release_lead_rad (rad) past their observed angles."""

    lead_rate_rad: float = 0.004
    lag_rate_rad: float = 0.004
    excess_margin_n: float = 0.3
    deficit_margin_n: float = 0.05
    free_space_n: float = 0.1
    free_space_leak: float = 0.1
    grip_margin: float = 0.0
    closing_gain_rad_per_n: float = 0.0
    opening_gain_rad_per_n: float = 0.0
    opening_cap_after_steps: float = 0.0
    opening_cap_above_n: float = 0.0
    non_flexion_leak: float = 0.0
    force_ceiling_n: float = 0.0
    ceiling_backoff_rad: float = 0.0
    regrip_rate_rad: float = 0.0
    regrip_after_steps: float = 0.0
    regrip_below_fraction: float = 0.0
    yield_reference_below_n: float = 0.0
    yield_lead_rad: float = 0.0
    yield_before_grip: float = 0.0
    yield_above_n: float = 0.0
    ceiling_lookahead_steps: float = 0.0
    ceiling_lookahead_backoff_rad: float = 0.0
    reach_after_steps: float = 0.0
    reach_settled_rad: float = 0.0
    reach_max_rad: float = 0.0
    approach_max_rad: float = 0.0
    approach_for_steps: float = 0.0
    approach_wait_above_n: float = 0.0
    release_after_steps: float = 0.0
    release_lead_rad: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"reference envelope {f.name} must be a finite number >= 0, got {value!r}")
        for name in ("non_flexion_leak", "free_space_leak", "regrip_below_fraction", "yield_before_grip"):  # fractions
            if getattr(self, name) > 1:
                raise ValueError(f"reference envelope {name} must be in [0, 1], got {getattr(self, name)}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> "ReferenceEnvelopeConfig | None":
        if data is None:
            return None
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown reference envelope field(s): {', '.join(sorted(unknown))}; "
                             f"known: {', '.join(sorted(known))}")
        return cls(**{k: float(v) for k, v in data.items()})


class ReferenceEnvelope:
    """``ReferenceEnvelopeConfig`` on batches of commands [B, J] (rad), with the previous residual per row."""

    def __init__(self, config: ReferenceEnvelopeConfig, spec: HandSpec):
        self.config = config
        self.spec = spec
        # [F, J]: the flexion joints of each finger; [J]: a flexion joint of some finger.
        self._flexion_of = np.zeros((spec.n_fingers, spec.n_joints), dtype=bool)
        for finger, joints in enumerate(spec.finger_joint_indices):
            for j in joints:
                self._flexion_of[finger, j] = bool(spec.flexion_mask[j])
        self._flexion = self._flexion_of.any(axis=0)
        self._flexion_of_float = self._flexion_of.astype(np.float64)   # [F, J] for per-joint force sums
        self._residual: np.ndarray | None = None

    def grip_reference(self, force_ref: np.ndarray) -> np.ndarray:
        """F* [..., F] (N) with the grip margin on the fingers whose reference is above ``free_space_n``."""
        force_ref = np.asarray(force_ref, dtype=np.float64)
        if not self.config.grip_margin:
            return force_ref
        return np.where(force_ref > self.config.free_space_n, force_ref * (1.0 + self.config.grip_margin),
                        force_ref)

    def reset(self, batch: int) -> None:
        """Start ``batch`` episodes with a zero residual (the command starts on the reference)."""
        self._residual = np.zeros((int(batch), self.spec.n_joints))
        self._contact_steps = np.zeros((int(batch), self.spec.n_fingers))   # consecutive steps in contact
        self._holding = np.zeros((int(batch), self.spec.n_fingers), dtype=bool)  # latched: held long enough
        self._gripped = np.zeros((int(batch), self.spec.n_fingers), dtype=bool)  # latched: touched long enough to regrip
        self._previous_force = np.full((int(batch), self.spec.n_fingers), np.nan)  # N, last step's reading
        self._asked_steps = np.zeros((int(batch), self.spec.n_fingers))   # consecutive steps F* asked, no touch
        self._previous_reference = np.full((int(batch), self.spec.n_joints), np.nan)  # rad, last step's q*
        self._waiting_steps = np.zeros((int(batch), self.spec.n_fingers))  # the same, every step, F* over rule 12's level
        self._released_steps = np.zeros((int(batch), self.spec.n_fingers))  # consecutive steps F* under free_space_n
        self._asked_once = np.zeros((int(batch), self.spec.n_fingers), dtype=bool)  # latched: F* asked for force

    def get_state(self) -> dict | None:
        """What ``apply`` carries from step to step, copies (None before ``reset``): the previous residual
        per row [B, J] (rad), each finger's consecutive steps in contact [B, F], whether the opening-gain
        cap holds it [B, F], whether it has gripped (rule 9) [B, F], its last force reading [B, F] (N, NaN
        before the first step; rule 8's look-ahead), its consecutive steps asked for force without a touch
        [B, F] (rule 11, counting only the steps where q* has stopped closing), the last reference q* [B, J]
        (rad, NaN before the first step; rule 11's gate) and its consecutive steps asked for force without a
        touch, every step counted, F* above ``approach_wait_above_n`` [B, F] (rule 12's wait), its consecutive steps
        with F* under ``free_space_n`` [B, F] and whether its F* ever asked for force [B, F] (rule 13)."""
        if self._residual is None:
            return None
        return {"residual": self._residual.copy(), "contact_steps": self._contact_steps.copy(),
                "holding": self._holding.copy(), "gripped": self._gripped.copy(),
                "previous_force": self._previous_force.copy(), "asked_steps": self._asked_steps.copy(),
                "previous_reference": self._previous_reference.copy(), "waiting_steps": self._waiting_steps.copy(),
                "released_steps": self._released_steps.copy(), "asked_once": self._asked_once.copy()}

    def set_state(self, state: dict) -> None:
        """Restore a state from ``get_state`` (the live loop's revise redoes a step from it)."""
        self._residual = np.array(state["residual"], dtype=np.float64)
        self._contact_steps = np.array(state["contact_steps"], dtype=np.float64)
        self._holding = np.array(state["holding"], dtype=bool)
        self._gripped = np.array(state["gripped"], dtype=bool)
        self._previous_force = np.array(state["previous_force"], dtype=np.float64)
        self._asked_steps = np.array(state["asked_steps"], dtype=np.float64)
        self._previous_reference = np.array(state["previous_reference"], dtype=np.float64)
        self._waiting_steps = np.array(state["waiting_steps"], dtype=np.float64)
        self._released_steps = np.array(state["released_steps"], dtype=np.float64)
        self._asked_once = np.array(state["asked_once"], dtype=bool)

    def apply(self, q_cmd: np.ndarray, q_ref: np.ndarray, force: np.ndarray, force_ref: np.ndarray,
              rows: np.ndarray | None = None, previous_command: np.ndarray | None = None,
              max_step_rad: float | None = None, q_observed: np.ndarray | None = None) -> np.ndarray:
        """The enveloped command [B', J] (rad, within the joint limits) for the policy's command ``q_cmd``
        [B', J], the reference q* [B', J] (rad), forces [B', F] (N, NaN = no reading) and F* [B', F] (N, the
        one the policy tracked: after ``grip_reference``);
        ``rows``: which of the ``reset`` rows these are (all when None); ``previous_command`` [B', J] (rad)
        and ``max_step_rad`` (rad): the step bound (the last rule), off when either is None; ``q_observed``
        [B', J] (rad): the measured joints, for rule 10 (off when None). Updates those rows' state
        (``get_state``). The rules run in the order below, one method each, on the flexion residual; the
        order matters where two bind the same joint (a later rule overrides an earlier one)."""
        if self._residual is None:
            raise RuntimeError("call reset(batch) before apply()")
        q_cmd = np.asarray(q_cmd, dtype=np.float64)
        step = self._begin_step(q_cmd, q_ref, force, force_ref, rows)
        limited = self._rate_and_direction(step, q_cmd - step.q_ref)              # rules 1-3 and 5
        limited = self._opening_cap(step, limited)                                 # rule 6
        limited = self._force_ceiling(step, limited)                               # rule 8
        limited = self._approach(step, limited)                                    # rule 12
        limited = self._regrip(step, limited)                                      # rule 9
        limited = self._reach(step, limited)                                       # rule 11
        limited = self._free_space_leak(step, limited)                             # rule 4
        other = step.q_ref + (1.0 - self.config.non_flexion_leak) * (q_cmd - step.q_ref)   # rule 7
        out = np.where(np.broadcast_to(self._flexion, q_cmd.shape), step.q_ref + limited, other)
        out = self._yield(step, out, q_observed)                                   # rule 10
        out = self._release(step, out, q_observed)                                 # rule 13
        if previous_command is not None and max_step_rad is not None:              # step bound
            previous_command = np.asarray(previous_command, dtype=np.float64)
            out = np.clip(out, previous_command - max_step_rad, previous_command + max_step_rad)
        out = self.spec.clip(out)
        self._store("_residual", rows, out - step.q_ref)
        return out

    def _begin_step(self, q_cmd: np.ndarray, q_ref: np.ndarray, force: np.ndarray, force_ref: np.ndarray,
                    rows: np.ndarray | None) -> "_Step":
        """This step's inputs and the per-finger states every rule reads, with the state advanced (counters,
        latches, the last force and reference)."""
        c = self.config
        q_ref = np.asarray(q_ref, dtype=np.float64)
        force = np.nan_to_num(np.asarray(force, dtype=np.float64), nan=0.0)
        force_ref = np.asarray(force_ref, dtype=np.float64)
        previous = self._rows_of("_residual", rows)
        if previous.shape != q_cmd.shape:
            raise ValueError(f"q_cmd has shape {q_cmd.shape}, the envelope holds {previous.shape}")
        touching = force > c.free_space_n                                            # [B', F]
        steps = self._count_steps("_contact_steps", rows, touching)
        holding = self._rows_of("_holding", rows) | (steps >= c.opening_cap_after_steps)
        gripped = self._rows_of("_gripped", rows) | (steps >= max(c.regrip_after_steps, 1))
        self._store("_holding", rows, holding)
        self._store("_gripped", rows, gripped)
        last_force = self._rows_of("_previous_force", rows)
        last_force = np.where(np.isnan(last_force), force, last_force)
        self._store("_previous_force", rows, force)
        last_reference = self._rows_of("_previous_reference", rows)
        last_reference = np.where(np.isnan(last_reference), q_ref, last_reference)
        self._store("_previous_reference", rows, q_ref.copy())                      # not the caller's buffer
        asking = (force_ref > c.free_space_n) & ~touching
        waiting = (force_ref > c.approach_wait_above_n) & ~touching                 # rule 12: q* not gated
        waiting_steps = self._count_steps("_waiting_steps", rows, waiting)
        if c.reach_settled_rad:                                  # rule 11 counts only while q* has stopped closing
            closing = q_ref - last_reference > c.reach_settled_rad                   # [B', J]
            asking &= ~(closing @ self._flexion_of.T)                                # any flexion joint of the finger
        asked_steps = self._count_steps("_asked_steps", rows, asking)
        released_steps = self._count_steps("_released_steps", rows, force_ref < c.free_space_n)
        asked_once = self._rows_of("_asked_once", rows) | (force_ref > c.free_space_n)
        self._store("_asked_once", rows, asked_once)
        return _Step(q_ref=q_ref, force=force, force_ref=force_ref, previous=previous,
                     ceiling=np.maximum(previous, 0.0) + c.lead_rate_rad,
                     over=force > force_ref + c.excess_margin_n, touching=touching, holding=holding,
                     gripped=gripped, last_force=last_force, waiting_steps=waiting_steps, asked_steps=asked_steps,
                     released_steps=released_steps, asked_once=asked_once)

    def _rate_and_direction(self, step: "_Step", residual: np.ndarray) -> np.ndarray:
        """Rules 1-3 (lead, lag, force direction) and 5 (closing-gain cap) on the flexion residual [B', J] (rad)."""
        c, previous = self.config, step.previous
        floor = np.minimum(previous, 0.0) - c.lag_rate_rad
        excess = step.over @ self._flexion_of                                        # [B', J]
        deficit = (step.force < step.force_ref - c.deficit_margin_n) @ self._flexion_of
        limited = np.minimum(residual, step.ceiling)
        limited = np.where(excess, limited, np.maximum(limited, floor))
        limited = np.where(deficit, np.maximum(limited, previous), limited)         # no opening in a deficit
        limited = np.where(excess, np.minimum(limited, previous), limited)          # no closing in an excess
        if c.closing_gain_rad_per_n:                                                 # closing-gain cap
            deficit_n = np.maximum(step.force_ref - step.force, 0.0) @ self._flexion_of_float     # [B', J]
            limited = np.minimum(limited, previous + c.closing_gain_rad_per_n * deficit_n)
        return limited

    def _opening_cap(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 6: a holding finger on a firm grip opens at most the opening gain times its excess per step."""
        c = self.config
        if not c.opening_gain_rad_per_n:
            return limited
        capped = step.touching & step.holding & (step.force_ref > c.opening_cap_above_n)   # a firm grip to hold
        excess_n = (np.maximum(step.force - step.force_ref, 0.0) * capped) @ self._flexion_of_float
        opening_floor = step.previous - c.opening_gain_rad_per_n * excess_n
        return np.where(capped @ self._flexion_of, np.maximum(limited, opening_floor), limited)

    def _force_ceiling(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 8: above the ceiling (measured, or predicted along the rise) a finger may not close and backs off."""
        c = self.config
        if not c.force_ceiling_n:
            return limited
        above = (step.force > c.force_ceiling_n) @ self._flexion_of
        limited = np.where(above, np.minimum(limited, step.previous - c.ceiling_backoff_rad), limited)
        if c.ceiling_lookahead_steps:
            predicted = step.force + c.ceiling_lookahead_steps * np.maximum(step.force - step.last_force, 0.0)
            rising = (predicted > c.force_ceiling_n) @ self._flexion_of
            limited = np.where(rising, np.minimum(limited, step.previous - c.ceiling_lookahead_backoff_rad), limited)
        return limited

    def _approach(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 12: a finger not yet gripped stays within approach_max_rad past q* until its wait is over."""
        c = self.config
        if not c.approach_max_rad:
            return limited
        approaching = ~step.gripped
        if c.approach_for_steps:
            approaching &= step.waiting_steps < c.approach_for_steps
        return np.where(approaching @ self._flexion_of,
                        np.minimum(limited, np.maximum(step.previous, c.approach_max_rad)), limited)

    def _regrip(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 9: a gripped finger that lost its contact while F* asks closes back toward q* (never past it)."""
        c = self.config
        if not c.regrip_rate_rad:
            return limited
        gone = ~step.touching | (step.force < c.regrip_below_fraction * step.force_ref)
        lost = (step.gripped & gone & (step.force_ref > c.free_space_n)) @ self._flexion_of
        toward = np.minimum(np.maximum(limited, step.previous + c.regrip_rate_rad), np.maximum(limited, 0.0))
        return np.where(lost, toward, limited)

    def _reach(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 11: a finger never gripped whose F* asked long enough without a touch closes at the lead rate."""
        c = self.config
        if not c.reach_after_steps:
            return limited
        reach = (~step.gripped & (step.asked_steps >= c.reach_after_steps)) @ self._flexion_of
        reached = np.minimum(step.previous + c.lead_rate_rad, step.ceiling)
        if c.reach_max_rad:
            reached = np.minimum(reached, np.maximum(step.previous, c.reach_max_rad))
        return np.where(reach, np.maximum(limited, reached), limited)

    def _free_space_leak(self, step: "_Step", limited: np.ndarray) -> np.ndarray:
        """Rule 4: with nothing to regulate (F* and force under free_space_n) the residual decays toward q*."""
        c = self.config
        free = ((step.force_ref < c.free_space_n) & (step.force < c.free_space_n)) @ self._flexion_of
        return np.where(free, (1.0 - c.free_space_leak) * limited, limited)

    def _yield(self, step: "_Step", out: np.ndarray, q_observed: np.ndarray | None) -> np.ndarray:
        """Rule 10: a finger pressing where its F* wants no force commands at most yield_lead_rad past its
        observed joints (flexion joints only; needs ``q_observed``)."""
        c = self.config
        if not c.yield_reference_below_n or q_observed is None:
            return out
        unwanted = (step.force_ref < c.yield_reference_below_n) & step.over & (step.force > c.yield_above_n)
        if c.yield_before_grip:
            unwanted &= ~step.gripped
        return self._bound_by_observed(out, unwanted, q_observed, c.yield_lead_rad)

    def _release(self, step: "_Step", out: np.ndarray, q_observed: np.ndarray | None) -> np.ndarray:
        """Rule 13: a finger still touching release_after_steps after its F* (which asked once) fell under
        free_space_n commands at most release_lead_rad past its observed joints (flexion joints; needs
        ``q_observed``)."""
        c = self.config
        if not c.release_after_steps or q_observed is None:
            return out
        released = step.asked_once & (step.released_steps >= c.release_after_steps) & step.touching
        return self._bound_by_observed(out, released, q_observed, c.release_lead_rad)

    def _bound_by_observed(self, out: np.ndarray, fingers: np.ndarray, q_observed: np.ndarray,
                           lead_rad: float) -> np.ndarray:
        """``out`` [B', J] (rad) with the flexion joints of ``fingers`` [B', F] commanded at most ``lead_rad`` (rad)
        past ``q_observed`` [B', J] (rad): rules 10 and 13 take the servo's push away this way."""
        bound = np.asarray(q_observed, dtype=np.float64) + lead_rad
        return np.where(fingers @ self._flexion_of, np.minimum(out, bound), out)

    def _count_steps(self, name: str, rows: np.ndarray | None, condition: np.ndarray) -> np.ndarray:
        """The per-row counter ``name`` [B', F] advanced one step: +1 where ``condition`` holds, 0 where it does not
        (consecutive control steps); stored and returned."""
        steps = np.where(condition, self._rows_of(name, rows) + 1, 0)
        self._store(name, rows, steps)
        return steps

    def _rows_of(self, name: str, rows: np.ndarray | None) -> np.ndarray:
        """The per-row state ``name`` for ``rows`` (all when None)."""
        state = getattr(self, name)
        return state if rows is None else state[rows]

    def _store(self, name: str, rows: np.ndarray | None, value: np.ndarray) -> None:
        """Write ``value`` into the per-row state ``name`` for ``rows`` (all when None)."""
        if rows is None:
            setattr(self, name, value)
        else:
            getattr(self, name)[rows] = value


@dataclass(frozen=True)
class _Step:
    """One ``apply`` call's inputs and per-finger states, for the rules (rows of the batch it steps):
    q_ref [B', J] (rad); force, force_ref [B', F] (N, a missing reading as 0); previous: the last residual
    [B', J] (rad); ceiling: rule 1's bound on the residual [B', J] (rad); over: force above F* + the excess
    margin [B', F]; touching, holding, gripped [B', F]; last_force: the last step's reading [B', F] (N; this
    step's on the first); waiting_steps, asked_steps: rules 12's and 11's counters [B', F] (control steps);
    released_steps, asked_once: rule 13's counter [B', F] (control steps) and latch [B', F]."""

    q_ref: np.ndarray
    force: np.ndarray
    force_ref: np.ndarray
    previous: np.ndarray
    ceiling: np.ndarray
    over: np.ndarray
    touching: np.ndarray
    holding: np.ndarray
    gripped: np.ndarray
    last_force: np.ndarray
    waiting_steps: np.ndarray
    asked_steps: np.ndarray
    released_steps: np.ndarray
    asked_once: np.ndarray
