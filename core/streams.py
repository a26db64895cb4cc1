"""Independent random streams, one per phase of a render, all derived from the render seed.

Each phase draws from its own ``numpy.random.Generator``. The solver phases are seeded by
``SeedSequence(seed, spawn_key=(key,))`` with a fixed key per named phase (the child that
``SeedSequence(seed).spawn`` gives at that index). So a phase's random numbers depend on the seed and
on what that phase itself draws, never on another phase: a larger light budget or more environment
lights draw more light samples but leave the pixel jitter, the sampled rows and the clustering's
draws as they were, and a new phase takes a new key without moving the others.

Two streams keep the derivation they had before the streams existed, so their images did not move:
the light set draws from the root ``SeedSequence(seed)`` itself (``default_rng(seed)``, whose first
consumer it always was; no child's spawn key is empty, so it is none of them), and the light paths
from ``SeedSequence([seed, VPL_STREAM])``. (Within the light set, an environment map's directions
are drawn after the other emitters' samples, so the light budget moves them; the rows do not move.)

A render of several pixel-sample passes draws a light set of its own for each pass that holds
sampled emitters (``core.render``), so that the samples' discretisation averages out over the passes
as fine noise instead of the same steps in every pass (issue 11, part 4): the pass whose first
sample is s draws from ``light_pass_rng(seed, s)``, the ``lights`` stream itself for s = 0 (a render
of one pass keeps its image) and ``SeedSequence([seed, LIGHT_PASS_STREAM, s])`` beyond (entropy
words of their own, as the light paths' and the clamp compensation's, so no phase's child). The
light paths are drawn per pass in the same way (issue 11): the pass whose first sample is s traces
its own VPLs from ``vpl_pass_rng(seed, s)``, the ``vpl`` stream itself for s = 0 and
``SeedSequence([seed, VPL_PASS_STREAM, s])`` beyond, so the VPLs' noise averages out over the
pixel samples, and pass s draws the same paths in every frame of an animation (``core.tensor``
matches them by ``vpl.light_identities`` within a pass).

Every draw happens on the main thread in a fixed order, so the same seed gives the same image at any
thread count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the spawn key of each phase: fixed for good (a new phase takes a new key, none is ever reused)
PHASE_KEYS = {
    "pixels": 0,           # the gather points' jitter inside each pixel
    "rows": 1,             # the sampled rows: MRCS's and visibility clustering's tiles, LightSlice's slices
    "clustering": 2,       # the clusterings' draws: sampling-phase centres, split lines and directions
    "representatives": 3,  # each cluster's representative light
    "estimate": 4,         # the error estimate's held-out pixels (core/error_estimate.py, AUTO's too)
}
LIGHT_PASS_STREAM = 0x4C5053  # "LPS": the later passes' light sets' word, next to the seed and the first sample
VPL_STREAM = 0x56504C  # "VPL": the light paths' entropy word next to the render seed (not a spawn key)
VPL_PASS_STREAM = 0x565050  # "VPP": the later passes' light paths' word, next to the seed and the first sample
COMPENSATION_STREAM = 0x564243  # "VBC": the VPL clamp compensation's word, next to the seed and the pass


def lights_rng(seed: int) -> np.random.Generator:
    """A fresh generator for the light set of render seed ``seed`` (≥ 0): sphere, sun-disc, area,
    mesh and world samples and an environment map's directions, in ``build_light_set``'s order."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)))


def light_pass_rng(seed: int, first_sample: int) -> np.random.Generator:
    """A fresh generator for the light set of the pass whose first pixel sample is ``first_sample``
    (≥ 0) in a render of seed ``seed``: ``lights_rng(seed)`` for the first pass, a stream of its own
    for each later one."""
    if int(first_sample) <= 0:
        return lights_rng(seed)
    return np.random.default_rng(np.random.SeedSequence([int(seed), LIGHT_PASS_STREAM, int(first_sample)]))


def phase_rng(seed: int, phase: str) -> np.random.Generator:
    """A fresh generator for the named phase (a key of PHASE_KEYS) of render seed ``seed`` (≥ 0)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(PHASE_KEYS[phase],)))


def vpl_rng(seed: int) -> np.random.Generator:
    """A fresh generator for the light paths of render seed ``seed`` (≥ 0)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), VPL_STREAM]))


def vpl_pass_rng(seed: int, first_sample: int) -> np.random.Generator:
    """A fresh generator for the light paths of the pass whose first pixel sample is
    ``first_sample`` (≥ 0) in a render of seed ``seed``: ``vpl_rng(seed)`` for the first pass (a
    one-sample render keeps its image), a stream of its own for each later one."""
    if int(first_sample) <= 0:
        return vpl_rng(seed)
    return np.random.default_rng(np.random.SeedSequence([int(seed), VPL_PASS_STREAM, int(first_sample)]))


def compensation_rng(seed: int, index: int) -> np.random.Generator:
    """A fresh generator for the VPL clamp compensation (``core.vpl_compensation``) of render seed
    ``seed`` (≥ 0): index k + 1 draws the directions and light subsets of pass k. One per pass, so a
    pass draws the same numbers whichever other passes a render traces (``core.tensor`` traces a
    chunk's passes apart), and no other stream moves with or without it."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), COMPENSATION_STREAM, int(index)]))


@dataclass(frozen=True)
class Streams:
    """The named generators of one render (each is consumed as its phase draws; build a new
    Streams to start over). Fields: seed, lights, one generator per key of PHASE_KEYS, vpl."""
    seed: int
    lights: np.random.Generator
    pixels: np.random.Generator
    rows: np.random.Generator
    clustering: np.random.Generator
    representatives: np.random.Generator
    estimate: np.random.Generator
    vpl: np.random.Generator

    @staticmethod
    def from_seed(seed: int) -> "Streams":
        """Every stream of render seed ``seed`` (an integer ≥ 0), each at its start."""
        seed = int(seed)
        return Streams(seed, lights_rng(seed), **{name: phase_rng(seed, name) for name in PHASE_KEYS},
                       vpl=vpl_rng(seed))
