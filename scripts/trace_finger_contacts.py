"""Which bodies press a finger around its over-force crossing in one eval-learned trial.

Runs one trial of eval-learned's worlds (its arguments, the cap flags or --cap-preset included) in this process and
prints, for the control steps around the first step where FINGER's true force reaches the task threshold: true and
measured force, F*, the lead of its flexion commands over its joints (the last command minus the joints read,
rad), and every contact of that finger's links (``HandSim.finger_contacts``) with its other body, normal
force (N) and, on a link its flexion joints move, where it sits around the link: 0 deg on the pad, +-90 on the sides,
180 on the back. It tells an object pressing on the pad from one pressing the side or back of the fingertip (which the
fingertip sensor also reads), a finger touching another finger, or a link other than the pad. With --step the
window is around that step instead, crossing or not (to compare one trial under two settings). E.g.
    PYTHONPATH=. .venv/bin/python scripts/trace_finger_contacts.py --trial 10 --finger index -- \\
        --task paper_cup --seed 400 --compositions reforce --cap-preset paper_cup
    PYTHONPATH=. .venv/bin/python scripts/trace_finger_contacts.py --trial 81 --finger thumb --step 206 --before 12 \\
        -- --task tongs --compositions reforce --cap-preset tongs --cap-lookahead-from 0
"""
from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

from reforce_core.act.runtime import ACTReferencePolicy
from reforce_core.controllers.registry import make_controller
from reforce_core.evaluation import learned
from reforce_core.evaluation.cli import learned_config_from_args, register_learned
from reforce_core.evaluation.tasks import task_spec
from reforce_core.hand import load_hand_spec
from reforce_core.sim.hand_sim import HandSim


class TracingHandSim(HandSim):
    """HandSim that keeps, after each control step, the contacts of finger ``finger``'s links."""

    finger = 0
    trace: list = []

    def step_clipped(self, q_cmd):
        super().step_clipped(q_cmd)
        TracingHandSim.trace.append(self.finger_contacts(TracingHandSim.finger))

    def reset(self, q_initial=None):
        super().reset(q_initial)
        TracingHandSim.trace = []


def describe(contact) -> str:
    """One contact in words: its bodies (the hand's common name prefix dropped), force and place around the link."""
    where = "" if contact.pad_angle_deg is None else f" at {contact.pad_angle_deg:+.0f} deg"
    return f"{contact.link.removeprefix('right_hand_')}-{contact.other} {contact.force_n:.3f} N{where}"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="trace_finger_contacts", description=__doc__.splitlines()[0])
    parser.add_argument("--trial", type=int, required=True, help="trial index of the eval-learned run")
    parser.add_argument("--finger", required=True, help="finger name (thumb, index, middle, ring, pinky)")
    parser.add_argument("--before", type=int, default=5, help="control steps shown before the crossing (default 5)")
    parser.add_argument("--after", type=int, default=3, help="control steps shown after it (default 3)")
    parser.add_argument("--step", type=int, default=None,
                        help="show the steps around this control step instead of the first crossing")
    parser.add_argument("eval_learned", nargs=argparse.REMAINDER, help="-- then eval-learned's arguments")
    args = parser.parse_args(argv)
    sub = argparse.ArgumentParser(prog="eval-learned")
    register_learned(sub.add_subparsers(dest="command"))
    rest = args.eval_learned[1:] if args.eval_learned[:1] == ["--"] else args.eval_learned
    config = learned_config_from_args(sub.parse_args(["eval-learned", *rest]))
    if len(config.compositions) != 1:
        parser.error("give one composition (--compositions reforce)")
    spec = load_hand_spec()
    if args.finger not in spec.finger_names:
        parser.error(f"unknown finger {args.finger!r}; the hand's: {', '.join(spec.finger_names)}")
    torch.set_num_threads(1)
    task = task_spec(config.task)
    policy = ACTReferencePolicy.from_checkpoint(config.act_checkpoint_path, task=task.name, spec=spec)
    kwargs = {"checkpoint": config.reforce_checkpoint} if config.reforce_checkpoint else {}
    controller = make_controller(learned.COMPOSITIONS[config.compositions[0]], spec, **kwargs)
    world = learned.trial_world(task, policy, args.trial, config.seed, config.suite, spec)
    TracingHandSim.finger = spec.finger_names.index(args.finger)
    learned.HandSim = TracingHandSim     # simulate_trial builds its HandSim from this module's name
    try:
        rows, steps, _, _ = learned.simulate_trial(world, controller, policy, spec, config)
    finally:
        learned.HandSim = HandSim
    finger = spec.finger_names.index(args.finger)
    force_true = rows["force_true"][:steps, finger]
    print(f"{task.name} seed {config.seed} trial {args.trial} ({world.perturbation.family}), {args.finger}, "
          f"threshold {task.force_threshold_n:g} N, force cap {config.live_loop_config.describe_cap()}")
    over = np.flatnonzero(force_true >= task.force_threshold_n)
    if not over.size:
        print(f"the {args.finger}'s true force stays under the threshold (max {force_true.max():.3f} N)")
        if args.step is None:
            return 0
    crossing = int(over[0]) if over.size else None
    if args.step is not None and not 1 <= args.step < steps:
        parser.error(f"--step must be in [1, {steps - 1}], the trial's control steps")
    centre = args.step if args.step is not None else crossing
    flexion = spec.finger_flexion_joints(finger)
    for t in range(max(1, centre - args.before), min(steps, centre + args.after + 1)):
        contacts = ", ".join(describe(c) for c in TracingHandSim.trace[t - 1]) or "none"
        lead = ", ".join(f"{v:+.3f}" for v in rows["q_cmd"][t - 1, flexion] - rows["q_obs"][t, flexion])
        mark = " <- crossing" if t == crossing else ""
        print(f"step {t:3d}: true {force_true[t]:6.3f} N, measured {rows['force'][t, finger]:6.3f} N, "
              f"F* {rows['force_ref'][t, finger]:.3f} N, lead {lead} rad{mark}; contacts: {contacts}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
