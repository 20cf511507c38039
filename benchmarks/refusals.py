"""Made and refused corals per growth form of generated datasets, with the reasons (a Markdown table).

    python benchmarks/refusals.py /work/data/inf_train /work/data/inf_train_b

A coral counts as tried when ``corals.csv`` lists it or ``refused.json`` gives its reason; the
reasons are shortened to the repair's own words (what follows "cannot be made a trustworthy
volume:", up to the first parenthesis or colon).
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter, defaultdict
from pathlib import Path

from coralmeter.io.dataset import Dataset


def short_reason(reason: str) -> str:
    """The repair's reason without the coral's name, numbers and advice."""
    text = reason.split("trustworthy volume:", 1)[-1].strip()
    text = re.split(r"[(:]", text, maxsplit=1)[0].strip()
    return re.sub(r"\s+", " ", text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path)
    args = parser.parse_args()
    made: Counter[str] = Counter()
    refused: dict[str, Counter[str]] = defaultdict(Counter)
    for root in args.datasets:
        for record in Dataset(root).records():
            made[record.morphology] += 1
        listed = root / "refused.json"
        for item in json.loads(listed.read_text()) if listed.is_file() else []:
            refused[item["morphology"]][short_reason(item["reason"])] += 1
    print("| form | made / tried | refused because |")
    print("|---|---|---|")
    for form in sorted(set(made) | set(refused), key=lambda f: -made[f]):
        tried = made[form] + sum(refused[form].values())
        reasons = "; ".join(f"{n} {reason}" for reason, n in refused[form].most_common())
        print(f"| {form} | {made[form]} / {tried} | {reasons} |")
    total_refused = sum(sum(c.values()) for c in refused.values())
    print(f"\n{sum(made.values())} made, {total_refused} refused")


if __name__ == "__main__":
    main()
