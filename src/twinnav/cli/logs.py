"""``twinnav log``: inspect, repair or draw an MCAP run log; the shipped Foxglove layout.

Thin over :mod:`twinnav.runlog.info` and :mod:`twinnav.runlog.preview` (docs/FOXGLOVE.md).
"""

from __future__ import annotations

from pathlib import Path

from twinnav.errors import UserError


def log(args) -> int:
    """``twinnav log info|repair|preview FILE`` and ``twinnav log layout [--out F]``."""
    from twinnav.runlog import info  # the log extra

    if args.action == "layout":
        if args.out is None:
            print(info.LAYOUT)
        else:
            print(f"wrote {info.copy_layout(args.out, force=args.force)}")
        return 0
    if args.file is None:
        raise UserError(f"log {args.action}: name the MCAP file")
    if args.action == "info":
        print(info.format_description(info.describe(args.file)))
    elif args.action == "repair":
        target, copied = info.repair_file(args.file, args.out, force=args.force)
        print(f"wrote {target}: {copied} messages, with summary and footer")
    else:
        if not info.describe(args.file)["messages"]:
            raise UserError(f"{args.file}: no messages to draw")
        out = Path(args.out or Path(args.file).with_suffix(".png"))
        if out.exists() and not args.force:
            raise UserError(f"{out}: exists (--force to overwrite)")
        from twinnav.runlog.preview import render_preview  # the plot extra

        print(f"wrote {render_preview(args.file, out, at=args.at)}")
    return 0
