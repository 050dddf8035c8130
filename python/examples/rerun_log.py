"""Log a fleet run to Rerun (https://rerun.io): the robots' poses, each 360° frame (colour and
depth), and the fused map's mesh beside the scene's true surface.

python python/examples/rerun_log.py [scenes/fleet-room.ron] [--ticks 60] [--save run.rrd]

Without --save it opens the Rerun viewer (`pip install rerun-sdk`); with it, it writes a file
that `rerun run.rrd` opens later.
"""

import argparse
import pathlib

import numpy as np
import rerun as rr

import panofleet

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", nargs="?", default=str(ROOT / "scenes/fleet-room.ron"))
    p.add_argument("--ticks", type=int, default=60, help="ticks to run at most")
    p.add_argument("--save", type=pathlib.Path, help="write an .rrd file instead of opening the viewer")
    args = p.parse_args()
    if args.save is not None and args.save.resolve() == pathlib.Path(args.scene).resolve():
        p.error("--save names the scene file: write the output elsewhere")

    rr.init("panofleet", spawn=args.save is None)
    if args.save is not None:
        rr.save(args.save)
    world = panofleet.World(args.scene)
    rr.log("world/truth", rr.Mesh3D(**mesh_fields(world.ground_truth_mesh())), static=True)
    for tick in range(args.ticks):
        if not world.tick():
            break
        rr.set_time("tick", sequence=tick + 1)
        poses = world.poses()
        rr.log("world/robots", rr.Points3D(np.c_[poses[:, :2], np.zeros(len(poses))], radii=0.1))
        for f in world.frames():
            if "rgb" not in f:
                continue
            path = f"cameras/{f['name']}"
            rr.log(f"{path}/rgb", rr.Image(f["rgb"]))
            rr.log(f"{path}/depth", rr.DepthImage(f["depth"], meter=1.0))
            rr.log(f"world/{f['name']}", rr.Transform3D(translation=f["pose"][:3, 3], mat3x3=f["pose"][:3, :3]))
    for owner in world.map_owners():
        rr.log(f"world/map/{owner}", rr.Mesh3D(**mesh_fields(world.mesh(owner))))
    s = world.summary()
    print(f"{world.ticks} ticks logged, {len(world.map_owners())} map(s); solved: {s['solved']}")


def mesh_fields(mesh: panofleet.Mesh) -> dict:
    return dict(vertex_positions=mesh.vertices, triangle_indices=mesh.faces, vertex_colors=mesh.colours)


if __name__ == "__main__":
    main()
