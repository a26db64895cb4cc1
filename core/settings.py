"""Render settings shared by every solver (mirrors ``scene.rowcol`` in Blender)."""
from __future__ import annotations

from dataclasses import dataclass

SOLVERS = ("MRCS", "BRUTE_FORCE")


@dataclass
class RenderSettings:
    """What the panel sets.

    solver: 'MRCS' or 'BRUTE_FORCE'
    rows: sampled rows r (gather points whose full row is computed) for MRCS
    columns: clusters c (representative lights whose full column is computed) for MRCS
    light_budget: samples K per area light, sphere light, sun disc, emissive mesh and world
    pixel_samples: N; N×N jittered gather points per pixel (1 = the pixel centre)
    seed: integer seed; the same seed gives the same image at any thread count
    threads: worker threads for ray queries (0 = all cores)
    chunk_rays: rays per Embree call (>= 65536 keeps the per-call overhead small)
    """
    solver: str = "MRCS"
    rows: int = 300
    columns: int = 900
    light_budget: int = 64
    pixel_samples: int = 1
    seed: int = 0
    threads: int = 0
    chunk_rays: int = 1 << 18

    def validate(self) -> list[str]:
        """Return a list of problems (empty when the settings are usable)."""
        problems = []
        if self.solver not in SOLVERS:
            problems.append(f"unknown solver {self.solver!r}; choose one of {', '.join(SOLVERS)}")
        for name, lo, hi in (("rows", 1, 1_000_000), ("columns", 1, 10_000_000),
                             ("light_budget", 1, 1_000_000), ("pixel_samples", 1, 64),
                             ("threads", 0, 1024), ("chunk_rays", 1024, 1 << 26)):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
                problems.append(f"{name} = {v!r} is outside [{lo}, {hi}]")
        return problems
