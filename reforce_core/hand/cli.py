"""``reforce build-models`` and ``reforce hand-info``."""
from __future__ import annotations

import json
from pathlib import Path


def _build_models(args) -> int:
    from reforce_core.hand.authoring import write_models

    for path in write_models(Path(args.out)):
        print(f"wrote {path}")
    return 0


def _hand_info(args) -> int:
    from reforce_core.hand import load_hand_spec

    spec = load_hand_spec()
    print(json.dumps({"hash": spec.hash, **spec.to_dict()}, indent=2))
    return 0


def register(sub) -> None:
    from reforce_core.paths import models_dir

    p = sub.add_parser("build-models", help="write the XHand URDF/MJCF/hand description from the facts table")
    p.add_argument("--out", default=str(models_dir()), help="output folder (default: the shipped models/)")
    p.set_defaults(func=_build_models)
    p = sub.add_parser("hand-info", help="print the HandSpec and its hash")
    p.set_defaults(func=_hand_info)
