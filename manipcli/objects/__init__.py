"""Object models: from a mesh, a primitive or a composite to the folder ``objects/<name>/``.

Modules (nothing is imported here, so ``import manipcli.objects`` stays cheap):

- ``build``: ``build_model`` (the core of ``manip model-object``), ``model_input_hash``.
- ``model``: ``ObjectModel``, ``StablePose``, ``load_model`` (model.toml and its files).
- ``mesh_io``: reading OBJ/STL/PLY/GLB files, writing OBJ files.
- ``repair``: making a mesh watertight, or saying why it cannot be.
- ``primitives``, ``composite``: the shapes of ``--primitive`` and the composite TOML format.
- ``properties``: mass properties, the object frame, stable resting poses.
- ``symmetry``: rotational symmetry about the vertical axis (C1 ... C∞).
- ``sdf``: exact surface distances and the signed distance field.
- ``decompose``: convex parts for the simulator.
- ``urdf``: the URDF of a model.
"""
