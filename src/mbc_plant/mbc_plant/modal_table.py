"""`ros2 run mbc_plant modal_table`: the arm model's modes against the paper's Table 2."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from mbc_plant.core.modal import DEFAULT_N_ELEMENTS
from mbc_plant.core.rig import ARMS, Rig, arm_case
from mbc_plant.core.table2 import compare_with_table2, render_markdown


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="modal_table",
        description="First-principles and calibrated modes of the arms beside the paper's Table 2.")
    parser.add_argument("--arm", action="append", choices=sorted(ARMS),
                        help="arm to report (repeatable; default: all)")
    parser.add_argument("--n-elements", type=int, default=DEFAULT_N_ELEMENTS,
                        help=f"FE elements along the link (default {DEFAULT_N_ELEMENTS})")
    parser.add_argument("--max-hz", type=float, default=150.0,
                        help="list unmatched model modes up to this frequency (default 150)")
    parser.add_argument("--format", choices=("markdown", "json"), default="markdown")
    args = parser.parse_args(argv)
    rig = Rig()
    comparisons = [compare_with_table2(arm_case(key), rig=rig, max_hz=args.max_hz,
                                       n_elements=args.n_elements)
                   for key in (args.arm or sorted(ARMS))]
    if args.format == "json":
        json.dump([{"arm": c.arm.key, "stiffness_scale": c.stiffness_scale,
                    "modes": [asdict(r) for r in c.rows]} for c in comparisons],
                  sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print("\n\n".join(render_markdown(c) for c in comparisons))
    return 0


if __name__ == "__main__":
    sys.exit(main())
