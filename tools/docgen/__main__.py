"""``python -m tools.docgen {list,check,write,make}``: the generated fragments of README.md and docs/."""

from __future__ import annotations

import argparse
import fnmatch
import sys

from . import ROOT, make_source, registry, stale, write_all


def main(argv=None) -> int:
    """Command line; exit 1 when ``check`` finds a problem, 2 on bad input."""
    p = argparse.ArgumentParser(prog="python -m tools.docgen", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="every source (file, command) and the fragments that use it")
    sub.add_parser("check", help="fail if a fragment is stale, unregistered or unused")
    wr = sub.add_parser("write", help="rewrite every fragment from the stored sources")
    wr.add_argument("files", nargs="*", metavar="FILE.md", help="only these documents (default: all)")
    mk = sub.add_parser("make", help="re-run the commands of the sources matching PATTERN (shell-style)")
    mk.add_argument("patterns", nargs="+", metavar="PATTERN")
    mk.add_argument("--dry-run", action="store_true", help="print the commands only")
    args = p.parse_args(argv)
    fragments, sources = registry()
    if args.cmd == "list":
        for s in sources.values():
            users = ", ".join(f.name for f in fragments.values() if s.name in f.sources) or "-"
            print(f"{s.name}\n  file     {s.path}\n  command  {s.command}\n  used by  {users}")
        return 0
    if args.cmd == "check":
        problems = stale(fragments, sources)
        for line in problems:
            print(line)
        return 1 if problems else 0
    if args.cmd == "write":
        for f in write_all(fragments, sources, only=args.files):
            print(f"updated {f.relative_to(ROOT)}")
        return 0
    chosen = [s for s in sources.values() if any(fnmatch.fnmatchcase(s.name, pat) for pat in args.patterns)]
    if not chosen:
        print(f"docgen: no source matches {' '.join(args.patterns)}", file=sys.stderr)
        return 2
    groups: dict = {}
    for s in chosen:
        groups.setdefault(s.command, []).append(s)
    for command, group in groups.items():
        if args.dry_run:
            print(command)
            continue
        for path in make_source(group):
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
