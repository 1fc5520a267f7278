"""`hairusd preview`: the live lighting preview (the render's shading of the hair under a key light the user
turns; the self-shadow and depth-range views), interactive or one offscreen screenshot; --lobe edits and
--write-lobes writes a hairtype's artist controls back to the stage."""
from __future__ import annotations

import sys

from hairusd.errors import Diagnostics


def _say(stats: dict) -> None:
    if not stats["hairs_total"]:
        print("hairusd: note: the stage has no renderable hair: showing its meshes only", file=sys.stderr)
    elif stats["unbaked_prims"] and stats["mode"] == "plain":
        print("hairusd: note: the stage has no self-shadow bake: showing the plain view "
              "(run 'hairusd bake STAGE' for self-shadowing and depth ranges)", file=sys.stderr)
    elif stats["unbaked_prims"] and stats["mode"] == "shaded":
        print(f"hairusd: note: {len(stats['unbaked_prims'])} hair prim(s) without a bake are shaded unshadowed: "
              f"{', '.join(stats['unbaked_prims'][:3])}{' ...' if len(stats['unbaked_prims']) > 3 else ''}",
              file=sys.stderr)
    elif stats["unbaked_prims"]:
        print(f"hairusd: note: {len(stats['unbaked_prims'])} hair prim(s) without a bake are drawn plain: "
              f"{', '.join(stats['unbaked_prims'][:3])}{' ...' if len(stats['unbaked_prims']) > 3 else ''}",
              file=sys.stderr)
    for m in stats["messages"]:
        print(f"hairusd: note: {m}", file=sys.stderr)
    if stats["decimation"] > 1:
        print(f"hairusd: note: drawing every {stats['decimation']}th hair ({stats['hairs_drawn']:,} of "
              f"{stats['hairs_total']:,}; budget {stats['budget_segments']:,} segments)", file=sys.stderr)


def run(args) -> int:
    from hairusd import preview
    from hairusd.errors import InputError
    from hairusd.preview.lobe_edits import parse_edit

    diag = Diagnostics()
    size = tuple(args.size) if args.size else None
    depth = tuple(args.depth_range) if args.depth_range else None
    if depth is not None and args.mode not in (None, "depth"):
        raise InputError(f"--depth-range shows the depth view: it cannot go with --mode {args.mode}")
    angles = tuple(args.light) if getattr(args, "light", None) else None
    lobes = [parse_edit(text) for text in getattr(args, "lobe", [])]
    options = dict(mode=getattr(args, "mode", None), shading=getattr(args, "shading", "fiber"), lobes=lobes,
                   hairtype=getattr(args, "hairtype", None))
    if getattr(args, "write_lobes", False) and not args.screenshot:
        raise InputError("--write-lobes needs --screenshot (in the window, the w key writes them)")
    if args.screenshot:
        stats = preview.screenshot(args.stage, args.screenshot, size=size, depth_range=depth, diagnostics=diag,
                                   light_angles=angles, write_lobes=getattr(args, "write_lobes", False), **options)
        _say(stats)
        w, h = stats["size"]
        print(f"hairusd: wrote {args.screenshot} ({w}x{h}, {stats['hairs_drawn']:,} of {stats['hairs_total']:,} "
              f"hairs, {stats['mode']} view, {stats['time_s']['total']:.2f} s)", file=sys.stderr)
        for line in stats["lobes_written"]:
            print(f"hairusd: {line}", file=sys.stderr)
        return 0
    win = preview.open_preview(args.stage, off_screen=False, size=size, depth_range=depth, diagnostics=diag,
                               light_angles=angles, **options)
    _say(preview.stats_of(win))
    win.show()
    return 0
