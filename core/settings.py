"""Render settings shared by every solver (mirrors ``scene.rowcol`` in Blender)."""
from __future__ import annotations

from dataclasses import dataclass

SOLVERS = ("MRCS", "BRUTE_FORCE", "VISIBILITY_CLUSTERING", "LIGHTSLICE")


@dataclass
class RenderSettings:
    """What the panel sets.

    solver: 'MRCS', 'BRUTE_FORCE', 'VISIBILITY_CLUSTERING' or 'LIGHTSLICE'
    rows: sampled rows r (gather points whose full row is computed) for MRCS and visibility clustering
    columns: clusters c (representative lights whose full column is computed) for MRCS
    visibility_clusters: shadow rays per gather point for visibility clustering (every light still
        shades every gather point, unoccluded)
    slices: LightSlice's groups of similar gather points, one sampled row each
    slice_neighbors: neighbouring slices whose rows refine a slice's clustering
    global_clusters: LightSlice's clusters from all rows, before per-slice refinement
    slice_columns: LightSlice's representatives per slice (shadow rays per gather point)
    light_budget: samples K per area light, sphere light, sun disc, emissive mesh and uniform world
    environment_lights: directional lights an environment map (world image) is importance-sampled
        into; more = less noise in its light and softer shadows, cost more lights (matrix columns)
    pixel_samples: N; N×N jittered gather points per pixel (1 = the pixel centre)
    seed: integer seed; the same seed gives the same image at any thread count
    threads: worker threads for ray queries (0 = all cores)
    chunk_rays: rays per Embree call (>= 65536 keeps the per-call overhead small)
    indirect_bounces: diffuse bounces of indirect light by virtual point lights (0 = direct light
        only, no light paths are traced)
    vpl_count: light paths traced from the emitters; each deposits one VPL per diffuse bounce
    clamp: d_clamp, the distance below which a VPL's 1/d² stops growing, as a fraction of the
        scene diagonal; larger = fewer hot spots near corners but more energy lost there (bias)
    """
    solver: str = "MRCS"
    rows: int = 300
    columns: int = 900
    visibility_clusters: int = 300
    slices: int = 300
    slice_neighbors: int = 8
    global_clusters: int = 300
    slice_columns: int = 900
    light_budget: int = 64
    environment_lights: int = 1024
    pixel_samples: int = 1
    seed: int = 0
    threads: int = 0
    chunk_rays: int = 1 << 18
    indirect_bounces: int = 0
    vpl_count: int = 10000
    clamp: float = 0.01

    def validate(self) -> list[str]:
        """Return a list of problems (empty when the settings are usable)."""
        problems = []
        if self.solver not in SOLVERS:
            problems.append(f"unknown solver {self.solver!r}; choose one of {', '.join(SOLVERS)}")
        for name, lo, hi in (("rows", 1, 1_000_000), ("columns", 1, 10_000_000),
                             ("visibility_clusters", 1, 10_000_000), ("slices", 1, 1_000_000),
                             ("slice_neighbors", 0, 1000), ("global_clusters", 1, 10_000_000),
                             ("slice_columns", 1, 10_000_000),
                             ("light_budget", 1, 1_000_000), ("environment_lights", 1, 10_000_000),
                             ("pixel_samples", 1, 64),
                             ("threads", 0, 1024), ("chunk_rays", 1024, 1 << 26),
                             ("indirect_bounces", 0, 64), ("vpl_count", 1, 100_000_000)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
                problems.append(f"{name} = {v!r} is outside [{lo}, {hi}]")
        c = self.clamp
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not 0.0 <= c <= 1.0:
            problems.append(f"clamp = {c!r} is outside [0, 1] (a fraction of the scene diagonal)")
        return problems
