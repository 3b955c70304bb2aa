"""What the Blender import scripts read from an imported material (runs under bpy)."""


def base_colour(mat) -> list:
    """The Principled BSDF's base colour (linear RGB) and alpha (None: no such node)."""
    nodes = mat.node_tree.nodes if mat.use_nodes and mat.node_tree else []
    bsdf = next((n for n in nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is None:
        return None
    rgb = list(bsdf.inputs["Base Color"].default_value)[:3]
    return rgb + [bsdf.inputs["Alpha"].default_value]
