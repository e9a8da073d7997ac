#!/usr/bin/python3
"""Redraw the paper's figures and the headline numbers from committed campaign data alone.

    /usr/bin/python3 tests/validation/figures.py --data docs/data/campaign/campaign --out /tmp/figs
    /usr/bin/python3 tests/validation/figures.py --data docs/data/campaign/campaign --out docs/figures \\
        --numbers docs/data/paper_numbers.json

Reads the JSON files that reproduce_paper.py exports (one per sweep, campaign_data.py says what is
in them), draws the same figures that reproduce_paper.py draws, and writes <out>/paper_numbers.json
(and --numbers, if given): for each headline number its value, standard error, the seeds behind
it, N, omega, dphi, Nc_I and the paper's value. No daemon and no simulation: a referee with this
repository and /usr/bin/python3 gets the figures back.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from dataclasses import fields

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from campaign_data import Archive  # noqa: E402
from reproduce_paper import Mode, draw, print_table  # noqa: E402


def mode_from(d: dict) -> Mode:
    known = {f.name for f in fields(Mode)}
    return Mode(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in known})


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--data", required=True, help="a campaign folder (docs/data/campaign/<mode>)")
    p.add_argument("--out", required=True, help="folder for the PNGs and paper_numbers.json")
    p.add_argument("--numbers", help="also copy paper_numbers.json here (e.g. docs/data/paper_numbers.json)")
    args = p.parse_args(argv)
    archive = Archive(args.data)
    if not archive.records:
        print(f"figures.py: no campaign records (*.json) in {args.data}", file=sys.stderr)
        return 2
    mode = mode_from(archive.mode_dict())
    os.makedirs(args.out, exist_ok=True)
    numbers = draw(args.data, mode, archive.sweeps(), args.out)
    print_table(numbers)
    incomplete = sorted(k for k, r in archive.records.items() if not r.get("complete"))
    print(f"\n{len(archive.records)} sweeps read ({len(incomplete)} incomplete), engine {numbers['engine_versions']}; "
          f"figures: {len(numbers['figures'])} files in {args.out}")
    if args.numbers:
        shutil.copyfile(os.path.join(args.out, "paper_numbers.json"), args.numbers)
        print(f"numbers: {args.numbers}")
    with open(os.path.join(args.out, f"numbers_{mode.name}.json"), "w") as f:
        json.dump(numbers, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
