"""Kernels that call one technique's sampler directly, as the renderer and a user's kernel do.

Costs are measured here, one kernel per technique. The host API's by-id kernel
(``sample_distance_kernel``) is timed beside them: until 2026-12-13 its switch
over every technique was compiled as one function of its own, which clang
built unevenly, adding 55 ns per sample to ``equiangular``, 68 ns to
``point_normal`` and nothing to ``bezier_tr_taylor_phase_normal``; ratios taken
through it flattered every technique slower than equiangular. The switch is
now inlined into the kernel (``registry.py``), and the two columns of
``sampling.md`` should agree.
"""

import warp as wp

import warpmedia.sampling as ws
from warpmedia.sampling.host import make_inputs

wp.config.enable_backward = False


def sample_kernel(sample):
    """A kernel writing (t, pdf) of the Warp function ``sample`` for each row of the inputs."""

    @wp.kernel
    def sample_rows(
        origin: wp.array(dtype=wp.vec3),
        direction: wp.array(dtype=wp.vec3),
        tmin: wp.array(dtype=float),
        tmax: wp.array(dtype=float),
        light_position: wp.array(dtype=wp.vec3),
        light_normal: wp.array(dtype=wp.vec3),
        sigma_t: wp.array(dtype=float),
        g: wp.array(dtype=float),
        u: wp.array(dtype=float),
        out_t: wp.array(dtype=float),
        out_pdf: wp.array(dtype=float),
    ):
        i = wp.tid()
        ray, light, medium = make_inputs(i, origin, direction, tmin, tmax, light_position, light_normal, sigma_t, g)
        ds = sample(ray, light, medium, u[i])
        out_t[i] = ds.t
        out_pdf[i] = ds.pdf

    return sample_rows


def direct_sample_kernels(names=ws.TECHNIQUES):
    """One kernel per technique name. Build them all in one call, before the first launch: a kernel
    added to a module after it is loaded makes Warp compile the module again."""
    return {name: sample_kernel(ws.technique_functions(name)[0]) for name in names}
