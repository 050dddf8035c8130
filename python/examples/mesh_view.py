"""Map a room with the engine, then look at the mesh in trimesh (or Open3D) and score it.

python python/examples/mesh_view.py [scenes/fleet-room.ron] [--ticks 60] [--out map.ply] [--show]

Writes the fused mesh as PLY (readable by Open3D, MeshLab, Blender), prints its F-score against
the scene's true surface, and with --show opens trimesh's viewer (needs a display).
"""

import argparse
import pathlib

import panofleet

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", nargs="?", default=str(ROOT / "scenes/fleet-room.ron"))
    p.add_argument("--ticks", type=int, default=60)
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("map.ply"))
    p.add_argument("--show", action="store_true")
    args = p.parse_args()
    if args.out is not None and args.out.resolve() == pathlib.Path(args.scene).resolve():
        p.error("--out names the scene file: write the output elsewhere")

    import trimesh

    world = panofleet.World(args.scene)
    world.run(args.ticks)
    mesh = world.mesh()
    truth = world.ground_truth_mesh()
    scores = panofleet.evaluate_mesh(mesh, truth, threshold=0.05)
    tm = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, vertex_colors=mesh.colours, process=False)
    tm.export(args.out)
    print(f"{len(mesh)} triangles after {world.ticks} ticks -> {args.out}; against the true surface "
          f"(5 cm): precision {scores['precision']:.3f}, recall {scores['recall']:.3f}, "
          f"F-score {scores['fscore']:.3f}")
    # Open3D reads the same file: open3d.io.read_triangle_mesh(str(args.out)).
    if args.show:
        tm.show()


if __name__ == "__main__":
    main()
