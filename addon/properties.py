"""``scene.rowcol``: the render settings shown in Render Properties (mirrors core.settings)."""
from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, PointerProperty

from ..core.settings import RenderSettings

_SOLVERS = (
    ('MRCS', "Row-Column Sampling",
     "Matrix row-column sampling (Hasan et al. 2007): compute a few full rows to learn how the "
     "lights relate, cluster the lights and render one representative column per cluster. "
     "Cost rows × lights + columns × pixels shadow rays instead of pixels × lights"),
    ('VISIBILITY_CLUSTERING', "Visibility Clustering",
     "Visibility clustering (Davidovic et al. 2010): every light shades every pixel exactly "
     "(no rays), only visibility is shared within clusters of lights. Cost rows × lights + "
     "visibility clusters × pixels shadow rays plus pixels × lights shading terms; least error "
     "where shadows are coherent but lights are many"),
    ('LIGHTSLICE', "LightSlice",
     "LightSlice (Ou and Pellacini 2011): row-column sampling whose light clustering is refined "
     "per slice of similar pixels, so each part of the image gets representatives of the lights "
     "that matter there. Cost slices × lights + slice columns × pixels shadow rays"),
    ('BRUTE_FORCE', "Brute Force",
     "Every pixel against every light with a shadow ray each: the exact reference, "
     "cost pixels × lights shadow rays"),
)


class RowColSettings(bpy.types.PropertyGroup):
    """RowCol render settings of a scene."""

    solver: EnumProperty(
        name="Solver",
        description="How the pixels × lights matrix is evaluated",
        items=_SOLVERS,
        default='MRCS',
    )
    rows: IntProperty(
        name="Rows",
        description=(
            "Gather points whose full row of lights is computed with shadow rays to learn the "
            "lights' structure; more rows = better clustering, cost rows × lights shadow rays"),
        default=300, min=1, soft_max=2000, max=1_000_000,
    )
    columns: IntProperty(
        name="Columns",
        description=(
            "Light clusters, each rendered as one representative light's full column (a shadow "
            "map); more columns = less error and noise, cost columns × pixels shadow rays"),
        default=900, min=1, soft_max=5000, max=10_000_000,
    )
    visibility_clusters: IntProperty(
        name="Visibility Clusters",
        description=(
            "Visibility clustering: shadow rays per pixel, one toward each cluster's "
            "representative; more clusters = more accurate shadows, cost clusters × pixels rays. "
            "Shading from all lights is always exact"),
        default=300, min=1, soft_max=5000, max=10_000_000,
    )
    slices: IntProperty(
        name="Slices",
        description=(
            "LightSlice: groups of pixels with similar position and normal, one sampled row each; "
            "more slices = clustering adapted more locally, cost slices × lights shadow rays"),
        default=300, min=1, soft_max=4000, max=1_000_000,
    )
    slice_neighbors: IntProperty(
        name="Neighbor Slices",
        description=(
            "LightSlice: nearby slices whose rows also refine a slice's clustering; more "
            "neighbours = steadier per-slice clusters, less local; costs clustering time only"),
        default=8, min=0, soft_max=32, max=1000,
    )
    global_clusters: IntProperty(
        name="Global Clusters",
        description=(
            "LightSlice: light clusters from all sampled rows, the starting point of every "
            "slice's refinement; costs clustering time only"),
        default=300, min=1, soft_max=5000, max=10_000_000,
    )
    slice_columns: IntProperty(
        name="Slice Columns",
        description=(
            "LightSlice: representative lights per slice after refinement; more = less error, "
            "cost slice columns × pixels shadow rays"),
        default=900, min=1, soft_max=5000, max=10_000_000,
    )
    light_budget: IntProperty(
        name="Light Budget",
        description=(
            "Point samples per area light, sphere light, sun disc, emissive mesh and world; more "
            "samples = smoother soft shadows and area lighting, cost more lights (matrix columns)"),
        default=64, min=1, soft_max=1024, max=1_000_000,
    )
    environment_lights: IntProperty(
        name="Environment Lights",
        description=(
            "Directional lights a world environment image is importance-sampled into (bright "
            "parts of the image get more); more = less noise in its light and smoother soft "
            "shadows, cost more lights (matrix columns) for the solver to cluster and shade. "
            "A uniform world colour uses the light budget instead"),
        default=1024, min=1, soft_min=64, soft_max=16384, max=10_000_000,
    )
    pixel_samples: IntProperty(
        name="Pixel Samples",
        description=(
            "N × N jittered gather points per pixel (1 = the pixel centre); higher values "
            "anti-alias edges and shadows, cost N² × the per-pixel work"),
        default=1, min=1, soft_max=8, max=64,
    )
    seed: IntProperty(
        name="Seed",
        description=(
            "Seed for the row, cluster and light samples; the same seed gives the same image at "
            "any thread count, another seed gives another (equally valid) noise pattern"),
        default=0, min=0,
    )
    threads: IntProperty(
        name="Threads",
        description=(
            "Worker threads for the ray queries (0 = all cores); fewer threads leave cores free "
            "for other work at the cost of a slower render, the image does not change"),
        default=0, min=0, max=1024,
    )
    indirect_bounces: IntProperty(
        name="Indirect Bounces",
        description=(
            "Diffuse bounces of indirect light, by virtual point lights (instant radiosity): light "
            "paths from the emitters leave a point light at every hit. 0 = direct light only, no "
            "light paths; each bounce adds light paths' rays and up to VPL Count more lights"),
        default=0, min=0, soft_max=8, max=64,
    )
    vpl_count: IntProperty(
        name="VPL Count",
        description=(
            "Light paths traced from the emitters for indirect light, each leaving one virtual "
            "point light per bounce; more = smoother indirect light (fewer blotches), cost more "
            "lights (matrix columns) for the solver to cluster and shade"),
        default=10000, min=1, soft_min=100, soft_max=200_000, max=100_000_000,
    )
    clamp: FloatProperty(
        name="Clamp",
        description=(
            "Distance, as a fraction of the scene's diagonal, below which a virtual point light's "
            "1/d² falloff stops growing. Larger = fewer bright spots near corners and less noise, "
            "but more indirect light lost there (darker corners); smaller = more accurate corners, "
            "more blotches. Costs nothing"),
        default=0.01, min=0.0, max=1.0, soft_max=0.1, step=0.1, precision=3, subtype='FACTOR',
    )

    def to_render_settings(self) -> RenderSettings:
        """The core settings these properties describe (validate them before rendering)."""
        return RenderSettings(solver=self.solver, rows=int(self.rows), columns=int(self.columns),
                              visibility_clusters=int(self.visibility_clusters), slices=int(self.slices),
                              slice_neighbors=int(self.slice_neighbors),
                              global_clusters=int(self.global_clusters),
                              slice_columns=int(self.slice_columns),
                              light_budget=int(self.light_budget),
                              environment_lights=int(self.environment_lights),
                              pixel_samples=int(self.pixel_samples), seed=int(self.seed),
                              threads=int(self.threads),
                              indirect_bounces=int(self.indirect_bounces), vpl_count=int(self.vpl_count),
                              clamp=float(self.clamp))


def render_settings(scene) -> RenderSettings:
    """Core settings of ``scene`` (original or evaluated); defaults when the add-on's
    properties are missing on it."""
    props = getattr(scene, "rowcol", None)
    if props is None:
        return RenderSettings()
    return props.to_render_settings()


classes = (RowColSettings,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.rowcol = PointerProperty(type=RowColSettings, name="RowCol",
                                             description="RowCol render settings")


def unregister():
    del bpy.types.Scene.rowcol
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
