"""``manip model-object NAME``: an object model from a mesh, a primitive or a composite."""

from pathlib import Path

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


def parse_color(text: str | None):
    """``"r,g,b[,a]"`` in [0, 1] → a tuple; ``BadInput`` otherwise."""
    if text is None:
        return None
    import math

    from manipcli.errors import BadInput

    try:
        values = tuple(float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        values = ()
    if len(values) not in (3, 4) or not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values):
        raise BadInput(
            f"--color '{text}' is not r,g,b[,a] in [0, 1]", "write for example --color 0.8,0.1,0.1"
        )
    return values


@command(
    app,
    "model-object",
    help="Model an object from --mesh FILE (OBJ, STL, PLY, GLB), --primitive 'box X Y Z' "
    "or --composite FILE: watertight mesh, convex parts, URDF, mass properties, stable poses, "
    "symmetry and signed distance field, written to objects/NAME/.",
)
def model_object(
    inv: Invocation,
    name: str = typer.Argument(..., help="Short lowercase name of the object (e.g. drill)."),
    mesh: Path | None = typer.Option(None, "--mesh", help="Mesh file: OBJ, STL, PLY or GLB."),
    primitive: str | None = typer.Option(
        None,
        "--primitive",
        help="'box X Y Z', 'cylinder R H', 'sphere R' or 'capsule R H' (metres).",
    ),
    composite: Path | None = typer.Option(
        None, "--composite", help="TOML of primitives with poses."
    ),
    mass: float | None = typer.Option(
        None, "--mass", help="Mass in kg (default: uniform density)."
    ),
    scale: float | None = typer.Option(
        None, "--scale", help="Scale the mesh (0.001: millimetres)."
    ),
    symmetry: str | None = typer.Option(None, "--symmetry", help="Override: C1, C2, ..., Cinf."),
    color: str | None = typer.Option(None, "--color", help="r,g,b[,a] in [0, 1]."),
    out: Path | None = typer.Option(
        None, "--out", help="Folder to write into (config library.objects_dir)."
    ),
) -> dict:
    from manipcli.objects.build import build_model
    from manipcli.runs import foxglove

    rgba = parse_color(color)
    for path, role in ((mesh, "mesh"), (composite, "composite")):
        if path is not None and path.is_file():
            inv.input(path, role)
    out_root = Path(out) if out is not None else Path(inv.config.library.objects_dir)
    model, warnings = build_model(
        name,
        mesh_file=mesh,
        primitive=primitive,
        composite_file=composite,
        out_root=out_root,
        config=inv.config.model_object,
        mass=mass,
        scale=scale,
        symmetry=symmetry,
        color=rgba,
    )
    for message in warnings:
        inv.warn(message)
    for path in sorted(model.root.iterdir()):
        if path.is_file():
            inv.artifact(path)

    facts = {
        "name": model.name,
        "path": str(model.root),
        "mass": round(float(model.mass), 6),
        "extents": [round(float(v), 6) for v in model.extents],
        "symmetry": model.symmetry,
        "symmetry_source": model.symmetry_source,
        "stable_poses": len(model.stable_poses),
        "top_stable_probability": round(float(model.stable_poses[0].probability), 4)
        if model.stable_poses
        else None,
        "input_hash": model.input_hash,
    }
    inv.writer.write("/manip/object", "manip.ObjectModel", facts)
    mesh_ = model.mesh()
    import numpy as np

    entity = foxglove.scene_entity(
        model.name,
        "object",
        triangles=[foxglove.triangles(np.eye(4), mesh_.vertices, mesh_.faces, model.color)],
    )
    inv.writer.write(
        "/tf", "foxglove.FrameTransform", foxglove.frame_transform(np.eye(4), "world", "object")
    )
    inv.writer.write("/object/scene", "foxglove.SceneUpdate", foxglove.scene_update([entity]))

    from rich.table import Table

    table = Table(title=f"object model {model.name}", show_header=False)
    table.add_row("folder", str(model.root))
    table.add_row("mass", f"{model.mass:.3f} kg")
    table.add_row("extents", " × ".join(f"{v * 100:.1f}" for v in model.extents) + " cm")
    table.add_row("symmetry", f"{model.symmetry} ({model.symmetry_source})")
    table.add_row("stable poses", ", ".join(f"{p.probability:.2f}" for p in model.stable_poses[:5]))
    table.add_row("input hash", model.input_hash[:16])
    inv.show(table)
    return facts
