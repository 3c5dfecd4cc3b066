"""A benchmark's table into its page under docs/: the text between `<!-- NAME:begin -->` and `<!-- NAME:end -->`.

    python benchmarks/accuracy.py | python benchmarks/doc_tables.py docs/accuracy.md accuracy

reads the table on stdin, passes it on to stdout and rewrites the page's block; scripts that write their own
table (benchmarks/paper.py --doc) call replace_block.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def replace_block(page: Path, name: str, text: str) -> None:
    """Replace the block between the page's NAME markers with `text`."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    content = page.read_text()
    if begin not in content or end not in content:
        raise SystemExit(f"error: {page}: no {begin} ... {end} block to update")
    head, rest = content.split(begin, 1)
    _, tail = rest.split(end, 1)
    page.write_text(f"{head}{begin}\n{text.strip()}\n{end}{tail}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("page", type=Path, help="the docs page, e.g. docs/accuracy.md")
    ap.add_argument("name", help="the block's marker name")
    args = ap.parse_args()
    text = sys.stdin.read()
    sys.stdout.write(text)
    replace_block(args.page, args.name, text)


if __name__ == "__main__":
    main()
