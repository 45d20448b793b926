"""`python -m tests.fuzz [cases per format] [seed]`: the long run, with a table of outcomes."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from tests.fuzz.harness import OUTCOMES, run
from tests.fuzz.seeds import FORMATS


def main(argv: list[str]) -> int:
    cases = int(argv[0]) if argv else 200
    seed = int(argv[1]) if len(argv) > 1 else 0
    print(f"| format | cases | {' | '.join(OUTCOMES)} |")
    print("| --- | --- |" + " --- |" * len(OUTCOMES))
    failed = []
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in FORMATS:
            counts, crashes = run(fmt, cases, seed, Path(tmp))
            print(f"| {fmt} | {cases} | " + " | ".join(str(counts[o]) for o in OUTCOMES) + " |")
            failed += crashes
    for line in failed:
        print(line, file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
