"""``rover-opt stability``: static tip-over angles (docs/model.md §19)."""

from __future__ import annotations

import argparse
import json
import sys

from rover_opt.cli.flags import route_states


def cmd_stability(args: argparse.Namespace) -> int:
    from rover_opt.analysis.stability import run_stability
    from rover_opt.ground.terrain_file import load_terrain
    from rover_opt.rover.dynamics import RoverModel
    from rover_opt.rover.rover_file import load_rover

    rover = load_rover(args.rover)
    terrain = load_terrain(args.terrain, rover.parameters[rover.wheel_radius]) \
        if args.terrain is not None else None
    if terrain is not None:
        route_states(RoverModel(rover, terrain), args.step, "--step")
    rep = run_stability(rover, terrain, track=args.track, lateral=args.lateral, step=args.step,
                        out=args.out, force=args.force,
                        progress=not (args.quiet or args.json))
    d = rep.as_dict()
    lat = d["lateral_offset_m"]
    side = (f", {abs(lat):g} m to the {'right' if lat > 0 else 'left'}" if lat else "")
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    elif not d["standing"]:
        print(f"{d['rover']} at rest on a flat plane (track {d['track_m']:.3g} m, CG "
              f"{d['cg_height_m']:.3g} m high{side}): it does not stand, so it has no tip-over "
              "angles")
    else:
        print(f"{d['rover']} at rest on a flat plane (track {d['track_m']:.3g} m, CG "
              f"{d['cg_height_m']:.3g} m high{side}): tip-over angles")
        if d["side_slope_deg"] > 0:
            print(f"  {'side slope':<18} {d['side_slope_deg']:6.2f} deg  (the suspension free: "
                  "until a wheel of a pair lifts)")
        else:  # a wheel of a pair is off the ground already: no slope it holds
            print(f"  {'side slope':<18}   none      (the suspension free: a wheel of a pair "
                  "lifts at rest)")
        for k in ("side_slope_locked", "uphill", "downhill", "least"):
            edge = d[f"{k}_edge"]
            print(f"  {k.replace('_', ' '):<18} {d[f'{k}_deg']:6.2f} deg"
                  + (f"  (locked, about {edge})" if edge else "  (locked)"))
        if "route" in d:
            r = d["route"]
            print(f"along {r['terrain']} ({r['states']} states), the least:")
            for k in ("side_slope_deg", "side_slope_locked_deg", "uphill_deg", "downhill_deg",
                      "least_deg"):
                print(f"  {k[:-4].replace('_', ' '):<18} {r[k]['value']:6.2f} deg at "
                      f"{rep.position} = {r[k]['at']:.3f} m")
    if args.out is not None:
        files = "summary.json, polar.png" + (", stability.csv, stability.png"
                                             if terrain is not None else "")
        print(f"wrote {args.out}/ ({files})", file=sys.stderr)
    if d["least_deg"] <= 0:
        print(f"rover-opt: the centre of mass is outside the support polygon: the rover tips "
              f"over at rest about {d['least_edge']}", file=sys.stderr)
        return 1
    if d["side_slope_deg"] <= 0:
        print("rover-opt: a wheel of a pair lifts at rest on flat ground (the suspension "
              "free): the centre of mass is too far to one side", file=sys.stderr)
        return 1
    return 0
