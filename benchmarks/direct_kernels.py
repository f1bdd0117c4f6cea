"""Kernels that call one technique's sampler directly, as the renderer and a user's kernel do.

Costs are measured here, one kernel per technique, and the host API's by-id
kernel (``sample_distance_kernel``) beside them: the two columns of
``sampling.md`` agree since the by-id switch is inlined (docs/decisions.md,
"Costs through the by-id kernel").
"""

import warp as wp

import warpmedia.sampling as ws
from warpmedia.sampling.host import SegmentRows, segment_row

wp.config.enable_backward = False


def sample_kernel(sample):
    """A kernel writing (t, pdf) of the Warp function ``sample`` for each row of the inputs."""

    @wp.kernel
    def sample_rows(rows: SegmentRows, u: wp.array(dtype=float), out_t: wp.array(dtype=float), out_pdf: wp.array(dtype=float)):
        i = wp.tid()
        ray, light, medium = segment_row(rows, i)
        ds = sample(ray, light, medium, u[i])
        out_t[i] = ds.t
        out_pdf[i] = ds.pdf

    return sample_rows


def direct_sample_kernels(names=ws.TECHNIQUES):
    """One kernel per technique name. Build them all in one call, before the first launch: a kernel
    added to a module after it is loaded makes Warp compile the module again."""
    return {name: sample_kernel(ws.technique_functions(name)[0]) for name in names}
