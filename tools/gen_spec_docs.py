"""Write `docs/task-spec-reference.md` from the spec models (or check that it is current).

    python tools/gen_spec_docs.py           # rewrite the page
    python tools/gen_spec_docs.py --check   # exit 1 if the committed page is out of date

Run it after changing a field, a default or a description in `contactplan/spec/`; the test
suite fails while the page and the models disagree.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from contactplan.spec.reference_doc import reference_markdown

PAGE = Path(__file__).resolve().parents[1] / "docs" / "task-spec-reference.md"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare, do not write")
    parser.add_argument("--out", type=Path, default=PAGE, help="page to write or check")
    args = parser.parse_args()
    text = reference_markdown()
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.is_file() else ""
        if current != text:
            print(f"{args.out} is out of date: run python tools/gen_spec_docs.py", file=sys.stderr)
            return 1
        print(f"{args.out} is up to date")
        return 0
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
