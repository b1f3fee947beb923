# SPDX-License-Identifier: GPL-3.0-or-later
"""What the operators, the data stored in .blend files and the panels share: enum items and
the parameter schemas (``bpy.props`` declarations).

Data only: nothing here imports an operator, a panel or numpy (registering needs neither), and
operators, ``properties.py``, ``deform/props.py`` and ``ui/`` import it — never the other way
round. An identifier, a default or a range changed here changes saved files and scripts (they
store and pass properties by name): add, do not rename. Drawing lives in ``ui/layout.py``.
"""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

# --- enum items -------------------------------------------------------------------------------

#: The discrete Laplace operators (``tqlbo.KINDS``), for every tool's ``laplacian`` property.
LAPLACIAN_ITEMS = (
    ('tqlbo', "TQLBO", "Triangle/quad Laplace-Beltrami operator (thesis ch. 3): cotangent on triangles, a quad the "
     "mean of its two triangulations, an n-gon the mean of its fans from every corner"),
    ('cotan', "Cotangent", "Cotangent Laplacian of the fan triangulation of every face from its first corner"),
    ('uniform', "Uniform", "Graph (umbrella) Laplacian: one per edge, every neighbour weighs the same (robust on "
     "very bad meshes, blind to the shape)"),
    ('polygon', "Polygon", "Polygon Laplacian of Bunge et al. 2020 (a virtual vertex per face)"),
)

#: The TQ modifier stack's modifier types.
KIND_ITEMS = (
    ('SMOOTH', "Smooth", "Laplacian smoothing (positive λ)", 'MOD_SMOOTH', 0),
    ('ENHANCE', "Enhance", "Enhance / inflate (negative λ)", 'MOD_CAST', 1),
)
KIND_ICONS = {identifier: icon for identifier, _, _, icon, _ in KIND_ITEMS}

#: Laplacian Deform: how differential coordinates follow the pose, how anchors constrain it.
ROTATION_ITEMS = (
    ('best_fit', "Best Fit", "Rotate each differential coordinate by the rotation that best maps its rest one-ring "
     "onto the posed one (as-rigid-as-possible local step)"),
    ('tangent_edge', "Tangent Edge", "Blender's Laplacian Deform: a frame from the normal and the most tangent edge"),
    ('none', "None", "Keep the differential coordinates fixed in world space (no rotation)"),
)
#: Laplacian Deform's energy (``tqlbo.DeformBinding(energy=...)``, lower-cased); docs/deform.md
#: "Energies" says when to use which.
ENERGY_ITEMS = (
    ('ARAP', "As Rigid As Possible", "Keep edge lengths: the spokes-and-rims ARAP energy (libigl's, extended to quads and "
     "n-gons). Best for bending limbs, thin and flat parts and large rotations"),
    ('LAPLACIAN', "Laplacian", "Keep the rotated differential coordinates (thesis eq. 5-2, Blender's Laplacian Deform): "
     "fine surface detail relative to the shape"),
)
ANCHOR_ITEMS = (
    ('hard', "Hard", "Anchors stay exactly where you put them"),
    ('soft', "Soft", "Anchors are least-squares constraints weighted by their vertex-group weight (like Blender's modifier)"),
)

#: The Enhance brush's falloff curves (``t`` = distance / radius).
FALLOFF_ITEMS = (
    ('SMOOTH', "Smooth", "1 − 3t² + 2t³: fades to zero with zero slope at the rim"),
    ('SPHERE', "Sphere", "√(1 − t²): a spherical cap"),
    ('ROOT', "Root", "√(1 − t)"),
    ('SHARP', "Sharp", "(1 − t)²: concentrated at the centre"),
    ('LINEAR', "Linear", "1 − t"),
    ('CONSTANT', "Constant", "Full strength up to the rim (rim vertices still stay fixed)"),
)
#: Default |λ| of an Enhance dab; see docs/brush.md for the ranges.
DEFAULT_STRENGTH = 10.0

# --- Smooth / Enhance parameters -------------------------------------------------------------

# λ: the hard range lets any value be typed, so that tqlbo can refuse |λ| > 1e5 with its own
# message ("lambda_factor = 1e6 is outside the supported range ..."); the soft range is what
# dragging gives.
LAMBDA_HARD = 1e7
LAMBDA_SOFT = 1000.0
MAX_ITERATIONS = 10_000  # tqlbo's own limit

#: Parameters passed to ``tqlbo.Smoother.smooth`` as they are (names follow Blender's Laplacian
#: Smooth modifier).
SOLVER_PARAMETERS = (
    "lambda_factor",
    "lambda_border",
    "iterations",
    "use_volume_preserve",
    "use_normalized",
    "use_x",
    "use_y",
    "use_z",
    "update_curvature",
)
#: Every parameter of one smoothing step (operator properties and stack modifier properties).
PARAMETERS = SOLVER_PARAMETERS + ("laplacian", "vertex_group", "invert_vertex_group")

#: The defaults that differ between Smooth and Enhance (the operators and a new stack modifier).
#: Enhance: λ = −30 (thesis Fig. 3-8 uses −30, −100, −400), volume preserved.
KIND_DEFAULTS = {
    'SMOOTH': dict(lambda_factor=0.5, lambda_border=0.0, use_volume_preserve=True),
    'ENHANCE': dict(lambda_factor=-30.0, lambda_border=0.0, use_volume_preserve=True),
}


def lambda_property(name, description, default, **kw):
    """A signed λ: any value can be typed (tqlbo names the supported range), dragging gives ±1000."""
    return FloatProperty(name=name, description=description, default=default, min=-LAMBDA_HARD, max=LAMBDA_HARD,
                         soft_min=-LAMBDA_SOFT, soft_max=LAMBDA_SOFT, **kw)


def laplacian_property(description="Discrete Laplace operator", **kw):
    return EnumProperty(name="Laplacian", description=description, items=LAPLACIAN_ITEMS, default='tqlbo', **kw)


def _vertex_group_search(self, context, edit_text):
    obj = getattr(self, "id_data", None)
    if not isinstance(obj, bpy.types.Object):
        obj = context.active_object
    if obj is None:
        return []
    text = edit_text.lower()
    return [g.name for g in obj.vertex_groups if text in g.name.lower()]


def parameter_properties(lambda_factor=0.5, lambda_border=0.0, use_volume_preserve=True, update=None, options=None):
    """Annotations of the smoothing parameters, shared by the operators and the stack's
    modifiers (which pass ``update`` so that a change re-evaluates the stack)."""
    kw = {} if update is None else {"update": update}
    if options is not None:
        kw["options"] = options
    return {
        "lambda_factor": lambda_property(
            "Lambda Factor",
            "Signed diffusion factor λ: positive smooths, negative enhances (inflates). With "
            "Normalized it is scale-free; area-weighted it has units of area",
            lambda_factor, step=10, precision=3, **kw),
        "lambda_border": lambda_property(
            "Border",
            "Signed factor for boundary vertices (open or non-manifold edges), smoothed as curves "
            "with inverse edge-length weights (thesis eq. 4-3); 0 keeps them fixed",
            lambda_border, step=10, precision=3, **kw),
        "iterations": IntProperty(
            name="Repeat", description="Number of implicit smoothing steps",
            default=1, min=1, max=MAX_ITERATIONS, soft_max=20, **kw),
        "use_volume_preserve": BoolProperty(
            name="Preserve Volume",
            description="Rescale about the centroid after each step so the enclosed volume stays the original "
            "(exactly, even with pinned vertices or masked axes)",
            default=use_volume_preserve, **kw),
        "use_normalized": BoolProperty(
            name="Normalized",
            description="Normalized operator (each vertex's weights sum to one, thesis eq. 3-7); off: the "
            "area-weighted Laplace-Beltrami operator (one step on the unit sphere gives radius 1/(1+2λ))",
            default=True, **kw),
        "use_x": BoolProperty(name="X", description="Smooth along the local X axis", default=True, **kw),
        "use_y": BoolProperty(name="Y", description="Smooth along the local Y axis", default=True, **kw),
        "use_z": BoolProperty(name="Z", description="Smooth along the local Z axis", default=True, **kw),
        "vertex_group": StringProperty(
            name="Vertex Group",
            description="Vertex group whose weights scale λ per vertex (weight 0 pins a vertex)",
            default="", search=_vertex_group_search, **kw),
        "invert_vertex_group": BoolProperty(
            name="Invert", description="Use 1 − weight", default=False, **kw),
        "laplacian": laplacian_property(**kw),
        "update_curvature": BoolProperty(
            name="Update Curvature",
            description="Rebuild the operator from the current shape at every repeat (curvature flow). Off: "
            "factor once and re-solve, as Blender's Laplacian Smooth modifier does",
            default=True, **kw),
    }


# --- Laplacian Deform settings ---------------------------------------------------------------


def deform_properties(energy_update=None):
    """Annotations of the settings chosen at bind, shared by the Bind operator and the object's
    stored settings (``deform/props.py``, which passes ``energy_update``: changing the energy of
    a bound object rebuilds its binding from the saved rest data)."""
    energy_kw = {} if energy_update is None else {"update": energy_update}
    return {
        "energy": EnumProperty(
            name="Energy", items=ENERGY_ITEMS, default='ARAP',
            description="What the pose keeps: edge lengths (ARAP, default) or the rotated differential coordinates "
            "(Laplacian). Changing it on a bound object rebuilds the binding (one bind's time)", **energy_kw),
        "iterations": IntProperty(
            name="Iterations", default=2, min=0, max=50,
            description="ARAP: local/global steps per pose (0 counts as 1); Laplacian: rotation updates after the "
            "first solve (each costs one more solve)"),
        "rotation": EnumProperty(name="Rotation", items=ROTATION_ITEMS, default='best_fit'),
        "anchors": EnumProperty(name="Anchor Mode", items=ANCHOR_ITEMS, default='hard'),
        "laplacian": laplacian_property(),
    }
