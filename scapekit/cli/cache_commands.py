"""``scapekit cache info|clear``: what scapekit keeps in its cache, and removing it.

The cache (``$SCAPEKIT_CACHE``, default ``~/.cache/scapekit``) holds the morphable model, the
attribute regression and the fit's saved JAX programs (:mod:`scapekit._cache`). Each entry is
checked when opened and rebuilt if damaged, so clearing it is never needed for correctness;
``clear`` frees the disk space (the next command rebuilds what it needs).
"""

from __future__ import annotations

from ._common import command_help, progress


def cmd_cache(args) -> int:
    """Show (info) or remove (clear) what scapekit keeps in its cache."""
    from .._cache import cache_dir, clear_cache, format_cache_info

    if args.action == "info":
        print(format_cache_info(verify=args.verify), flush=True)
        return 0
    removed = clear_cache()
    progress(f"removed {len(removed)} cache entr{'y' if len(removed) == 1 else 'ies'} from {cache_dir()}")
    return 0


def add_cache(sub) -> None:
    p = sub.add_parser("cache", help=command_help(cmd_cache))
    p.add_argument("action", choices=["info", "clear"], help="info: list entries and check them; clear: remove them")
    p.add_argument("--verify", action="store_true",
                   help="with info: hash every entry in full (slower; catches damage the quick check misses)")
    p.set_defaults(func=cmd_cache)
