"""``reforce export-lerobot``: a ReForce dataset as a LeRobot v3.0 dataset."""
from __future__ import annotations


def _export_lerobot(args) -> int:
    from reforce_core.bags.lerobot import export_lerobot

    info = export_lerobot(args.dataset, args.out, include_failed=args.include_failed, progress=not args.quiet)
    print(f"wrote {args.out}: LeRobot {info['codebase_version']}, {info['total_episodes']} episodes, "
          f"{info['total_frames']} frames at {info['fps']} Hz, splits {info['splits']}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("export-lerobot", help="export a dataset as a LeRobot v3.0 dataset (with fingertip forces)",
                       description="Write DATASET (reforce gen-data or bag2dataset output) in the LeRobot v3.0 "
                                   "layout: observation.state (q, rad), observation.fingertip_force (F, N), "
                                   "observation.reference.joints / .force (q*, F*), action (q_cmd, rad), with "
                                   "units and rates in the metadata.")
    p.add_argument("dataset", help="ReForce dataset folder")
    p.add_argument("--out", required=True, help="LeRobot dataset folder to write (an export there is replaced)")
    p.add_argument("--include-failed", action="store_true", help="also export episodes whose simulation failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_export_lerobot)
