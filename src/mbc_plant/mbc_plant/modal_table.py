"""`ros2 run mbc_plant modal_table`: the arm model's modes against the paper's Table 2."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from mbc_plant.arm_files import paper_arms
from mbc_plant.cli_args import EXIT_USAGE, finite_number, integer
from mbc_plant.core.beam_fe import MIN_ELEMENTS
from mbc_plant.core.modal import DEFAULT_N_ELEMENTS
from mbc_plant.core.table2 import compare_with_table2, render_markdown

EXIT_STATUSES = (f"Exit status: 0 the table was printed; {EXIT_USAGE} a bad option (nothing is "
                 "computed).")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="modal_table",
        description="First-principles and calibrated modes of the arms beside the paper's "
                    "Table 2 (no ROS: nothing is started).",
        epilog=EXIT_STATUSES)
    parser.add_argument("--arm", action="append", choices=sorted(paper_arms()),
                        help="arm to report (repeatable; default: all)")
    parser.add_argument("--n-elements", default=DEFAULT_N_ELEMENTS,
                        type=integer("n_elements", low=MIN_ELEMENTS,
                                     meaning="one each side of the sensor"),
                        help=f"FE elements along the link, ≥ {MIN_ELEMENTS} (default "
                             f"{DEFAULT_N_ELEMENTS})")
    parser.add_argument("--max-hz", default=150.0,
                        type=finite_number("max_hz", low=0.0, inclusive=False, unit="Hz"),
                        help="list unmatched model modes up to this frequency in Hz, > 0 "
                             "(default 150)")
    parser.add_argument("--format", choices=("markdown", "json"), default="markdown",
                        help="markdown tables (default) or one JSON document")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    arms = paper_arms()
    comparisons = [compare_with_table2(arms[key], max_hz=args.max_hz,
                                       n_elements=args.n_elements)
                   for key in (args.arm or sorted(arms))]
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
